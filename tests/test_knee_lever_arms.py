"""The relative sign of the calibration from the motion: the knee-centre acceleration test fits
each sensor's lever arm to the knee, bounded to the leg (the knee below the thigh sensor, above the
shank sensor). Known answers: the bounded least squares, the simulator's sensor positions, and
trials whose unbounded fit took the wrong sign."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from kneetrack.estimators.fusion.sign_test import LEVER_ARM_SLACK_M, _bounded_lstsq
from kneetrack.pipeline import process
from kneetrack.simulate import random_athlete, simulate_session, simulate_trial, with_soft_tissue_rotation


@pytest.mark.parametrize("seed", range(6))
def test_bounded_least_squares_matches_scipy(seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(60, 4))
    b = A @ rng.normal(size=4) * 2.0 + rng.normal(size=60) * 0.3
    x = _bounded_lstsq(A, b, upper={0: 0.1}, lower={2: -0.1})
    lo, hi = np.full(4, -np.inf), np.full(4, np.inf)
    hi[0], lo[2] = 0.1, -0.1
    ref = lsq_linear(A, b, bounds=(lo, hi), tol=1e-12).x
    np.testing.assert_allclose(x, ref, atol=1e-7)


def test_bounded_least_squares_is_plain_least_squares_inside_the_bounds():
    A = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    b = A @ np.array([-0.3, 0.2])
    np.testing.assert_allclose(_bounded_lstsq(A, b, upper={0: 0.0}, lower={1: 0.0}), [-0.3, 0.2], atol=1e-12)
    # the optimum outside a bound: that bound holds, the rest is refitted
    np.testing.assert_allclose(_bounded_lstsq(A, b, upper={0: -0.5}, lower={}), [-0.5, 0.3], atol=1e-12)


@pytest.mark.parametrize("seed, side", [(301, "left"), (302, "right"), (7, "left")])
def test_the_fitted_lever_arms_are_where_the_simulator_put_the_sensors(seed, side):
    """Along each segment's long axis the knee centre lies |thigh length - sensor depth| below the
    thigh sensor and the sensor depth above the shank sensor (the simulator's mounts); the
    motion's own fit finds both to within 3.5 cm, in walking and in squats, for either leg."""
    ath = random_athlete(seed, side=side)
    below_thigh_m = -ath.thigh_length_m - ath.thigh_mount.position_m[2]  # negative: the knee is below
    above_shank_m = -ath.shank_mount.position_m[2]
    assert below_thigh_m < -0.1 and above_shank_m > 0.05
    ses = simulate_session(ath, seed=seed, durations={"walking": 30.0, "squats": 30.0})
    for motion in ("walking", "squats"):
        d_thigh, d_shank = process(ses[motion].recording).calibration_quality["knee_lever_arm_m"]
        assert abs(d_thigh - below_thigh_m) < 0.035, motion
        assert abs(d_shank - above_shank_m) < 0.035, motion


@pytest.mark.parametrize("scale, seed, motion", [(2.0, 303, "jumps"), (3.0, 307, "squats"), (3.0, 410, "squats")])
def test_the_wrong_sign_cannot_hide_the_knee_off_the_leg(scale, seed, motion):
    """With soft tissue turning the sensors (2-3x the simulator's assumed amount), the unbounded
    lever arms let the wrong relative sign fit these trials' accelerations best, with the knee
    about a metre below the shank sensor: 20-28 deg RMSE, two of the three unwarned. Bounded to
    the leg, the right sign fits best."""
    side = "right" if seed % 2 == 0 else "left"
    trial = simulate_trial(motion, 30.0, 1000.0, with_soft_tissue_rotation(random_athlete(seed, side=side), seed, scale),
                           seed)
    res = process(trial.recording)
    err = res.knee_flexion_deg - trial.knee_flexion_deg
    assert np.sqrt(np.mean((err - np.median(err)) ** 2)) < 6.0  # the soft tissue's own error, not a wrong sign
    d_thigh, d_shank = res.calibration_quality["knee_lever_arm_m"]
    assert d_thigh <= LEVER_ARM_SLACK_M and d_shank >= -LEVER_ARM_SLACK_M


def _swapped(rec):
    from kneetrack.recording import Recording

    return Recording(rec.t_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s, rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s,
                     side=rec.side)


@pytest.mark.parametrize("motion", ["walking", "squats"])
def test_swapped_thigh_and_shank_files_are_told_and_the_angle_is_the_same(motion):
    """Swapped, the knee fits best above the "thigh" sensor and below the "shank" sensor: a warning
    says so. The angle from the motion does not depend on which sensor is which."""
    ses = simulate_session(random_athlete(11, side="left"), seed=11, durations={motion: 30.0})
    rec = ses[motion].recording
    as_labelled, swapped = process(rec), process(_swapped(rec))
    assert as_labelled.calibration_quality["sensor_roles_margin"] > 0.5
    assert swapped.calibration_quality["sensor_roles_margin"] < -0.5
    assert not any("swapped" in w for w in as_labelled.warnings)
    assert any("sensors look swapped" in w and "knee above the thigh sensor" in w for w in swapped.warnings)
    np.testing.assert_allclose(swapped.knee_flexion_deg, as_labelled.knee_flexion_deg, atol=0.05)


@pytest.mark.parametrize("seed, side", [(105, "left"), (109, "right")])  # told by the axes; by the standing verticals
def test_a_trial_with_swapped_sensors_against_its_calibration_says_swap_them(seed, side):
    from kneetrack.calibration import calibrate

    ses = simulate_session(random_athlete(seed, side=side), seed=seed, durations={"jogging": 30.0})
    cal = calibrate(ses["still"].recording, ses["aa"].recording, side=side)
    res = process(_swapped(ses["jogging"].recording), calibration=cal)
    told = [w for w in res.warnings if "does not fit this trial" in w]
    assert told and "sensors look swapped" in told[0] and "Swap --thigh and --shank" in told[0]
    assert not any("swapped" in w for w in process(ses["jogging"].recording, calibration=cal).warnings)
