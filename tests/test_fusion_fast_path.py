"""The fusion estimator's per-packet fast path (issue 24: fewer numpy calls per 20-sample
live packet, the segment rotation computed once) gives the same angles as the code it
replaced, kept here as the reference: on a simulated run at 1 kHz and on a real recording
(tests/data), packet by packet and in one piece."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kneetrack.estimators.fusion import StreamingKneeEstimator
from kneetrack.estimators.fusion import estimator as estimator_mod
from kneetrack.estimators.fusion import verticals as verticals_mod

DATA = Path(__file__).parent / "data"
PACKET = 20  # samples per live packet (20 ms at 1 kHz)


# ------------------------------------------------------------------ the replaced code (reference)
def _ref_rotate_rows(R, v):
    out = np.empty((len(v), 3))
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    for i in range(3):
        np.multiply(x, R[i, 0], out=out[:, i])
        out[:, i] += y * R[i, 1]
        out[:, i] += z * R[i, 2]
    return out


def _ref_row_dot(g, r):
    out = g[:, 0] * r[0]
    tmp = g[:, 1] * r[1]
    out += tmp
    np.multiply(g[:, 2], r[2], out=tmp)
    out += tmp
    return out


def _ref_flexion(g1, g2, R1, R2):
    y1, z1 = _ref_row_dot(g1, R1[1]), _ref_row_dot(g1, R1[2])
    y2, z2 = _ref_row_dot(g2, R2[1]), _ref_row_dot(g2, R2[2])
    cross, dot, tmp = y1 * z2, z1 * z2, z1 * y2
    cross -= tmp
    np.multiply(y1, y2, out=tmp)
    dot += tmp
    eta = np.arctan2(cross, dot, out=cross)
    np.multiply(y1, y1, out=tmp)
    np.multiply(z1, z1, out=dot)
    tmp += dot
    np.multiply(y2, y2, out=dot)
    np.multiply(z2, z2, out=y1)
    dot += y1
    return eta, np.minimum(tmp, dot, out=tmp)


def _ref_segment_rows(self, R_seg_sensor):
    return np.asarray(R_seg_sensor) @ self.R_level.T


# ------------------------------------------------------------------ recordings
def _simulated():
    from kneetrack.calibration import calibrate
    from kneetrack.simulate import simulate_continuous

    trial = simulate_continuous(seed=3, motions=("running",), sampling_rate_hz=1000.0, motion_s=8.0)
    seg = {label: (t0, t1) for label, t0, t1 in trial.segments}
    rec = trial.recording
    cal = calibrate(rec.slice_time(0.0, seg["still"][1]), rec.slice_time(seg["still"][1], seg["aa"][1] + 0.5))
    return cal, rec


def _real():
    from kneetrack.io.loaders import read_recording
    from kneetrack.pipeline import process

    d = DATA / "scikit_kinematics_walking"
    rec, _ = read_recording(thigh=d / "walking_xsens_upperLeg.txt", shank=d / "walking_xsens_lowerLeg.txt")
    return process(rec).calibration, rec


def _angles(cal, rec) -> tuple[np.ndarray, np.ndarray, dict]:
    """(packet by packet, in one piece, the health of the packet run)."""
    est = StreamingKneeEstimator(cal, rec.sampling_rate_hz)
    parts = [est.step(rec.thigh_acc_m_s2[a:a + PACKET], rec.thigh_gyr_rad_s[a:a + PACKET],
                      rec.shank_acc_m_s2[a:a + PACKET], rec.shank_gyr_rad_s[a:a + PACKET])
             for a in range(0, len(rec), PACKET)]
    return np.concatenate(parts), StreamingKneeEstimator(cal, rec.sampling_rate_hz).batch(rec), est.health


@pytest.mark.parametrize("recording", [_simulated, _real], ids=["simulated-1kHz", "real-xsens-walk"])
def test_fast_path_gives_the_angles_of_the_replaced_code(recording, monkeypatch):
    cal, rec = recording()
    new_packets, new_whole, new_health = _angles(cal, rec)
    with monkeypatch.context() as m:
        m.setattr(verticals_mod, "_rotate_rows", _ref_rotate_rows)
        m.setattr(verticals_mod.SegmentVertical, "segment_rows", _ref_segment_rows)
        m.setattr(estimator_mod, "flexion_from_sensor_verticals", _ref_flexion)
        old_packets, old_whole, old_health = _angles(cal, rec)
    assert np.isfinite(old_packets).all() and np.ptp(old_packets) > 20.0  # a moving knee, not a constant
    for new, old in ((new_packets, old_packets), (new_whole, old_whole)):
        assert new.shape == old.shape == (len(rec),)
        assert float(np.max(np.abs(new - old))) < 1e-9
    assert new_health == old_health


def test_a_new_calibration_is_not_served_the_cached_rotation():
    """The segment rotation is cached per calibration array: a changed calibration must change
    the angles (a stale cache would keep the old ones)."""
    from dataclasses import replace

    from kneetrack.rotations import rot_x

    cal, rec = _simulated()
    rec = rec.slice_time(0.0, 4.0)
    est = StreamingKneeEstimator(cal, rec.sampling_rate_hz)
    half = len(rec) // 2
    args = (rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s)
    first = est.step(*(a[:half] for a in args))
    tilt = np.radians(10.0)
    est.calibration = replace(cal, R_jcs_shank=rot_x(tilt) @ cal.R_jcs_shank)
    second = est.step(*(a[half:] for a in args))
    ref = StreamingKneeEstimator(cal, rec.sampling_rate_hz)
    ref.step(*(a[:half] for a in args))
    same_cal = ref.step(*(a[half:] for a in args))
    assert np.all(np.isfinite(first))
    # turning the shank frame about its flexion axis by 10 deg moves the knee angle by 10 deg
    assert np.median(np.abs(second - same_cal)) == pytest.approx(10.0, abs=0.5)
