"""Sessions of both legs through the service: uploads (one native bilateral CSV, or four sensor
files), the calibration of both legs from one still + the AA of each leg in turn, the result with
both angles, each leg's strides and bouts and the symmetry (a simulated limp flagged), the coach's
threshold re-flagging without processing again, the exports, and the symmetry over sessions."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from kneetrack.io.bilateral import write_bilateral_csv
from kneetrack.simulate.bilateral import simulate_bilateral_session

from .conftest import upload, wait_for

RATE_HZ = 100.0
LIMP_DEG = 15.0


@pytest.fixture(scope="module")
def limp_files(tmp_path_factory):
    """Still, each leg's AA in turn and a 15 s walk of an athlete whose left knee flexes 15 deg less
    in swing, as native bilateral CSVs, the walk's truth, and the walk as four sensor files."""
    d = tmp_path_factory.mktemp("bilateral")
    s = simulate_bilateral_session(3, RATE_HZ, limp_side="left", limp_swing_deg=LIMP_DEG,
                                   motions=("still", "aa", "walking"),
                                   durations={"still": 6.0, "aa": 12.0, "walking": 15.0})
    files = {}
    for m, trial in s.items():
        files[m] = d / f"{m}.csv"
        write_bilateral_csv(trial.recording, files[m])
    walk = s["walking"]
    files["truth"] = d / "truth.csv"
    pd.DataFrame({"t": walk.t_s, "knee_flexion_left_deg": walk.knee_flexion_deg["left"],
                  "knee_flexion_right_deg": walk.knee_flexion_deg["right"]}).to_csv(files["truth"], index=False)
    for leg in ("left", "right"):
        for seg in ("thigh", "shank"):
            r = walk.recording.leg(leg)
            df = pd.DataFrame(np.column_stack([r.t_s, r.acc(seg), r.gyr(seg)]),
                              columns=["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"])
            files[f"{leg}_{seg}"] = d / f"{leg}_{seg}.csv"
            df.to_csv(files[f"{leg}_{seg}"], index=False)
    return files, walk


def _both_session(client, date="2026-03-01", athlete_id=None, **extra) -> int:
    if athlete_id is None:
        athlete_id = client.post("/api/athletes", json={"name": "Two Knees", "side": "both"}).json()["id"]
    r = client.post("/api/sessions", json={"athlete_id": athlete_id, "date": date, "side": "both", **extra})
    assert r.status_code == 201, r.text
    return r.json()["id"]


def _calibrate(client, sid, files) -> None:
    for role in ("still", "aa"):
        body = wait_for(client, upload(client, sid, files[role], role).json()["id"])
        assert body["status"] == "done", body
    cal = client.get(f"/api/sessions/{sid}").json()["calibration"]
    assert cal is not None and set(cal["quality"]) == {"left", "right"}


def _four(client, sid, files, role="trial", motion="walking", drop=None):
    handles = {r: open(files[r], "rb") for r in ("left_thigh", "left_shank", "right_thigh", "right_shank") if r != drop}
    try:
        return client.post(f"/api/sessions/{sid}/recordings", data={"role": role, "motion": motion},
                           files={r: (f"{r}.csv", fh, "text/csv") for r, fh in handles.items()})
    finally:
        for fh in handles.values():
            fh.close()


def _rmse(a, b) -> float:
    return float(np.sqrt(np.nanmean((np.asarray(a) - np.asarray(b)) ** 2)))


