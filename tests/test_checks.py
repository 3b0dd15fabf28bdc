"""Plausibility checks (kneetrack.checks): results no knee produces are told, a real trial is
not warned about. benchmarks/side_check.py and calibration_check.py give the rates."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.calibration import calibrate
from kneetrack.checks import (calibration_mismatch_warning, mirrored_side_warning, out_of_range_warning,
                              plausibility_warnings)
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
