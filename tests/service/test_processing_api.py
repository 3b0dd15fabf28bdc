"""Processing through the API (SQLite and PostgreSQL): calibration, trials, methods, failures, references."""

from __future__ import annotations

import hashlib
import io
import threading

import numpy as np
import pytest

from kneetrack.service import processing

from .conftest import calibrated_session, new_session, upload, wait_for, wait_for_method


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_calibration_then_trial_end_to_end(client, sample_files, settings_factory):
    sid = new_session(client)
    still_id = upload(client, sid, sample_files["still"], "still").json()["id"]
    aa = upload(client, sid, sample_files["aa"], "aa")
    assert aa.status_code == 202 and aa.json()["status"] == "queued"
    assert wait_for(client, still_id)["status"] == "done"
    aa_body = wait_for(client, aa.json()["id"])
    assert aa_body["status"] == "done", aa_body
    session = client.get(f"/api/sessions/{sid}").json()
    cal = session["calibration"]
    assert cal is not None and cal["status"] == "accepted"
    assert (cal["still_recording_id"], cal["aa_recording_id"]) == (still_id, aa.json()["id"])
    assert cal["quality"]

    r = upload(client, sid, sample_files["walking"], "trial", motion="walking")
    rec = wait_for(client, r.json()["id"])
    assert rec["status"] == "done", rec
    assert rec["progress_pct"] == 100 and rec["error"] is None
    assert rec["files"] == [{"name": "walking.csv", "size_bytes": sample_files["walking"].stat().st_size,
                             "sha256": _sha(sample_files["walking"])}]
    assert rec["summary"]["n_samples"] == 1200
    assert rec["summary"]["sampling_rate_hz"] == pytest.approx(100.0)
    assert rec["calibration_quality"]

    # the stored angle equals the core pipeline run directly (what the CLI does)
    from kneetrack.calibration import calibrate
    from kneetrack.io.native_csv import read_native_csv
    from kneetrack.pipeline import process

    cal_direct = calibrate(read_native_csv(sample_files["still"]), read_native_csv(sample_files["aa"]), side="right")
    direct = process(read_native_csv(sample_files["walking"]), calibration=cal_direct)
    series = client.get(f"/api/recordings/{rec['id']}/knee-angle").json()
    assert series["n_total"] == 1200 and not series["decimated"]
    np.testing.assert_allclose(series["knee_flexion_deg"], direct.knee_flexion_deg, atol=1e-6)
    assert rec["summary"]["max_deg"] == pytest.approx(float(np.max(direct.knee_flexion_deg)))

    # decimation keeps the extremes
    dec = client.get(f"/api/recordings/{rec['id']}/knee-angle", params={"max_points": 100}).json()
    assert dec["decimated"] and len(dec["t"]) <= 100 and dec["n_total"] == 1200
    assert max(dec["knee_flexion_deg"]) == pytest.approx(max(series["knee_flexion_deg"]))
    assert min(dec["knee_flexion_deg"]) == pytest.approx(min(series["knee_flexion_deg"]))
    assert np.all(np.diff(dec["t"]) > 0)

    csv = client.get(f"/api/recordings/{rec['id']}/knee-angle", params={"format": "csv"})
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    rows = np.loadtxt(io.StringIO(csv.text), delimiter=",", skiprows=1)
    assert csv.text.splitlines()[0] == "t,knee_flexion_deg" and rows.shape == (1200, 2)
    np.testing.assert_allclose(rows[:, 1], direct.knee_flexion_deg, atol=1e-5)

    strides = client.get(f"/api/recordings/{rec['id']}/strides").json()
    assert strides["kind"] in ("gait", "none")

    # the other method on the same recording, for a comparison plot (a queued job, computed once, cached)
    paper_direct = process(read_native_csv(sample_files["walking"]), calibration=cal_direct, method="paper")
    first = client.get(f"/api/recordings/{rec['id']}/knee-angle", params={"method": "paper"})
    assert first.status_code == 202 and first.json()["method"] == "paper", first.json()
    assert wait_for_method(client, rec["id"], "paper").status_code == 200
    for _ in range(2):
        paper = client.get(f"/api/recordings/{rec['id']}/knee-angle", params={"method": "paper"}).json()
        assert paper["method"] == "paper"
        np.testing.assert_allclose(paper["knee_flexion_deg"], paper_direct.knee_flexion_deg, atol=1e-6)
    assert client.get(f"/api/recordings/{rec['id']}").json()["method"] == "fusion"  # the result is unchanged
    assert client.get(f"/api/recordings/{rec['id']}/knee-angle", params={"method": "magic"}).status_code == 422
    assert client.get(f"/api/recordings/{rec['id'] - 1}/knee-angle", params={"method": "paper"}).status_code == 400

    # the session lists its recordings
    listed = client.get(f"/api/sessions/{sid}").json()["recordings"]
    assert [x["role"] for x in listed] == ["still", "aa", "trial"]