def test_native_bilateral_upload_gives_both_knees_and_flags_the_limp(client, limp_files):
    files, walk = limp_files
    sid = _both_session(client)
    _calibrate(client, sid, files)
    rid = upload(client, sid, files["walking"], "trial", "walking").json()["id"]
    body = wait_for(client, rid)
    assert body["status"] == "done", body
    assert body["summary"]["side"] == "both" and body["summary"]["left"]["strides"]["count"] >= 5

    ang = client.get(f"/api/recordings/{rid}/knee-angle").json()
    assert ang["side"] == "both" and ang["knee_flexion_deg"] == ang["knee_flexion_left_deg"]
    t = np.array(ang["t"])
    for leg in ("left", "right"):  # each knee against the simulator's truth
        est = np.array(ang[f"knee_flexion_{leg}_deg"], dtype=float)
        truth = np.interp(t, walk.t_s, walk.knee_flexion_deg[leg])
        assert _rmse(est[100:-100], truth[100:-100]) < 3.0, leg

    sym = client.get(f"/api/recordings/{rid}/symmetry").json()
    assert sym["threshold_pct"] == 10.0
    swing = sym["symmetry"]["overall"]["metrics"]["peak_swing_flexion_deg"]
    assert swing["right"] - swing["left"] == pytest.approx(LIMP_DEG, abs=4.0)  # the left knee limps
    assert swing["flagged"] and swing["si_pct"] > 10.0
    assert "peak_swing_flexion_deg" in sym["symmetry"]["overall"]["flagged"]
    assert sym["symmetry"]["pairs"] and all(p["metrics"]["peak_swing_flexion_deg"]["flagged"]
                                            for p in sym["symmetry"]["pairs"])
    assert sym["symmetry"]["bouts"][0]["metrics"]["peak_swing_flexion_deg"]["flagged"]
    stride_time = sym["symmetry"]["overall"]["metrics"]["stride_time_s"]
    assert not stride_time["flagged"]  # both legs walk at one cadence
    for leg in ("left", "right"):
        leg_body = sym["legs"][leg]
        assert len(leg_body["strides"]) >= 5 and len(leg_body["cycle"]["mean_deg"]) == len(leg_body["cycle"]["pct"])
        assert any(b["activity"] == "walking" for b in leg_body["bouts"])

    # the coach's threshold: above the limp's index nothing is flagged, with no processing again
    generation = client.get(f"/api/recordings/{rid}").json()
    r = client.patch(f"/api/sessions/{sid}", json={"symmetry_threshold_pct": swing["si_pct"] + 5})
    assert r.status_code == 200 and r.json()["symmetry_threshold_pct"] == pytest.approx(swing["si_pct"] + 5)
    after = client.get(f"/api/recordings/{rid}").json()
    assert after["status"] == "done" and after["updated_at"] == generation["updated_at"]
    sym2 = client.get(f"/api/recordings/{rid}/symmetry").json()
    swing2 = sym2["symmetry"]["overall"]["metrics"]["peak_swing_flexion_deg"]
    assert swing2["si_pct"] == pytest.approx(swing["si_pct"]) and not swing2["flagged"]
    assert client.patch(f"/api/sessions/{sid}", json={"symmetry_threshold_pct": -3}).status_code == 422

    # the angle export carries both legs
    csv = client.get(f"/api/recordings/{rid}/knee-angle", params={"format": "csv"})
    assert csv.text.splitlines()[0] == "t,knee_flexion_left_deg,knee_flexion_right_deg"
    rows = np.loadtxt(csv.text.splitlines()[1:], delimiter=",")
    assert len(rows) == ang["n_total"] and np.allclose(rows[:, 2][np.isfinite(rows[:, 2])][:5],
                                                       np.array(ang["knee_flexion_right_deg"][:5]), atol=1e-5)

    # a reference of both legs: each leg's RMSE / r
    with open(files["truth"], "rb") as fh:
        ref = client.post(f"/api/recordings/{rid}/reference", files={"file": ("truth.csv", fh)})
    assert ref.status_code == 200, ref.text
    legs = client.get(f"/api/recordings/{rid}/symmetry").json()["legs"]
    for leg in ("left", "right"):
        assert legs[leg]["reference"]["rmse_deg"] < 3.0 and legs[leg]["reference"]["column"] == f"knee_flexion_{leg}_deg"


def test_four_sensor_files_upload(client, limp_files):
    files, walk = limp_files
    sid = _both_session(client)
    missing = _four(client, sid, files, drop="right_shank")
    assert missing.status_code == 400 and "right shank file is missing" in missing.json()["detail"]
    pair = upload(client, sid, files["left_thigh"], "trial", "walking")  # one file that is not of both legs
    rid_bad = pair.json()["id"]
    bad = wait_for(client, rid_bad)
    assert bad["status"] == "failed" and "not a recording of both legs" in bad["error"]
    rid = _four(client, sid, files).json()["id"]
    body = wait_for(client, rid)
    assert body["status"] == "done", body
    assert sorted(f["name"] for f in body["files"]) == ["left_shank.csv", "left_thigh.csv", "right_shank.csv",
                                                         "right_thigh.csv"]
    sym = client.get(f"/api/recordings/{rid}/symmetry").json()
    swing = sym["symmetry"]["overall"]["metrics"]["peak_swing_flexion_deg"]
    assert swing["flagged"] and swing["right"] > swing["left"]


def test_one_leg_session_refuses_four_files_and_has_no_symmetry(client, limp_files, sample_files):
    files, _ = limp_files
    a = client.post("/api/athletes", json={"name": "One Knee"}).json()
    sid = client.post("/api/sessions", json={"athlete_id": a["id"], "date": "2026-03-01", "side": "right"}).json()["id"]
    r = _four(client, sid, files)
    assert r.status_code == 400 and "one leg" in r.json()["detail"]
    rid = upload(client, sid, sample_files["walking"], "trial", "walking").json()["id"]
    assert wait_for(client, rid)["status"] == "done"
    assert client.get(f"/api/recordings/{rid}/symmetry").status_code == 400
    ang = client.get(f"/api/recordings/{rid}/knee-angle").json()
    assert ang.get("side") is None and ang.get("knee_flexion_right_deg") is None


