"""The still + AA calibration's flexion axes refined with the trial's own hinge fit
(kneetrack.estimators.fusion.axis_refinement): a known misalignment is recovered, the direction, side and
standing zero stay the calibration's, and a fit that disagrees or is poor changes nothing."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from kneetrack.calibration import calibrate
from kneetrack.estimators.fusion.axis_refinement import (
    MAX_REFINE_DEG,
    axis_offsets_deg,
    refined_calibration,
    trial_hinge_fit,
)
from kneetrack.evaluation import compare
from kneetrack.pipeline import process
from kneetrack.rotations import rot_z
from kneetrack.simulate import random_athlete, simulate_trial


def _deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(abs(float(a @ b)) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


@pytest.fixture(scope="module", params=["right", "left"])
def athlete(request):
    side = request.param
    ath = random_athlete(141 if side == "right" else 142, side=side)
    rec = {m: simulate_trial(m, d, sampling_rate_hz=200.0, athlete=ath, seed=ath.seed)
           for m, d in (("still", 10.0), ("aa", 20.0), ("walking", 20.0))}
    return ath, rec, calibrate(rec["still"].recording, rec["aa"].recording, side=side)


def _true_axis(ath, segment: str) -> np.ndarray:
    """The segment's medio-lateral axis (JCS X) in the sensor frame."""
    return ath.mount(segment).R_segment_sensor.T @ np.array([1.0, 0.0, 0.0])