def test_another_method_is_a_queued_job_not_run_in_the_request(client, sample_files, monkeypatch):
    sid = calibrated_session(client, sample_files)
    rid = wait_for(client, upload(client, sid, sample_files["walking"], "trial", motion="walking").json()["id"])["id"]
    release, runs, real_run_job = threading.Event(), [], processing.run_job

    def gated(job, progress):  # the worker waits here until the test lets it go
        runs.append(job.method)
        assert release.wait(30)
        return real_run_job(job, progress)

    monkeypatch.setattr(processing, "run_job", gated)
    url = f"/api/recordings/{rid}/knee-angle"
    pending = client.get(url, params={"method": "paper"})  # answered while the job has not run
    assert pending.status_code == 202 and pending.headers["retry-after"]
    body = pending.json()
    assert (body["recording_id"], body["method"], body["status"]) == (rid, "paper", "queued") and body["detail"]
    again = client.get(url, params={"method": "paper", "format": "csv"})
    assert again.status_code == 202 and again.json()["status"] in ("queued", "processing")
    assert not list(client.app.state.store.results_dir(rid).glob("knee_angle.paper*"))  # nothing computed yet
    release.set()
    assert client.app.state.jobs.wait_idle(60)
    assert runs == ["paper"]  # queued once, however often it was asked for
    done = client.get(url, params={"method": "paper"})
    assert done.status_code == 200 and done.json()["method"] == "paper" and done.json()["n_total"] == 1200
    csv = client.get(url, params={"method": "paper", "format": "csv"})
    assert csv.status_code == 200 and csv.text.startswith("t,knee_flexion_deg")
    assert client.get(url).json()["method"] == "fusion"  # the recording's own result is unchanged
    assert runs == ["paper"]  # reading the result runs nothing

    # a reprocess makes the comparison stale: asked again, it is computed again for the new result
    assert client.post(f"/api/recordings/{rid}/reprocess", json={"method": "fusion"}).status_code == 202
    assert wait_for(client, rid)["status"] == "done"
    assert client.get(url, params={"method": "paper"}).status_code == 202
    assert wait_for_method(client, rid, "paper").status_code == 200
    assert runs == ["paper", "fusion", "paper"]


def test_another_method_that_cannot_run_says_why(client, sample_files):
    sid = new_session(client)  # no calibration: the paper method cannot run
    rid = wait_for(client, upload(client, sid, sample_files["walking"], "trial", motion="walking").json()["id"])["id"]
    assert client.get(f"/api/recordings/{rid}/knee-angle", params={"method": "paper"}).status_code == 202
    failed = wait_for_method(client, rid, "paper")
    assert failed.status_code == 422 and "still" in failed.json()["detail"] and "AA" in failed.json()["detail"]


