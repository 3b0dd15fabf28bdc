"""The simulator's drills (kneetrack.simulate.drills) and the calibration from the motion on them.

Known answers: each drill moves the joints as its description says; a jumping jack or a side hop
tilts the knee's flexion axis with the abducted hip, so the calibration from the motion holds the
axes horizontal in the standing period only, and still finds them; gait keeps the per-sample prior.
"""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.calibration import calibrate
from kneetrack.estimators.fusion.motion_calibration import calibrate_from_motion
from kneetrack.pipeline import process
from kneetrack.rotations import angle_between_deg
from kneetrack.simulate import DRILLS, MOTIONS, random_athlete, simulate_trial, with_soft_tissue_rotation
from kneetrack.simulate.drills import GENERATORS
from kneetrack.simulate.kinematics import forward_kinematics


def _kinematics(motion: str, seed: int = 3, side: str = "right"):
    ath = random_athlete(seed, side=side)
    t = np.arange(0.0, 30.0, 0.002)
    return ath, t, GENERATORS[motion](t, 30.0, ath, np.random.default_rng(seed))


def test_the_drills_are_their_own_motions_and_leave_the_others_alone():
    assert set(DRILLS) == set(GENERATORS) and not set(DRILLS) & set(MOTIONS)
    for motion in DRILLS:
        ath, t, kin = _kinematics(motion)
        quiet = t < 0.5  # every motion starts in quiet standing
        assert np.allclose(np.degrees(kin.knee_rad[quiet]), ath.standing_knee_deg, atol=0.01)
        assert np.allclose(kin.hip_rad[quiet], 0.0, atol=1e-6)


@pytest.mark.parametrize("side", ["right", "left"])
def test_jumping_jacks_spread_the_legs_outwards_in_flight(side):
    ath, t, kin = _kinematics("jumping_jacks", side=side)
    abd = np.degrees(kin.hip_rad[:, 1])
    assert 15.0 <= abd.max() <= 27.0 and abd.min() > -0.5  # abduction only
    poses = forward_kinematics(ath, kin)
    lateral = ath.lateral_sign * (poses.knee_m[:, 0] - poses.hip_m[:, 0])
    assert lateral[np.argmax(abd)] > 0.1  # the knee out to the side of its own hip, on either leg
    knee = np.degrees(kin.knee_rad) - ath.standing_knee_deg
    assert 10.0 <= knee.max() <= 30.0  # the knees bend a little at each landing
    assert len(kin.events["landing_s"]) >= 50  # two landings per jack, ~1 s per jack


def test_side_hops_bound_sideways_onto_a_deep_single_leg_stance():
    ath, t, kin = _kinematics("side_hops")
    x = kin.pelvis_pos_m[:, 0]
    assert 0.6 <= x.max() - x.min() <= 1.2  # the body moves from one foot to the other
    knee = np.degrees(kin.knee_rad)
    landing = np.array(kin.events["landing_s"])
    stance = np.isin(np.round(t, 3), np.round(landing[:, None] + np.arange(0.0, 0.4, 0.002), 3))
    assert knee[stance].max() >= 40.0 and knee.max() <= 95.0


def test_a_figure_of_eight_turns_both_ways():
    ath, t, kin = _kinematics("figure_eight")
    yaw = np.degrees(kin.pelvis_rad[:, 2])
    assert yaw.max() > 200.0 or yaw.min() < -200.0  # a whole loop one way...
    turn = np.diff(yaw)
    assert (turn > 0).any() and (turn < 0).any()  # ...and back the other
    speed = np.linalg.norm(np.diff(kin.pelvis_pos_m[:, :2], axis=0), axis=1) / np.diff(t)
    assert 0.9 <= np.percentile(speed, 50) <= 1.4  # walking pace along the path


def test_high_knees_lift_the_thigh_to_about_horizontal():
    ath, t, kin = _kinematics("high_knees")
    assert 60.0 <= np.degrees(kin.hip_rad[:, 0]).max() <= 100.0
    assert 95.0 <= np.degrees(kin.knee_rad).max() <= 125.0


@pytest.mark.slow
@pytest.mark.parametrize("motion,prior", [("jumping_jacks", "standing"), ("side_hops", "standing"),
                                          ("walking", "every sample")])
def test_a_motion_that_tilts_the_axis_is_fitted_with_it_horizontal_only_when_standing(motion, prior):
    """With the per-sample prior (the axis horizontal at every sample, right for gait) the jumping
    jacks' and side hops' thigh axes come out 20-40 deg off; held horizontal only in the standing
    period they are within a few degrees."""
    for i, seed in enumerate((101, 103)):
        ath = random_athlete(seed, side="right" if i == 0 else "left")
        trial = simulate_trial(motion, 30.0, 1000.0, ath, seed)
        q = calibrate_from_motion(trial.recording).quality
        assert q["axis_horizontal_prior"] == prior
        truth = [m.R_segment_sensor.T @ [1.0, 0.0, 0.0] for m in (ath.thigh_mount, ath.shank_mount)]
        for key, axis in zip(("flexion_axis_thigh_sensor", "flexion_axis_shank_sensor"), truth):
            assert angle_between_deg(q[key], axis, lines=True) < 4.0
        result = process(trial.recording)
        err = result.knee_flexion_deg - trial.knee_flexion_deg
        assert np.sqrt(np.mean((err - err.mean()) ** 2)) < 1.5
        if prior != "every sample":
            assert result.calibration.quality["confidence"] <= 0.6  # less holds the axis: at most "medium"


@pytest.mark.slow
def test_a_jumping_jack_trial_does_not_refine_the_aa_axes():
    """The trial's own hinge fit of jumping jacks is 10-18 deg off (the hip moves more than the
    knee): a still + AA calibration keeps its own axes (on seed 101 with soft tissue, refined: 8.1 deg RMSE)."""
    seed = 101
    ath = with_soft_tissue_rotation(random_athlete(seed, side="right"), seed, 1.0)
    cal = calibrate(simulate_trial("still", 10.0, 1000.0, ath, seed).recording,
                    simulate_trial("aa", 20.0, 1000.0, ath, seed).recording, side=ath.side)
    trial = simulate_trial("jumping_jacks", 30.0, 1000.0, ath, seed)
    result = process(trial.recording, calibration=cal)
    assert "flexion_axes_refined" not in result.calibration.quality
    err = result.knee_flexion_deg - trial.knee_flexion_deg
    assert np.sqrt(np.mean((err - err.mean()) ** 2)) < 1.0