def test_a_known_misalignment_of_the_calibrations_axis_is_recovered(athlete):
    ath, rec, cal = athlete
    walk = rec["walking"].recording
    # the thigh frame turned 15 deg about its vertical: its flexion axis is ~15 deg off, the zero the same
    wrong = replace(cal, R_jcs_thigh=rot_z(np.radians(15.0)) @ cal.R_jcs_thigh)
    assert _deg(wrong.flexion_axis_thigh, _true_axis(ath, "thigh")) > 9.0
    fixed = refined_calibration(wrong, trial_hinge_fit(walk))
    assert _deg(fixed.flexion_axis_thigh, _true_axis(ath, "thigh")) < 4.0
    assert _deg(fixed.flexion_axis_shank, _true_axis(ath, "shank")) < 4.0
    turned = fixed.quality["flexion_axes_refined"]["turned_deg"]
    assert 10.0 < turned["thigh"] < 25.0
    # the direction stays the calibration's (medio-lateral to the right), and the still standing's
    # vertical stays the segment's Z: the standing posture is 0 deg of flexion
    for seg in ("thigh", "shank"):
        old, new = getattr(wrong, f"R_jcs_{seg}"), getattr(fixed, f"R_jcs_{seg}")
        assert new[0] @ old[0] > 0.9
        np.testing.assert_allclose(new @ new.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(new) == pytest.approx(1.0)
        up = new @ old[2]  # the still vertical in the new segment frame
        assert abs(up[1]) < 1e-12 and up[2] > 0.99
    truth = rec["walking"].knee_flexion_deg
    err = {k: compare(walk.t_s, process(walk, calibration=c, params={"refine_axes": False}).knee_flexion_deg,
                      walk.t_s, truth, align_time=False)["rmse_offset_aligned_deg"]
           for k, c in (("wrong", wrong), ("fixed", fixed), ("aa", cal))}
    assert err["fixed"] < 0.8 * err["wrong"] and err["fixed"] < err["aa"] + 0.02


def test_process_refines_a_still_aa_calibration_and_keeps_its_side(athlete):
    ath, rec, cal = athlete
    walk = rec["walking"].recording
    res = process(walk, calibration=cal)
    assert "flexion_axes_refined" in res.calibration.quality
    assert res.calibration.source == cal.source and res.calibration.side == ath.side
    kept = process(walk, calibration=cal, params={"refine_axes": False})
    assert "flexion_axes_refined" not in kept.calibration.quality
    np.testing.assert_array_equal(kept.calibration.R_jcs_thigh, cal.R_jcs_thigh)
    truth = rec["walking"].knee_flexion_deg
    for r in (res, kept):  # flexion positive for both legs, with or without the refinement
        assert np.corrcoef(r.knee_flexion_deg, truth)[0, 1] > 0.99
        assert res.warnings == []


def test_a_fit_far_from_the_calibration_changes_nothing_and_is_told(athlete):
    ath, rec, cal = athlete
    walk = rec["walking"].recording
    far = replace(cal, R_jcs_thigh=rot_z(np.radians(MAX_REFINE_DEG + 15.0)) @ cal.R_jcs_thigh)
    fit = trial_hinge_fit(walk)
    assert max(axis_offsets_deg(far, fit)) > MAX_REFINE_DEG
    assert refined_calibration(far, fit) is far
    res = process(walk, calibration=far)
    assert "flexion_axes_refined" not in res.calibration.quality
    assert any("does not fit this trial" in w for w in res.warnings)


def test_no_fit_or_a_poor_one_changes_nothing(athlete):
    _, rec, cal = athlete
    assert refined_calibration(cal, None) is cal
    fit = trial_hinge_fit(rec["walking"].recording)
    poor = replace(fit, hinge_fit_relative=0.7)
    assert refined_calibration(cal, poor) is cal
    imprecise = replace(fit, axis_split_half_deg=(1.0, 4.0))  # halves 4 deg apart
    assert refined_calibration(cal, imprecise) is cal
    assert poor.quality["hinge_fit_relative"] == 0.7 and imprecise.quality["axis_split_half_deg"] == [1.0, 4.0]
    assert refined_calibration(cal, fit) is not cal and max(fit.quality["axis_split_half_deg"]) < 1.0
    assert trial_hinge_fit(rec["still"].recording) is None  # no knee motion: no fit
    # still and AA recordings themselves are processed with the calibration as it is
    still = process(rec["still"].recording, calibration=cal, params={"knee_motion_expected": False})
    assert "flexion_axes_refined" not in still.calibration.quality


def test_a_recording_with_the_calibration_inside_fits_the_axes_after_the_aa():
    """--calibration auto: the still and AA segments are part of the trial. The AA-rotation turns the
    straight leg about the antero-posterior axis, which a hinge fit takes for the flexion axis; the
    trial's fit therefore starts after the AA (and so does the axis check)."""
    from kneetrack.pipeline import _resolve_calibration
    from kneetrack.simulate.session import simulate_continuous

    ath = random_athlete(143, side="left")
    tr = simulate_continuous(ath, seed=143, motions=("walking", "squats"), sampling_rate_hz=200.0, motion_s=15.0)
    rec = tr.recording
    cal, _ = _resolve_calibration(rec, None, None, None, "fusion", {"calibration": "auto"})
    fit, with_aa = trial_hinge_fit(rec, cal), trial_hinge_fit(rec)
    err = {k: [_deg(getattr(f, f"R_jcs_{seg}")[0], _true_axis(ath, seg)) for seg in ("thigh", "shank")]
           for k, f in (("after the AA", fit), ("with the AA", with_aa))}
    assert max(err["after the AA"]) < 4.0 and fit.quality["axis_horizontal_prior"] == "every sample"
    # with the AA in it, the motion tilts the axis (the abducted leg): the fit holds it horizontal only while
    # standing, and then is not used to refine (fusion.motion_calibration.fit_motion_axes)
    assert with_aa.quality["axis_horizontal_prior"] == "standing" and max(err["with the AA"]) < 4.0
    t0, t1 = cal.quality["segments"]["aa"]
    aa_only = trial_hinge_fit(rec.take((rec.t_s >= t0) & (rec.t_s < t1)))
    assert _deg(aa_only.R_jcs_shank[0], _true_axis(ath, "shank")) > 60.0  # what the AA would teach the fit
    res = process(rec, params={"calibration": "auto"})
    assert "flexion_axes_refined" in res.calibration.quality and res.warnings == []
