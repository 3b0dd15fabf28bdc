"""A logger started with the sensors lying on a table, then strapped on (simulate.with_table_start):
the simulated table is what it says, and calibration from the motion does not take the table
for standing (it would set the zero, and the axis signs, from it): the angles after the strapping
are as without the table, and a warning says so."""

import numpy as np
import pytest

from kneetrack.pipeline import process
from kneetrack.simulate import simulate_trial, with_table_start
from kneetrack.simulate.donning import skin_normal_sensor

TABLE_S, STRAP_S = 4.0, 2.0


def test_the_simulated_table_and_strapping_are_physical():
    trial = simulate_trial("walking", 12.0, 200.0, seed=5)
    out = with_table_start(trial, TABLE_S, STRAP_S, seed=5)
    rec, n = out.recording, int(TABLE_S * 200) + int(STRAP_S * 200)
    ath = trial.athlete
    on_table = out.t_s < TABLE_S - 0.01
    for seg, mount, imu in (("thigh", ath.thigh_mount, ath.thigh_imu), ("shank", ath.shank_mount, ath.shank_imu)):
        acc = rec.acc(seg)[on_table].mean(0) - imu.acc_bias_m_s2
        assert np.linalg.norm(acc) == pytest.approx(9.81, abs=0.02)
        assert np.degrees(np.arccos(acc @ skin_normal_sensor(mount) / np.linalg.norm(acc))) < 1.0  # lies on its skin side
        np.testing.assert_allclose(rec.gyr(seg)[on_table].mean(0), imu.gyr_bias_rad_s, atol=2e-3)
        # the strapping ends in the trial's first pose: the specific force carries on smoothly
        assert np.linalg.norm(rec.acc(seg)[n - 1] - trial.recording.acc(seg)[:50].mean(0)) < 0.5
    np.testing.assert_array_equal(rec.thigh_gyr_rad_s[n:], trial.recording.thigh_gyr_rad_s)
    np.testing.assert_allclose(out.t_s[n:], trial.t_s + n / 200.0)
    assert np.isnan(out.knee_flexion_deg[:n]).all() and not np.isnan(out.knee_flexion_deg[n:]).any()
    assert [s[0] for s in out.segments[:2]] == ["table", "strapping"]
    from kneetrack.simulate import with_table_end

    end = with_table_end(trial, TABLE_S, STRAP_S, seed=5)
    m = len(trial.t_s)
    off = end.t_s >= end.segments[-1][1]
    acc = end.recording.shank_acc_m_s2[off].mean(0) - ath.shank_imu.acc_bias_m_s2
    assert np.degrees(np.arccos(acc @ skin_normal_sensor(ath.shank_mount) / np.linalg.norm(acc))) < 1.0
    assert np.linalg.norm(end.recording.shank_acc_m_s2[m] - trial.recording.shank_acc_m_s2[-50:].mean(0)) < 0.5
    assert np.isnan(end.knee_flexion_deg[m:]).all() and np.all(np.diff(end.t_s) > 0)


@pytest.mark.parametrize("motion,seed", [("walking", 1), ("walking", 2), ("running", 3), ("squats", 1)])
def test_a_table_before_strapping_is_not_taken_for_standing(motion, seed):
    trial = simulate_trial(motion, 30.0, 200.0, seed=seed)
    out = with_table_start(trial, TABLE_S, STRAP_S, seed=seed)
    on_leg = out.t_s >= TABLE_S + STRAP_S
    result = process(out.recording)
    q = result.calibration.quality
    assert q["standing_s"][0] >= TABLE_S + STRAP_S - 0.1  # the standing on the leg, not the table
    assert q["on_leg_from_s"] == q["standing_s"][0]
    assert any("table" in w for w in result.warnings)
    err = result.knee_flexion_deg[on_leg] - out.knee_flexion_deg[on_leg]
    assert np.sqrt(np.mean(err ** 2)) < 3.0  # absolute: the zero is the standing on the leg
    plain = process(trial.recording).knee_flexion_deg - trial.knee_flexion_deg
    assert np.sqrt(np.mean((err - err.mean()) ** 2)) < np.sqrt(np.mean((plain - plain.mean()) ** 2)) + 1.0


@pytest.mark.parametrize("motion,seed", [("walking", 2), ("running", 2), ("squats", 2), ("jumps", 3)])
def test_taking_the_sensors_off_before_the_logger_stops(motion, seed):
    """The unstrapping and the table at the end are neither fitted nor in the zero and sign statistics."""
    from kneetrack.simulate import with_table_end

    trial = simulate_trial(motion, 30.0, 200.0, seed=seed)
    out = with_table_end(with_table_start(trial, TABLE_S, STRAP_S, seed=seed), TABLE_S, STRAP_S, seed=seed)
    on_leg = ~np.isnan(out.knee_flexion_deg)
    assert [s[0] for s in out.segments[-2:]] == ["unstrapping", "table"]
    result = process(out.recording)
    q = result.calibration.quality
    assert q["on_leg_until_s"] <= out.segments[-2][1] + 0.2  # before the unstrapping (0.2 s window smear)
    assert sum("table" in w for w in result.warnings) == 2
    err = result.knee_flexion_deg[on_leg] - out.knee_flexion_deg[on_leg]
    assert np.sqrt(np.mean(err ** 2)) < 3.0
