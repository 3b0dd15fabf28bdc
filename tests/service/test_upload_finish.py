"""Uploads a coach can finish alone (issue 25), through the API: a file of several sensors fails
with the labels it holds (``sensor_labels``) and the reprocess with the coach's choice succeeds; a
file cut mid-line keeps everything before the cut with a warning; filled-in samples are said and
their stretches carried."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import synth
from .conftest import new_session, upload, wait_for

DATA = Path(__file__).resolve().parents[1] / "data"


def _several_sensors_csv(path: Path) -> tuple[Path, np.ndarray]:
    """A generic CSV of three sensors (Pelvis, LFemur, LTibia), the thigh's and the shank's those of a
    simulated walk; returns it and the walk's angle by the core from the native file."""
    from kneetrack.pipeline import process

    walk, _ = synth.walking()
    cols = {"Time": walk.t_s}
    for label, acc, gyr in (("Pelvis", walk.thigh_acc_m_s2 * 0.5, walk.thigh_gyr_rad_s * 0.2),
                            ("LFemur", walk.thigh_acc_m_s2, walk.thigh_gyr_rad_s),
                            ("LTibia", walk.shank_acc_m_s2, walk.shank_gyr_rad_s)):
        for q, arr in (("Acc", acc), ("Gyr", gyr)):
            for j, a in enumerate("XYZ"):
                cols[f"{label}_{q}{a}"] = arr[:, j]
    header = ",".join(cols)
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",", header=header, comments="", fmt="%.9g")
    return path, process(walk).knee_flexion_deg


def test_generic_csv_of_several_sensors_offers_its_labels_and_the_choice_succeeds(client, tmp_path):
    path, expected = _several_sensors_csv(tmp_path / "three_sensors.csv")
    sid = new_session(client)
    rid = upload(client, sid, path, "trial", "walking").json()["id"]
    failed = wait_for(client, rid)
    assert failed["status"] == "failed"
    assert failed["sensor_labels"] == ["Pelvis", "LFemur", "LTibia"] and failed["sensor_format"] == "generic CSV"
    assert "--" not in failed["error"] and "columns" not in failed["error"]
    assert "Pelvis, LFemur, LTibia" in failed["error"] and "thigh" in failed["error"]
    r = client.post(f"/api/recordings/{rid}/reprocess",
                    json={"method": failed["method"], "reader_options": {"columns": "thigh=LFemur,shank=LTibia"}})
    assert r.status_code == 202, r.text
    done = wait_for(client, rid)
    assert done["status"] == "done", done
    assert done["sensor_labels"] is None  # nothing left to choose
    angle = client.get(f"/api/recordings/{rid}/knee-angle").json()["knee_flexion_deg"]
    np.testing.assert_allclose(angle, expected, atol=1e-3)  # the thigh and shank chosen, not the pelvis


def test_real_apdm_file_lists_its_sensors(client):
    sid = new_session(client)
    rid = upload(client, sid, DATA / "apdm_csv" / "imuData01.csv", "trial", "walking").json()["id"]
    failed = wait_for(client, rid)
    assert failed["status"] == "failed"
    assert failed["sensor_labels"] == ["Static", "Upper", "Middle", "Lower"] and failed["sensor_format"] == "apdm"
    r = client.post(f"/api/recordings/{rid}/reprocess",
                    json={"method": "fusion", "reader_options": {"columns": "thigh=Upper,shank=Middle"}})
    assert r.status_code == 202
    after = wait_for(client, rid)
    assert after["status"] == "done" and after["sensor_labels"] is None, after  # the pendulum file, read with the choice
    assert after["summary"]["n_samples"] > 100


def test_real_opensense_sto_lists_its_sensors(client):
    sid = new_session(client)
    path = DATA / "opensense_sto" / "myComplexTasksTrial_orientations.sto"
    failed = wait_for(client, upload(client, sid, path, "trial", "walking").json()["id"])
    assert failed["sensor_labels"] == ["pelvis_imu", "tibia_r_imu", "femur_r_imu", "tibia_l_imu", "femur_l_imu",
                                       "calcn_l_imu", "calcn_r_imu"]


def _cut(src: Path, dst: Path, n_fields: int) -> float:
    """``src`` cut inside its last line after ``n_fields`` fields; returns that line's time."""
    lines = src.read_text().rstrip("\n").split("\n")
    last = lines[-1].split(",")
    dst.write_text("\n".join(lines[:-1]) + "\n" + ",".join(last[:n_fields]))
    return float(last[0])


def test_file_cut_mid_line_keeps_what_came_before(client, sample_files, tmp_path):
    t_cut = _cut(sample_files["walking"], tmp_path / "walking_cut.csv", 5)
    sid = new_session(client)
    rec = wait_for(client, upload(client, sid, tmp_path / "walking_cut.csv", "trial", "walking").json()["id"])
    assert rec["status"] == "done", rec
    n_full = len(sample_files["walking"].read_text().strip().split("\n")) - 1
    assert rec["summary"]["n_samples"] == n_full - 1
    assert f"The file ends mid-line at {t_cut:.2f} s (the logger may have stopped); the last partial sample " \
           "was dropped." in rec["warnings"]