def test_symmetry_progress_over_sessions(client, limp_files):
    files, _ = limp_files
    aid = client.post("/api/athletes", json={"name": "Returning", "side": "both"}).json()["id"]
    for date in ("2026-03-01", "2026-04-01"):
        sid = _both_session(client, date, athlete_id=aid)
        rid = upload(client, sid, files["walking"], "trial", "walking").json()["id"]  # calibration-free
        assert wait_for(client, rid)["status"] == "done"
    prog = client.get(f"/api/athletes/{aid}/symmetry-progress", params={"motion": "walking"}).json()
    assert [p["date"] for p in prog["points"]] == ["2026-03-01", "2026-04-01"]
    assert all(p["flagged"] and p["right"] > p["left"] for p in prog["points"])
    assert client.get(f"/api/athletes/{aid}/symmetry-progress", params={"metric": "nope"}).status_code == 400
    assert client.get(f"/api/athletes/{aid}/symmetry-progress", params={"motion": "squats"}).json()["points"] == []


def test_exports_and_report_carry_both_legs(client, limp_files, tmp_path):
    import io
    import shutil
    import subprocess
    import time

    files, _ = limp_files
    sid = _both_session(client)
    _calibrate(client, sid, files)
    rid = upload(client, sid, files["walking"], "trial", "walking").json()["id"]
    assert wait_for(client, rid)["status"] == "done"
    sym = client.get(f"/api/recordings/{rid}/symmetry").json()
    strides = pd.read_csv(io.StringIO(client.get(f"/api/sessions/{sid}/strides.csv").text))
    assert list(strides.columns[:5]) == ["Recording", "Motion", "Bout", "Kind", "Leg"]
    for leg in ("left", "right"):
        mine = strides[strides["Leg"] == leg]
        assert len(mine) == len(sym["legs"][leg]["strides"])
        assert np.allclose(mine["Peak swing flexion (deg)"], [s["peak_swing_flexion_deg"] for s in sym["legs"][leg]["strides"]])
    summary = pd.read_csv(io.StringIO(client.get(f"/api/sessions/{sid}/summary.csv").text))
    assert sorted(summary["Leg"]) == ["left", "right"]

    deadline = time.monotonic() + 120
    while (r := client.get(f"/api/sessions/{sid}/report.pdf")).status_code == 202:
        assert time.monotonic() < deadline
        time.sleep(0.2)
    assert r.status_code == 200 and r.content.startswith(b"%PDF-"), r.text
    if shutil.which("pdftotext") is None:
        pytest.skip("needs Debian's poppler-utils (pdftotext) to read the report")
    (tmp_path / "r.pdf").write_bytes(r.content)
    text = subprocess.run(["pdftotext", "-layout", str(tmp_path / "r.pdf"), "-"], check=True, capture_output=True,
                          text=True).stdout
    assert "Left–right symmetry" in text and "walking — left leg" in text and "walking — right leg" in text
    assert "Left leg: Standing still and knee-swing recordings" in text and "Right leg: Standing still" in text
    swing = sym["symmetry"]["overall"]["metrics"]["peak_swing_flexion_deg"]
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("Peak flexion in swing (°)") and "%" in ln)
    assert f"{swing['left']:.1f}" in line and f"{swing['right']:.1f}" in line and f"{swing['si_pct']:+.1f} %" in line
    assert "FLAGGED" in line


def test_a_recording_of_both_legs_in_a_session_of_one_leg_is_that_leg(client, limp_files):
    """A native bilateral CSV in a session of the left leg: the left knee (its calibration from the
    still and that leg's own AA); the four files of a session changed to the right leg: the right knee."""
    files, walk = limp_files
    aid = client.post("/api/athletes", json={"name": "One of two"}).json()["id"]
    sid = client.post("/api/sessions", json={"athlete_id": aid, "date": "2026-03-01", "side": "left"}).json()["id"]
    for role in ("still", "aa"):
        assert wait_for(client, upload(client, sid, files[role], role).json()["id"])["status"] == "done"
    assert client.get(f"/api/sessions/{sid}").json()["calibration"] is not None
    rid = upload(client, sid, files["walking"], "trial", "walking").json()["id"]
    body = wait_for(client, rid)
    assert body["status"] == "done" and body["summary"]["calibration_source"] == "still+aa", body
    ang = client.get(f"/api/recordings/{rid}/knee-angle").json()
    t = np.array(ang["t"])
    est = np.array(ang["knee_flexion_deg"], dtype=float)
    assert _rmse(est[100:-100], np.interp(t, walk.t_s, walk.knee_flexion_deg["left"])[100:-100]) < 3.0

    both = _both_session(client, athlete_id=aid)
    rid4 = _four(client, both, files).json()["id"]
    assert wait_for(client, rid4)["status"] == "done"
    assert client.patch(f"/api/sessions/{both}", json={"side": "right"}).status_code == 200
    body = wait_for(client, rid4)
    assert body["status"] == "done", body
    ang = client.get(f"/api/recordings/{rid4}/knee-angle").json()
    assert ang.get("side") is None  # one leg's now
    t, est = np.array(ang["t"]), np.array(ang["knee_flexion_deg"], dtype=float)
    assert _rmse(est[100:-100], np.interp(t, walk.t_s, walk.knee_flexion_deg["right"])[100:-100]) < 3.0
    assert client.get(f"/api/recordings/{rid4}/symmetry").status_code == 400