def test_trial_before_calibration_is_reprocessed_when_calibration_arrives(client, sample_files):
    sid = new_session(client)
    trial_id = upload(client, sid, sample_files["walking"], "trial", motion="walking").json()["id"]
    first = wait_for(client, trial_id)
    # processed calibration-free at once (or failed if the core cannot do that), never left waiting
    assert first["status"] in ("done", "failed")
    still_id = upload(client, sid, sample_files["still"], "still").json()["id"]
    aa_id = upload(client, sid, sample_files["aa"], "aa").json()["id"]
    wait_for(client, still_id), wait_for(client, aa_id)
    assert client.get(f"/api/sessions/{sid}").json()["calibration"] is not None
    client.app.state.jobs.wait_idle(60)
    final = wait_for(client, trial_id)
    assert final["status"] == "done", final
    assert not any("No accepted calibration" in w for w in final["warnings"])
    assert final["calibration_quality"]["aa"]


def test_paper_method_without_calibration_fails_clearly_then_reprocess_works(client, sample_files):
    sid = new_session(client)
    rid = upload(client, sid, sample_files["walking"], "trial", method="paper").json()["id"]
    failed = wait_for(client, rid)
    assert failed["status"] == "failed"
    assert "still" in failed["error"] and "AA" in failed["error"]
    # the fix: reprocess with the default method
    r = client.post(f"/api/recordings/{rid}/reprocess", json={"method": "fusion"})
    assert r.status_code == 202 and r.json() == {"id": rid, "status": "queued"}
    after = wait_for(client, rid)
    assert after["method"] == "fusion"
    # ...or upload the calibration: the failed paper trial... was switched to fusion above; run paper again
    for role in ("still", "aa"):
        wait_for(client, upload(client, sid, sample_files[role], role).json()["id"])
    client.app.state.jobs.wait_idle(60)
    r = client.post(f"/api/recordings/{rid}/reprocess", json={"method": "paper"})
    assert r.status_code == 202
    done = wait_for(client, rid)
    assert done["status"] == "done" and done["method"] == "paper", done
    assert client.get(f"/api/recordings/{rid}/knee-angle").json()["method"] == "paper"


def test_bad_file_fails_readably_and_keeps_the_file(client, tmp_path, settings_factory):
    sid = new_session(client)
    bad = tmp_path / "broken.csv"
    bad.write_bytes(b"this is,not,an imu file\n1,2,3\n")
    rid = upload(client, sid, bad, "trial").json()["id"]
    rec = wait_for(client, rid)
    assert rec["status"] == "failed"
    assert "column" in rec["error"].lower() or "format" in rec["error"].lower()
    assert "Traceback" not in rec["error"]
    assert "broken.csv" in rec["error"] and "recordings/" not in rec["error"]  # the coach's name, not our path
    assert "--" not in rec["error"]  # no command-line flags in the service's messages
    assert rec["files"][0]["sha256"] == _sha(bad)
    stored = list((client.app.state.settings.data_dir / "recordings" / str(rid) / "input").iterdir())
    assert len(stored) == 1 and stored[0].read_bytes() == bad.read_bytes()
    # results of a failed recording: 409 with the reason, not a crash
    r = client.get(f"/api/recordings/{rid}/knee-angle")
    assert r.status_code == 409 and "failed" in r.json()["detail"]
    # reprocessing answers and finishes (fails again: the file is still broken), never hangs
    assert client.post(f"/api/recordings/{rid}/reprocess").status_code == 202
    assert wait_for(client, rid)["status"] == "failed"


