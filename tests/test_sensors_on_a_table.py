"""A logger started with the sensors lying on a table, then strapped on: calibration from the
motion must not take the table for standing (it would set the zero, and the axis signs, from
it); the angles after the strapping are then as without the table, and a warning says so."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from kneetrack.pipeline import process
from kneetrack.recording import Recording
from kneetrack.simulate import simulate_trial

TABLE_S, STRAP_S = 4.0, 2.0


def on_a_table_first(rec: Recording, seed: int) -> tuple[Recording, int]:
    """``rec`` preceded by 4 s of each sensor lying flat (the vertical at 90 deg to the vertical it
    sees standing on the leg: a flat sensor has the limb's long axis in its plane), then 2 s of
    turning it onto the leg (gyro consistent with the turn, the trial's own gyro bias)."""
    fs, rng = rec.sampling_rate_hz, np.random.default_rng(seed)
    n_t, n_s = int(TABLE_S * fs), int(STRAP_S * fs)
    parts = {}
    for seg in ("thigh", "shank"):
        up_on_leg = rec.acc(seg)[:50].mean(0)
        up_on_leg /= np.linalg.norm(up_on_leg)
        flat = np.cross(up_on_leg, rng.standard_normal(3))
        flat /= np.linalg.norm(flat)  # a direction at 90 deg to it
        R_leg = Rotation.align_vectors([[0, 0, 1]], [up_on_leg])[0]  # sensor -> world
        R_table = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi)) * Rotation.align_vectors([[0, 0, 1]], [flat])[0]
        s = 0.5 - 0.5 * np.cos(np.pi * np.arange(n_s) / n_s)
        R = Rotation.concatenate([Rotation.concatenate([R_table] * n_t),
                                  Slerp([0, 1], Rotation.concatenate([R_table, R_leg]))(s)])
        acc = R.inv().apply([0, 0, 9.81]) + 0.02 * rng.standard_normal((len(R), 3))
        w = (R[:-1].inv() * R[1:]).as_rotvec() * fs
        gyr = np.vstack([w, w[-1:]]) + rec.gyr(seg)[:50].mean(0) + 0.002 * rng.standard_normal((len(R), 3))
        parts[seg] = (acc, gyr)
    n = n_t + n_s
    t = np.concatenate([np.arange(n) / fs, rec.t_s - rec.t_s[0] + n / fs])
    return Recording(t, np.vstack([parts["thigh"][0], rec.thigh_acc_m_s2]), np.vstack([parts["thigh"][1], rec.thigh_gyr_rad_s]),
                     np.vstack([parts["shank"][0], rec.shank_acc_m_s2]), np.vstack([parts["shank"][1], rec.shank_gyr_rad_s]),
                     side=rec.side), n


@pytest.mark.parametrize("motion,seed", [("walking", 1), ("walking", 2), ("running", 3), ("squats", 1)])
def test_a_table_before_strapping_is_not_taken_for_standing(motion, seed):
    trial = simulate_trial(motion, 30.0, 200.0, seed=seed)
    truth = trial.knee_flexion_deg
    rec, n = on_a_table_first(trial.recording, seed)
    result = process(rec)
    q = result.calibration.quality
    assert q["standing_s"][0] >= TABLE_S + STRAP_S - 0.1  # the standing on the leg, not the table
    assert q["on_leg_from_s"] == q["standing_s"][0]
    assert any("table" in w for w in result.warnings)
    err = result.knee_flexion_deg[n:] - truth
    assert np.sqrt(np.mean(err ** 2)) < 3.0  # absolute: the zero is the standing on the leg
    plain = process(trial.recording).knee_flexion_deg - truth
    assert np.sqrt(np.mean((err - err.mean()) ** 2)) < np.sqrt(np.mean((plain - plain.mean()) ** 2)) + 1.0

