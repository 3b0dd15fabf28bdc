"""Plausibility checks (kneetrack.checks): results no knee produces are told, a real trial is
not warned about. benchmarks/side_check.py and calibration_check.py give the rates."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.calibration import calibrate
from kneetrack.checks import (
    calibration_mismatch_warning,
    mirrored_side_warning,
    out_of_range_warning,
    plausibility_warnings,
)
from kneetrack.pipeline import process
from kneetrack.simulate import random_athlete, simulate_trial


def _athlete_trials(seed: int, side: str = "right"):
    ath = random_athlete(seed, side=side)
    rec = {m: simulate_trial(m, d, sampling_rate_hz=200.0, athlete=ath, seed=seed)
           for m, d in (("still", 10.0), ("aa", 20.0), ("walking", 15.0))}
    return rec, calibrate(rec["still"].recording, rec["aa"].recording, side=side)


@pytest.fixture(scope="module")
def two_athletes():
    return _athlete_trials(104), _athlete_trials(107)


def test_own_calibration_gets_no_warning(two_athletes):
    (trials, cal), _ = two_athletes
    res = process(trials["walking"].recording, calibration=cal)
    assert plausibility_warnings(trials["walking"].recording, res.knee_flexion_deg, cal) == []


def test_another_athletes_calibration_is_told(two_athletes):
    (trials, _), (_, other) = two_athletes
    w = calibration_mismatch_warning(trials["walking"].recording, other)
    assert w is not None and "does not fit this trial" in w and "process without them" in w
    res = process(trials["walking"].recording, calibration=other)
    assert any("does not fit this trial" in x for x in res.warnings)


def test_a_calibration_from_the_motion_is_not_checked_against_itself(two_athletes):
    (trials, _), _ = two_athletes
    res = process(trials["walking"].recording)
    assert res.calibration.source == "motion"
    assert calibration_mismatch_warning(trials["walking"].recording, res.calibration) is None
    assert mirrored_side_warning(-res.knee_flexion_deg, res.calibration) is None


def test_an_angle_where_no_knee_goes_is_told():
    t = np.linspace(0, 10, 2001)
    knee = 30 + 30 * np.sin(2 * np.pi * t)
    assert out_of_range_warning(knee) is None
    assert out_of_range_warning(np.r_[knee, np.full(20, 175.0)]) is None  # 1 %: a glitch, not a knee
    w = out_of_range_warning(180.0 - knee)  # a knee read from the wrong zero: near +-180 deg
    assert w is not None and "where no knee goes" in w and "swapped" in w


def test_the_paper_methods_drift_is_not_blamed_on_the_calibration():
    t = np.linspace(0, 10, 2001)
    drifted = 30 + 30 * np.sin(2 * np.pi * t) + 25 * t  # the paper's EKF in running: the angle walks away
    w = out_of_range_warning(drifted, "paper")
    assert w is not None and "drifted" in w and "--method fusion" in w and "swapped" not in w


def test_a_sensor_turned_round_since_the_calibration_is_told(two_athletes):
    from scipy.spatial.transform import Rotation

    from kneetrack.recording import Recording

    (trials, cal), _ = two_athletes
    rec = trials["walking"].recording
    flip = Rotation.from_rotvec(np.pi * cal.R_jcs_shank[2]).as_matrix()  # 180 deg about the shank
    turned = Recording(rec.t_s, rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2 @ flip,
                       rec.shank_gyr_rad_s @ flip, side=rec.side)
    w = calibration_mismatch_warning(turned, cal)
    assert w is not None and "points the other way" in w and "turned round" in w


@pytest.mark.parametrize("tilt_deg, told", [(4.0, False), (16.0, True)])
def test_a_sensor_that_slipped_since_the_still_trial_is_told(two_athletes, tilt_deg, told):
    """The thigh sensor turned about the flexion axis since the still trial (it slipped round the
    thigh): the axes still agree, but in the trial's standing it sees the vertical elsewhere. A few
    degrees is how differently one stands twice; 16 deg is not."""
    from dataclasses import replace

    from kneetrack.rotations import rot_x

    (trials, cal), _ = two_athletes
    walk = trials["walking"].recording
    slipped = replace(cal, R_jcs_thigh=rot_x(np.radians(tilt_deg)) @ cal.R_jcs_thigh)
    res = process(walk, calibration=slipped)
    hits = [w for w in res.warnings if "while standing" in w]
    assert bool(hits) is told, res.warnings
    if told:
        assert "16° (thigh)" in hits[0] and "slip" in hits[0] and "process without them" in hits[0]
    assert not any("flexion axis this trial's own motion gives" in w for w in res.warnings)


def _turned_round(rec, cal):
    from scipy.spatial.transform import Rotation

    from kneetrack.recording import Recording

    flip = Rotation.from_rotvec(np.pi * cal.R_jcs_shank[2]).as_matrix()  # 180 deg about the shank
    return Recording(rec.t_s, rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2 @ flip,
                     rec.shank_gyr_rad_s @ flip, side=rec.side)


def test_a_sensor_turned_round_is_told_in_jumps_from_the_range_of_motion(monkeypatch):
    """When the knee-centre accelerations leave the trial's own relative sign undecided (forced
    here: since the lever arms are bounded to the leg they decide every simulated jumps trial),
    the range-of-motion rule of planar motions decides it, clear-cut (one sign gives more than
    twice the other's range): that is trusted, so the turned-round sensor is told."""
    from kneetrack.estimators.fusion import motion_calibration
    from kneetrack.estimators.fusion.axis_refinement import trial_hinge_fit
    from kneetrack.estimators.fusion.motion_calibration import PLANAR_SIGN_RULE
    from kneetrack.simulate import simulate_session

    monkeypatch.setattr(motion_calibration, "_SIGN_MARGIN_DECISIVE", 1.01)
    ath = random_athlete(102, side="left")
    ses = simulate_session(ath, seed=102, durations={"jumps": 30.0})
    cal = calibrate(ses["still"].recording, ses["aa"].recording, side="left")
    turned = _turned_round(ses["jumps"].recording, cal)
    fit = trial_hinge_fit(turned, cal, split_half=False)
    assert fit.quality["axis_sign_rule"] == PLANAR_SIGN_RULE and fit.quality["axis_sign_margin"] >= 0.5
    w = calibration_mismatch_warning(turned, cal)
    assert w is not None and "turned round" in w
    assert calibration_mismatch_warning(ses["jumps"].recording, cal) is None


def _leg_swing(t_s, duration_s, athlete, rng, knee_base_deg=30.0, knee_amp_deg=30.0):
    """Standing on the other leg, the measured leg swings forwards and back in the air (open
    chain: thigh and shank turn the same way, which the range-of-motion rule would misread); the
    knee bends most in the backswing."""
    from kneetrack.simulate.kinematics import smootherstep, standing

    kin = standing(t_s, athlete)
    env = smootherstep((t_s - 1.0) / 1.5) * smootherstep((duration_s - 1.0 - t_s) / 1.5)
    phase = 2.0 * np.pi * 0.9 * t_s
    kin.hip_rad[:, 0] = np.deg2rad(35.0) * np.sin(phase) * env
    kin.knee_rad = kin.knee_rad + np.deg2rad(knee_base_deg - knee_amp_deg * np.sin(phase)) * env
    return kin


@pytest.mark.parametrize("seed", [101, 102, 105])
def test_leg_swings_in_the_air_are_not_mistaken_for_a_turned_sensor(monkeypatch, seed):
    """Open-chain planar motion: the accelerations decide the relative sign (the range-of-motion
    rule would choose the wrong one), so neither a false 'turned round' warning with the own
    calibration nor a mirrored shank calibrated from the motion."""
    import kneetrack.simulate.session as session
    from kneetrack.simulate import simulate_session

    side = "right" if seed % 2 else "left"
    ath = random_athlete(seed, side=side)
    ses = simulate_session(ath, seed=seed, durations={"squats": 5.0})
    cal = calibrate(ses["still"].recording, ses["aa"].recording, side=side)
    plain = session._generator
    monkeypatch.setattr(session, "_generator", lambda m: _leg_swing if m == "swing" else plain(m))
    monkeypatch.setattr(session, "_check_motion", lambda m: None)
    swing = simulate_trial("swing", 20.0, 1000.0, ath, seed)
    assert np.ptp(swing.knee_flexion_deg) > 50.0
    res = process(swing.recording, calibration=cal)
    assert res.warnings == []
    own = process(swing.recording)
    assert own.calibration.quality["axis_sign_rule"] == "knee-centre acceleration"
    err = own.knee_flexion_deg - swing.knee_flexion_deg
    assert np.sqrt(np.mean((err - np.median(err)) ** 2)) < 2.0