def test_reference_upload_and_series(client, sample_files, tmp_path):
    sid = new_session(client)
    for role in ("still", "aa"):
        wait_for(client, upload(client, sid, sample_files[role], role).json()["id"])
    rid = upload(client, sid, sample_files["walking"], "trial", motion="walking").json()["id"]
    assert client.get(f"/api/recordings/{rid}/reference").status_code in (404, 409)
    wait_for(client, rid)
    assert client.get(f"/api/recordings/{rid}/reference").status_code == 404
    with open(sample_files["walking_truth"], "rb") as fh:
        r = client.post(f"/api/recordings/{rid}/reference", files={"file": ("truth.csv", fh)})
    assert r.status_code == 200, r.text
    m = r.json()
    assert m["rmse_deg"] < 5 and m["pearson_r"] > 0.98 and m["n"] > 1000
    assert client.get(f"/api/recordings/{rid}").json()["reference"]["rmse_deg"] == pytest.approx(m["rmse_deg"])
    series = client.get(f"/api/recordings/{rid}/reference").json()
    err = np.array(series["estimate_deg"]) - np.array(series["reference_deg"])
    np.testing.assert_allclose(series["error_deg"], err, atol=1e-9)
    assert len(series["t"]) > 1000 and np.sqrt(np.mean(err ** 2)) < 5
    # a reference with an occlusion (1.5 s of rows missing): left out, and the series breaks there
    truth = np.loadtxt(sample_files["walking_truth"], delimiter=",", skiprows=1)
    occluded = tmp_path / "occluded.csv"
    keep = (truth[:, 0] < 8.0) | (truth[:, 0] > 9.5)
    np.savetxt(occluded, truth[keep], delimiter=",", header="t,knee_flexion_deg", comments="", fmt="%.6f")
    with open(occluded, "rb") as fh:
        g = client.post(f"/api/recordings/{rid}/reference", files={"file": ("occluded.csv", fh)}).json()
    assert g["reference_gaps"]["count"] == 1 and g["reference_gaps"]["total_s"] == pytest.approx(1.5, abs=0.05)
    assert g["rmse_offset_aligned_deg"] < m["rmse_offset_aligned_deg"] + 0.5 and g["n"] < m["n"]
    series = client.get(f"/api/recordings/{rid}/reference").json()
    breaks = [t for t, y in zip(series["t"], series["reference_deg"]) if y is None]
    assert len(breaks) == 1 and 8.0 < breaks[0] < 9.5
    # an OpenSim .mot with both knees: the session's leg (right) is taken
    mot = tmp_path / "ik.mot"
    rows = "\n".join(f"{t:.4f}\t{a:.4f}\t{-a:.4f}" for t, a in truth)
    mot.write_text(f"ik\nversion=1\ninDegrees=yes\nendheader\ntime\tknee_angle_l\tknee_angle_r\n{rows}\n")
    with open(mot, "rb") as fh:
        o = client.post(f"/api/recordings/{rid}/reference", files={"file": ("ik.mot", fh)}).json()
    assert o["pearson_r"] < 0.9 and "opposite directions" in o["warnings"][0]  # knee_angle_r (negated), not _l
    with open(sample_files["walking_truth"], "rb") as fh:
        assert client.post(f"/api/recordings/{rid}/reference", files={"file": ("truth.csv", fh)}).status_code == 200
    # a broken reference: 422 with the reason, the previous reference stays
    bad = tmp_path / "bad_ref.csv"
    bad.write_text("time,angle\n0,1\n")
    with open(bad, "rb") as fh:
        r = client.post(f"/api/recordings/{rid}/reference", files={"file": ("bad.csv", fh)})
    assert r.status_code == 422 and "knee_flexion_deg" in r.json()["detail"]
    assert "reference/" not in r.json()["detail"] and "__" not in r.json()["detail"], r.json()  # the coach's name
    assert client.get(f"/api/recordings/{rid}").json()["reference"]["rmse_deg"] == pytest.approx(m["rmse_deg"])
    # reprocessing keeps the comparison (recomputed against the stored reference)
    client.post(f"/api/recordings/{rid}/reprocess", json={"method": "paper"})
    again = wait_for(client, rid)
    assert again["status"] == "done" and again["reference"]["n"] > 1000