def test_non_finite_values_in_the_middle_are_still_refused(client, sample_files, tmp_path):
    text = sample_files["walking"].read_text().rstrip("\n").split("\n")
    row = text[len(text) // 2].split(",")
    row[2] = "nan"
    text[len(text) // 2] = ",".join(row)
    bad = tmp_path / "walking_nan.csv"
    bad.write_text("\n".join(text) + "\n")
    sid = new_session(client)
    failed = wait_for(client, upload(client, sid, bad, "trial", "walking").json()["id"])
    assert failed["status"] == "failed" and "non-finite" in failed["error"]


def test_real_dot_pair_says_its_filled_in_samples_and_carries_where(client):
    sid = new_session(client, side="left")
    thigh, shank = DATA / "xsens_dot_csv" / "LFemur_20210820_202113_831.csv", DATA / "xsens_dot_csv" / "LTibia_20210820_202113_811.csv"
    with open(thigh, "rb") as ft, open(shank, "rb") as fs:
        r = client.post(f"/api/sessions/{sid}/recordings", data={"role": "trial", "motion": "walking"},
                        files={"thigh": (thigh.name, ft), "shank": (shank.name, fs)})
    rec = wait_for(client, r.json()["id"])
    assert rec["status"] == "done", rec
    assert any(w.startswith("157 of 352 samples (45 %) were not measured (lost packets: thigh 157)")
               for w in rec["warnings"]), rec["warnings"]
    spans = rec["conversion"]["interpolated_intervals_s"]
    assert spans and rec["conversion"]["interpolated_samples"]["n_filled"] == 157
    assert all(0 <= a < b <= rec["summary"]["duration_s"] + 0.02 for a, b in spans)


def _shifted_truth(src: Path, dst: Path, shift_s: float) -> Path:
    """The reference angle of ``src`` as the other knee would draw it: the same curve ``shift_s`` later."""
    data = np.genfromtxt(src, delimiter=",", names=True)
    t, y = data["t"], data["knee_flexion_deg"]
    np.savetxt(dst, np.column_stack([t, np.interp(t - shift_s, t, y, period=None)]), delimiter=",",
               header="t,knee_flexion_deg", comments="", fmt="%.6f")
    return dst


def test_reference_of_the_other_leg_is_asked_about_and_the_old_one_kept(client, sample_files, tmp_path):
    sid = new_session(client)
    rid = upload(client, sid, sample_files["walking"], "trial", "walking").json()["id"]
    assert wait_for(client, rid)["status"] == "done"
    with open(sample_files["walking_truth"], "rb") as fh:
        good = client.post(f"/api/recordings/{rid}/reference", files={"file": ("walking_truth.csv", fh)})
    assert good.status_code == 200 and good.json()["pearson_r"] > 0.9
    other = _shifted_truth(sample_files["walking_truth"], tmp_path / "other_knee.csv", 1.1 / 2)  # synth stride 1.1 s
    with open(other, "rb") as fh:
        asked = client.post(f"/api/recordings/{rid}/reference", files={"file": ("other_knee.csv", fh)})
    assert asked.status_code == 409 and asked.json()["question"] == "other_leg"
    detail = asked.json()["detail"]
    assert detail.startswith("other_knee.csv looks like the left knee's angle: it matches this knee best half a stride")
    assert "previous reference is kept" in detail and "--" not in detail
    rec = client.get(f"/api/recordings/{rid}").json()
    assert rec["reference"]["pearson_r"] == good.json()["pearson_r"]  # unchanged
    assert client.get(f"/api/recordings/{rid}/reference").json()["metrics"]["pearson_r"] == good.json()["pearson_r"]
    with open(other, "rb") as fh:  # the coach says it is this knee's after all
        used = client.post(f"/api/recordings/{rid}/reference", files={"file": ("other_knee.csv", fh)},
                           data={"confirm_other_leg": "yes"})
    assert used.status_code == 200 and abs(used.json()["time_offset_s"]) > 0.3  # used: aligned far off
    assert client.get(f"/api/recordings/{rid}").json()["reference"]["time_offset_s"] == used.json()["time_offset_s"]


def test_reference_named_for_the_other_leg_is_asked_about(client, sample_files, tmp_path):
    sid = new_session(client)
    rid = upload(client, sid, sample_files["walking"], "trial", "walking").json()["id"]
    wait_for(client, rid)
    data = np.genfromtxt(sample_files["walking_truth"], delimiter=",", names=True)
    path = tmp_path / "mocap.csv"
    np.savetxt(path, np.column_stack([data["t"], data["knee_flexion_deg"]]), delimiter=",",
               header="time,LKneeFlexion", comments="", fmt="%.6f")
    with open(path, "rb") as fh:
        asked = client.post(f"/api/recordings/{rid}/reference", files={"file": ("mocap.csv", fh)})
    assert asked.status_code == 409 and "its name (LKneeFlexion) says left" in asked.json()["detail"]
    assert "previous reference" not in asked.json()["detail"]  # there was none
    assert client.get(f"/api/recordings/{rid}").json()["reference"] is None
