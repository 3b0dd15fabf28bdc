"""Rotational soft-tissue artefacts of the simulator (``with_soft_tissue_rotation``): the sensor
turns relative to its bone; the truth stays the bones' knee angle."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kneetrack.calibration import calibrate
from kneetrack.errors import InputError
from kneetrack.pipeline import process
from kneetrack.simulate import random_athlete, simulate_session, simulate_trial, with_soft_tissue_rotation
from kneetrack.simulate.athlete import SoftTissue


def test_scale_zero_changes_nothing():
    athlete = random_athlete(4)
    assert with_soft_tissue_rotation(athlete, 4, 0.0) is athlete
    a = simulate_trial("running", 3.0, 500.0, athlete, 4).recording
    b = simulate_trial("running", 3.0, 500.0, with_soft_tissue_rotation(athlete, 4, 0.0), 4).recording
    assert np.array_equal(a.thigh_gyr_rad_s, b.thigh_gyr_rad_s) and np.array_equal(a.shank_acc_m_s2, b.shank_acc_m_s2)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), 1e6])
def test_a_negative_scale_is_refused(bad):
    with pytest.raises(InputError, match="scale"):
        with_soft_tissue_rotation(random_athlete(1), 1, bad)


def test_draws_are_seeded_and_bounded():
    a = with_soft_tissue_rotation(random_athlete(7), 7, 1.0)
    b = with_soft_tissue_rotation(random_athlete(7), 7, 1.0)
    assert np.array_equal(a.thigh_tissue.rotation_per_knee, b.thigh_tissue.rotation_per_knee)
    assert np.all(np.abs(a.thigh_tissue.rotation_per_knee) <= 0.04)
    assert np.all(np.abs(a.shank_tissue.rotation_per_knee) <= 0.02)
    assert 0.0 < np.rad2deg(a.thigh_tissue.wobble_rad) <= 1.3
    assert "soft_tissue_rotation" in a.summary() and "soft_tissue_rotation" not in random_athlete(7).summary()


def _thigh_turning_with_knee(athlete, per_knee):
    tissue = dataclasses.replace(athlete.thigh_tissue, rotation_per_knee=np.asarray(per_knee, float))
    return dataclasses.replace(athlete, thigh_tissue=tissue)


def test_the_sensor_orientation_is_bone_times_skin_times_mount():
    """Known answer: a thigh sensor turning 0.05 rad per rad of knee flexion about the segment's
    Y axis sits at R_thigh @ R_y(0.05 knee) @ R_segment_sensor."""
    athlete = _thigh_turning_with_knee(random_athlete(3), [0.0, 0.05, 0.0])
    trial = simulate_trial("walking", 4.0, 200.0, athlete, 3, keep_truth=True)
    poses = trial.extras["poses_at_samples"]
    skin = Rotation.from_rotvec(np.outer(np.deg2rad(trial.knee_flexion_deg), [0.0, 0.05, 0.0])).as_matrix()
    expected = poses["R_thigh"] @ skin @ athlete.thigh_mount.R_segment_sensor
    np.testing.assert_allclose(trial.extras["thigh_truth"].R_world_sensor, expected, atol=1e-9)
    # the shank's sensor (no artefact) is unaffected
    np.testing.assert_allclose(trial.extras["shank_truth"].R_world_sensor,
                               poses["R_shank"] @ athlete.shank_mount.R_segment_sensor, atol=1e-12)
    # and the gyroscope is that orientation's rate: integrated, it turns the first orientation into the last
    truth = trial.extras["thigh_truth"]
    R = truth.R_world_sensor[0]
    for w in truth.gyr_rad_s[1:]:
        R = R @ Rotation.from_rotvec(w / 200.0).as_matrix()
    assert np.rad2deg(Rotation.from_matrix(R.T @ truth.R_world_sensor[-1]).magnitude()) < 1.0


@pytest.mark.parametrize("side", ["right", "left"])
def test_a_thigh_sensor_turning_with_the_shank_shrinks_the_measured_flexion(side):
    """Physics: the simulator flexes the knee as R_shank = R_thigh @ R_x(-knee). A thigh sensor
    turned by R_x(-0.06 knee) follows the shank by 6 %, so the sensors see 94 % of the bones'
    flexion; the estimator, calibrated with still + AA, measures what the sensors see."""
    athlete = _thigh_turning_with_knee(random_athlete(11, side=side), [-0.06, 0.0, 0.0])
    ses = simulate_session(athlete, seed=11, durations={"still": 10.0, "aa": 20.0, "walking": 20.0})
    cal = calibrate(ses["still"].recording, ses["aa"].recording, side=side)
    est = process(ses["walking"].recording, calibration=cal).knee_flexion_deg
    truth = ses["walking"].knee_flexion_deg
    slope = np.polyfit(truth, est, 1)[0]
    assert slope == pytest.approx(0.94, abs=0.01)


def test_the_wobble_follows_each_foot_strike():
    """The rotational wobble rings after heel strikes and is absent while standing."""
    base = random_athlete(5)
    tissue = dataclasses.replace(base.shank_tissue, wobble_rad=float(np.deg2rad(2.0)), wobble_axis=np.array([0.0, 0.0, 1.0]))
    athlete = dataclasses.replace(base, shank_tissue=tissue)
    plain = simulate_trial("walking", 10.0, 1000.0, base, 5)
    wobbly = simulate_trial("walking", 10.0, 1000.0, athlete, 5)
    diff = np.linalg.norm(wobbly.recording.shank_gyr_rad_s - plain.recording.shank_gyr_rad_s, axis=1)
    t = plain.t_s
    contacts = np.asarray(plain.events["initial_contact_s"])
    near = np.zeros_like(t, bool)
    for tc in contacts:
        near |= (t >= tc) & (t < tc + 0.15)
    assert np.rad2deg(diff[near].max()) > 50.0  # 2 deg at ~25 Hz rings at a few hundred deg/s
    assert np.rad2deg(diff[~near & (t < contacts[0] - 0.2)].max()) < 1e-6  # standing before the first step
    assert isinstance(tissue, SoftTissue) and tissue.rotates


@pytest.mark.parametrize("seed", [309, 311])
def test_calibration_from_jumps_survives_ringing_soft_tissue(seed):
    """Jump landings make the skin under the sensors ring (the wobble). The relative sign of the
    two flexion axes comes from the knee-centre acceleration test, whose angular accelerations
    amplify that ringing: on full-rate signals these two athletes got the wrong sign
    (13.6 and 16.2 deg RMSE, unwarned). Low-passed to the bones' motion, they get the right one."""
    athlete = with_soft_tissue_rotation(random_athlete(seed, side="right"), seed, 1.0)
    trial = simulate_trial("jumps", 30.0, 1000.0, athlete, seed)
    res = process(trial.recording)
    err = res.knee_flexion_deg - trial.knee_flexion_deg
    assert np.sqrt(np.mean((err - np.median(err)) ** 2)) < 2.5
    assert not any("uncertain" in w for w in res.warnings)