def test_reprocess_with_reader_options_fixes_a_generic_csv(client, sample_files, tmp_path):
    """A CSV with unusual column names and gyro in deg/s fails with a message saying what to
    do; reprocessing with a column mapping and the unit gives the core's angle."""
    pytest.importorskip("kneetrack.io.loaders", reason="the readers (kneetrack.io.loaders) are not installed")
    from kneetrack.calibration import calibrate
    from kneetrack.io.native_csv import read_native_csv
    from kneetrack.pipeline import process

    rec = read_native_csv(sample_files["walking"])
    cols = ["time", "T_ax", "T_ay", "T_az", "T_wx", "T_wy", "T_wz", "S_ax", "S_ay", "S_az", "S_wx", "S_wy", "S_wz"]
    data = np.column_stack([rec.t_s, rec.thigh_acc_m_s2, np.rad2deg(rec.thigh_gyr_rad_s),
                            rec.shank_acc_m_s2, np.rad2deg(rec.shank_gyr_rad_s)])
    path = tmp_path / "lab_export.csv"
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")
    sid = new_session(client)
    for role in ("still", "aa"):
        wait_for(client, upload(client, sid, sample_files[role], role).json()["id"])
    rid = upload(client, sid, path, "trial", motion="walking").json()["id"]
    first = wait_for(client, rid)
    assert first["status"] == "failed" and "column" in first["error"].lower(), first
    mapping = ("t=time,thigh_acc_x=T_ax,thigh_acc_y=T_ay,thigh_acc_z=T_az,thigh_gyr_x=T_wx,thigh_gyr_y=T_wy,"
               "thigh_gyr_z=T_wz,shank_acc_x=S_ax,shank_acc_y=S_ay,shank_acc_z=S_az,shank_gyr_x=S_wx,"
               "shank_gyr_y=S_wy,shank_gyr_z=S_wz")
    r = client.post(f"/api/recordings/{rid}/reprocess", json={
        "method": "fusion", "format": "generic", "reader_options": {"columns": mapping, "gyr_unit": "deg/s"}})
    assert r.status_code == 202, r.text
    fixed = wait_for(client, rid)
    assert fixed["status"] == "done", fixed
    assert fixed["files"][0]["sha256"] == _sha(path)  # the stored bytes never changed
    cal = calibrate(read_native_csv(sample_files["still"]), read_native_csv(sample_files["aa"]), side="right")
    direct = process(rec, calibration=cal)
    got = client.get(f"/api/recordings/{rid}/knee-angle").json()["knee_flexion_deg"]
    np.testing.assert_allclose(got, direct.knee_flexion_deg, atol=1e-3)


def test_unknown_format_and_reader_option_are_refused(client, sample_files):
    sid = new_session(client)
    r = upload(client, sid, sample_files["walking"], "trial", format="excel")
    assert r.status_code == 400 and "Unknown format" in r.json()["detail"] and "auto" in r.json()["detail"]
    rid = upload(client, sid, sample_files["walking"], "trial").json()["id"]
    r = client.post(f"/api/recordings/{rid}/reprocess", json={"reader_options": {"colour": "red"}})
    assert r.status_code == 400 and "colour" in r.json()["detail"]
    r = client.post(f"/api/recordings/{rid}/reprocess", json={"method": "best"})
    assert r.status_code == 422 and "method" in r.json()["detail"]


def test_bad_calibration_motion_fails_clearly_and_a_new_still_fixes_it(client, sample_files):
    sid = new_session(client)
    moving_id = upload(client, sid, sample_files["walking"], "still").json()["id"]  # walking is not standing still
    aa_id = upload(client, sid, sample_files["aa"], "aa").json()["id"]
    wait_for(client, moving_id), wait_for(client, aa_id)
    client.app.state.jobs.wait_idle(60)
    recs = {r["id"]: r for r in client.get(f"/api/sessions/{sid}").json()["recordings"]}
    assert client.get(f"/api/sessions/{sid}").json()["calibration"] is None
    failed = [r for r in recs.values() if r["status"] == "failed"]
    assert len(failed) == 1 and failed[0]["error"].startswith("Calibration failed")
    assert failed[0]["calibration_quality"]  # the numbers behind the refusal
    good_id = upload(client, sid, sample_files["still"], "still").json()["id"]
    assert wait_for(client, good_id)["status"] == "done"
    client.app.state.jobs.wait_idle(60)
    session = client.get(f"/api/sessions/{sid}").json()
    assert session["calibration"]["still_recording_id"] == good_id
    assert session["calibration"]["aa_recording_id"] == aa_id
    assert client.get(f"/api/recordings/{aa_id}").json()["status"] == "done"


