"""Sitting or standing (``kneetrack.estimators.fusion.posture``): a recording that starts seated and stands
up has quiet periods in two postures; the seated one passes for standing and, taken as the zero,
mirrors the angle. Standing up lifts the thigh sensor, and that tells the two apart."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.estimators.fusion.motion_calibration import _verticals, block_average, standing_bias
from kneetrack.estimators.fusion.on_leg import quiet_periods
from kneetrack.estimators.fusion.posture import height_change_m
from kneetrack.pipeline import process
from test_fusion import FS, imu_recording, rot_x, rot_y

HIP_SEATED_M, HIP_RISE_M = 0.5, 0.4
THIGH_SENSOR_M = np.array([0.07, 0.0, -0.22])  # in the thigh frame, from the hip
KNEE_M, SHANK_SENSOR_M = 0.45, np.array([0.04, 0.05, -0.15])  # the shank sensor from the knee


def _smooth(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def sit_to_stand(reps=5, sit0=3.0, rise=1.2, stand=1.5, sit=1.5, start_standing=False, march=0.0, seed=0):
    """Seated (hip and knee at 90 deg, shank hanging) and standing, ``reps`` times, quiet in
    each posture; the pelvis rises by 0.4 m. ``march``: seconds of marching on the spot (knee
    and hip swinging) before the first standing turns quiet. IMU signals by differentiating
    positions."""
    cycle = 2 * rise + stand + sit
    t = np.arange(int((sit0 + reps * cycle + march) * FS)) / FS
    up = np.zeros_like(t)  # 0 seated, 1 standing
    for r in range(reps):
        t0 = sit0 + r * cycle + (march if r else 0.0)
        up = np.maximum(up, _smooth((t - t0) / rise) * (1.0 - _smooth((t - t0 - rise - stand - (0.0 if r else march)) / rise)))
    if start_standing:
        up = 1.0 - up
    t_m = t - sit0 - rise
    swing = np.where((t_m > 0) & (t_m < march), np.sin(np.pi * np.clip(t_m / max(march, 1e-9), 0, 1)), 0.0)
    swing = swing * np.sin(2.0 * np.pi * 1.0 * t_m) ** 2
    hip = np.radians(90.0) * (1.0 - up) + np.radians(15.0) * np.sin(np.pi * up) + np.radians(25.0) * swing
    knee = np.radians(90.0) * (1.0 - up) + np.radians(50.0) * swing
    R_t = np.array([rot_x(h) @ rot_y(a) for h, a in zip(hip, np.radians(2.0) * np.sin(0.7 * t))])
    R_s = np.array([Rt @ rot_x(-k) for Rt, k in zip(R_t, knee)])
    hip_c = np.stack([np.zeros_like(t), -0.3 * (1.0 - up), HIP_SEATED_M + HIP_RISE_M * up], axis=1)
    knee_c = hip_c + np.einsum("nij,j->ni", R_t, [0.0, 0.0, -KNEE_M])
    thigh = (R_t, hip_c + np.einsum("nij,j->ni", R_t, THIGH_SENSOR_M))
    shank = (R_s, knee_c + np.einsum("nij,j->ni", R_s, SHANK_SENSOR_M))
    return imu_recording(t, thigh, shank, np.random.default_rng(seed)), np.degrees(knee)


def test_standing_up_lifts_the_thigh_sensor_by_what_the_geometry_says():
    """Seated, the thigh sensor is at hip height (the thigh horizontal, the sensor on its side);
    standing, 0.22 m below a hip 0.4 m higher: +0.18 m. The shank sensor hangs 0.15 m below the
    knee in both; the knee drops from hip height to 0.45 m below the raised hip: -0.05 m."""
    rec, _ = sit_to_stand()
    coarse = block_average(rec)
    periods = quiet_periods(coarse)
    _, b1, b2 = standing_bias(coarse, periods)
    g1, g2 = _verticals(coarse, b1, b2)
    up_thigh = HIP_RISE_M + THIGH_SENSOR_M[2]
    up_shank = (HIP_SEATED_M + HIP_RISE_M - KNEE_M) - HIP_SEATED_M
    for k, sign in ((1, 1.0), (2, -1.0), (3, 1.0)):  # stand up, sit down, stand up
        assert height_change_m(coarse, g1, "thigh", periods[k - 1], periods[k]) == pytest.approx(sign * up_thigh, abs=0.01)
        assert height_change_m(coarse, g2, "shank", periods[k - 1], periods[k]) == pytest.approx(sign * up_shank, abs=0.01)


@pytest.mark.parametrize("kw", [{}, {"reps": 2}, {"sit0": 1.2}, {"start_standing": True}])
def test_a_recording_that_starts_seated_is_not_mirrored(kw):
    """Seated first, the seated quiet period used to be the zero: 0 deg seated, 90 deg standing,
    r = -1, with no warning. The standing after it, where the thigh sensor is higher, is the zero."""
    rec, truth = sit_to_stand(**kw)
    res = process(rec)
    assert np.corrcoef(res.knee_flexion_deg, truth)[0, 1] > 0.999
    assert np.sqrt(np.mean((res.knee_flexion_deg - truth) ** 2)) < 1.0
    assert res.warnings == []


def test_two_postures_too_far_apart_to_follow_are_warned():
    """The seated quiet period and the next standing one more than 5 s apart (the height is not
    followed that far): the seated zero stays, and a warning says the angle may be mirrored."""
    from kneetrack.estimators.fusion.posture import straight_leg_standing

    rec, _ = sit_to_stand()
    coarse = block_average(rec)
    periods = quiet_periods(coarse)
    _, b1, b2 = standing_bias(coarse, periods)
    g1, g2 = _verticals(coarse, b1, b2)
    assert straight_leg_standing(coarse, g1, g2, periods, periods[0]) == (periods[1], None)
    far = [periods[0], periods[3]]  # seated, then the second standing, 6.4 s later
    assert far[1][0] - far[0][1] > 5.0
    standing, warning = straight_leg_standing(coarse, g1, g2, far, far[0])
    assert standing == far[0] and "two postures" in warning and "mirrored" in warning
    # the first posture clearly the upright one in the motion (gait, then a seated rest): nothing to say
    upright = coarse.thigh_acc_m_s2[(coarse.t_s > far[0][0]) & (coarse.t_s < far[0][1])].mean(0)
    assert straight_leg_standing(coarse, g1, g2, far, far[0], motion_vertical=upright) == (far[0], None)
    # standing first: the seated posture after it is lower, nothing to say
    assert straight_leg_standing(coarse, g1, g2, periods[1:], periods[1]) == (periods[1], None)
