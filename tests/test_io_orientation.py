"""Accelerometer and gyroscope rebuilt from orientation-only exports (kneetrack.io.orientation):
known answers, and a simulated DOT "sensor fusion" export processed like the raw data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kneetrack.evaluation import compare
from kneetrack.io.loaders import read_recording, read_sensor_file
from kneetrack.io.orientation import rates_from_orientations, specific_force_from_orientations
from kneetrack.io.timing import interval_means_to_time_stamps
from kneetrack.pipeline import process
from kneetrack.recording import GRAVITY_M_S2, Recording
from kneetrack.simulate import as_interval_means, random_athlete, simulate_trial

DOT = Path(__file__).parent / "data" / "xsens_dot_csv"


def at_time_stamps(rec: Recording) -> Recording:
    """Interval means moved to their time stamps, as the readers do for an Xsens export."""
    move = lambda x: interval_means_to_time_stamps(rec.t_s, x)
    return Recording(rec.t_s, move(rec.thigh_acc_m_s2), move(rec.thigh_gyr_rad_s), move(rec.shank_acc_m_s2),
                     move(rec.shank_gyr_rad_s), side=rec.side)


def _wxyz(r: Rotation) -> np.ndarray:
    return r.as_quat()[:, [3, 0, 1, 2]]


def test_a_constant_body_rate_is_recovered_at_any_spacing():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.008, 0.012, 400))  # irregular intervals
    w_body = np.array([1.2, -0.4, 2.5])  # rad/s in the sensor frame
    q = _wxyz(Rotation.from_rotvec([0.3, 1.0, -0.2]) * Rotation.from_rotvec(np.outer(t, w_body)))
    q[::7] *= -1  # the double cover: q and -q are the same orientation
    np.testing.assert_allclose(rates_from_orientations(t, q), np.tile(w_body, (len(t), 1)), atol=1e-9)


def test_specific_force_at_rest_and_in_motion():
    up_x = _wxyz(Rotation.from_euler("y", [[-90]], degrees=True))  # the sensor's x axis points up
    np.testing.assert_allclose(specific_force_from_orientations(up_x)[0], [GRAVITY_M_S2, 0, 0], atol=1e-9)
    ident = np.array([[1.0, 0, 0, 0]])
    np.testing.assert_allclose(specific_force_from_orientations(ident, np.array([[1.0, -2.0, 0.5]]))[0],
                               [1.0, -2.0, 0.5 + GRAVITY_M_S2], atol=1e-12)


def _dot_export(path: Path, t_s: np.ndarray, acc: np.ndarray, R_world_sensor: np.ndarray, tag: str, step: int) -> None:
    """What a DOT in 'Sensor fusion' mode writes, from fine samples: its orientation (here a
    perfect filter's: the simulator's true sensor orientation) every ``step``-th sample, and the
    free acceleration's interval mean (the measured specific force turned to the world, less g)."""
    r = Rotation.from_matrix(R_world_sensor)
    q = r.as_quat()[:, [3, 0, 1, 2]]
    free = r.apply(np.array(acc, dtype=float)) - [0, 0, GRAVITY_M_S2]
    idx = np.arange(step, len(t_s), step)
    c = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (free[1:] + free[:-1]), axis=0)])
    free_mean = (c[idx] - c[idx - step]) / step
    preamble = (DOT / "RFemur_20210820_202113_840.csv").read_text(encoding="utf-8").splitlines()[:12]
    preamble[1] = f"DeviceTag:,{tag}"
    preamble[5] = f"OutputRate:,{round(1 / np.median(np.diff(t_s[idx])))}Hz"
    stf = np.round(1e6 * t_s[idx]).astype(np.int64)
    rows = [f"{i + 1},{stf[i]},{q[k, 0]:.6f},{q[k, 1]:.6f},{q[k, 2]:.6f},{q[k, 3]:.6f},"
            f"{free_mean[i, 0]:.6f},{free_mean[i, 1]:.6f},{free_mean[i, 2]:.6f},0" for i, k in enumerate(idx)]
    path.write_text("\n".join(preamble + rows) + "\n", encoding="utf-8")


@pytest.mark.parametrize("motion", ["walking", "squats"])
def test_a_fusion_mode_export_scores_like_the_raw_data(tmp_path, motion):
    """A 600 Hz simulation exported at 60 Hz two ways: as a DOT in rate mode writes it (interval
    means of acc and gyr) and as one in sensor-fusion mode does (orientation + free
    acceleration). The second, rebuilt, scores like the first."""
    tr = simulate_trial(motion, 20.0, sampling_rate_hz=600.0, athlete=random_athlete(5, side="left"), seed=5,
                        keep_truth=True)
    rec = tr.recording
    for seg in ("thigh", "shank"):
        _dot_export(tmp_path / f"{seg}.csv", rec.t_s, rec.acc(seg), tr.extras[f"{seg}_truth"].R_world_sensor, seg, step=10)
    thigh = read_sensor_file(tmp_path / "thigh.csv")
    assert thigh.meta["units"]["rebuilt_from_orientation"] == "quaternion and free acceleration"
    rebuilt, report = read_recording(thigh=tmp_path / "thigh.csv", shank=tmp_path / "shank.csv", side="left")
    assert sum("rebuilt from the sensor's own orientation" in w for w in report["warnings"]) == 2
    rate_mode = at_time_stamps(as_interval_means(rec, 10))
    truth = (tr.t_s, tr.knee_flexion_deg)
    scores = {}
    # the reader counts time from the file's first sample, the simulator's time stamp rate_mode.t_s[0]
    for name, r, t0 in (("rate mode", rate_mode, 0.0), ("rebuilt", rebuilt, rate_mode.t_s[0])):
        out = process(r)
        scores[name] = compare(out.t_s + t0, out.knee_flexion_deg, *truth, align_time=False)
    print(motion, {k: round(v["rmse_offset_aligned_deg"], 3) for k, v in scores.items()})
    assert scores["rebuilt"]["rmse_offset_aligned_deg"] < scores["rate mode"]["rmse_offset_aligned_deg"] + 0.3
    assert scores["rebuilt"]["pearson_r"] > 0.999


def test_the_real_dot_fusion_export_is_processed_with_a_warning():
    rec, report = read_recording(thigh=DOT / "RFemur_20210820_202113_840.csv", shank=DOT / "RTibia_20210820_202113_825.csv",
                                 side="right")
    assert len(rec) > 300 and sum("rebuilt" in w for w in report["warnings"]) == 2
    res = process(rec)
    assert np.isfinite(res.knee_flexion_deg).all() and 40 < np.ptp(res.knee_flexion_deg) < 120


def test_a_time_stamp_that_does_not_advance_gives_no_rate():
    t = np.array([0.0, 0.01, 0.01, 0.03])
    q = _wxyz(Rotation.from_rotvec(np.outer(t, [0, 0, 1.0])))
    w = rates_from_orientations(t, q)
    assert np.isnan(w[2]).all() and np.isfinite(w[[0, 1, 3]]).all()