def test_continuous_upload_calibrates_itself(client, tmp_path):
    """role=continuous: still + AA + motions in one file, calibrated with calibration=auto."""
    simulate = pytest.importorskip("kneetrack.simulate", reason="the simulator is not installed")
    from kneetrack.io.native_csv import write_angle_csv, write_native_csv

    trial = simulate.simulate_continuous(seed=2, sampling_rate_hz=100.0, motions=("walking", "squats"),
                                         motion_s=15.0)
    path, truth = tmp_path / "continuous.csv", tmp_path / "continuous_truth.csv"
    write_native_csv(trial.recording, path)
    write_angle_csv(trial.recording.t_s, trial.knee_flexion_deg, truth)
    sid = new_session(client)  # no still/AA uploads: the recording holds them
    rid = upload(client, sid, path, "continuous", motion="mixed").json()["id"]
    rec = wait_for(client, rid, timeout_s=120)
    assert rec["status"] == "done", rec
    assert rec["calibration_quality"]
    with open(truth, "rb") as fh:
        m = client.post(f"/api/recordings/{rid}/reference", files={"file": (truth.name, fh)}).json()
    assert m["rmse_offset_aligned_deg"] < 5 and m["pearson_r"] > 0.98, m
    assert client.get(f"/api/sessions/{sid}").json()["calibration"] is None  # the session's stays unset
    # the coach can name the segments instead (what the auto finder would otherwise look for)
    (s0, s1), (a0, a1) = [(t0, t1) for label, t0, t1 in trial.segments if label in ("still", "aa")][:2]
    rid2 = upload(client, sid, path, "continuous", still_range=f"{s0 + 1}:{s1 - 1}",
                  aa_range=f"{a0 + 0.5}:{a1 - 0.5}").json()["id"]
    rec2 = wait_for(client, rid2, timeout_s=120)
    assert rec2["status"] == "done", rec2
    assert abs(rec2["summary"]["max_deg"] - rec["summary"]["max_deg"]) < 5


def test_the_uploaded_file_can_be_downloaded_as_received(client, sample_files):
    sid = new_session(client)
    rid = upload(client, sid, sample_files["walking"], "trial").json()["id"]
    r = client.get(f"/api/recordings/{rid}/files/0")
    assert r.status_code == 200 and r.content == sample_files["walking"].read_bytes()
    assert "walking.csv" in r.headers["content-disposition"]
    r = client.get(f"/api/recordings/{rid}/files/1")
    assert r.status_code == 404 and "it has 1" in r.json()["detail"]


def test_a_new_calibration_reprocesses_the_sessions_trials(client, sample_files, tmp_path):
    from . import synth

    sid = new_session(client)
    for role in ("still", "aa"):
        wait_for(client, upload(client, sid, sample_files[role], role).json()["id"])
    trial_id = upload(client, sid, sample_files["walking"], "trial").json()["id"]
    wait_for(client, trial_id)
    first = client.get(f"/api/sessions/{sid}").json()["calibration"]
    before = client.get(f"/api/recordings/{trial_id}").json()["updated_at"]
    # a new (shorter) AA recording of the same leg replaces the session's calibration
    new_aa = upload(client, sid, synth.write(synth.aa(duration_s=15.0), tmp_path / "aa2.csv"), "aa").json()["id"]
    wait_for(client, new_aa)
    client.app.state.jobs.wait_idle(60)
    second = client.get(f"/api/sessions/{sid}").json()["calibration"]
    assert second["aa_recording_id"] == new_aa and first["aa_recording_id"] != new_aa
    trial = client.get(f"/api/recordings/{trial_id}").json()
    assert trial["status"] == "done" and trial["updated_at"] > before
    assert trial["calibration_quality"]["aa"] == second["quality"]["aa"]
