"""Plausibility checks of a processed trial: results that no knee produces, so that a wrong
input (the wrong side, two sensors on one segment, a calibration of other sensors) is told,
not passed on as a silent wrong angle (docs/method.md, items 5-7). Pure: no I/O."""

from __future__ import annotations

from typing import Any

import numpy as np

from kneetrack import estimators
from kneetrack.calibration import Calibration
from kneetrack.estimators.base import NOT_FITTED
from kneetrack.recording import Recording, _subsample, _subsample_norms
from kneetrack.rotations import angle_between_deg
from kneetrack.vocab import Segment, Side


def _finite_sample(angle_deg: np.ndarray) -> np.ndarray:
    """The finite values of every k-th sample (at most ~100 000: percentiles of long files stay cheap)."""
    a = _subsample(np.asarray(angle_deg, float))
    return a[np.isfinite(a)]


MIRRORED_BELOW_DEG = -25.0  # a calibrated angle whose 1st percentile is below this, and more than
MIRRORED_RATIO = 2.0  # this many times as far from 0 as its 99th percentile, flexes negatively


def mirrored_side_warning(angle_deg: np.ndarray, cal: Calibration,
                          fix: str = "process again with --side {other} (in the dashboard: the session's leg)"
                          ) -> str | None:
    """With a still + AA calibration the side sets the sign of flexion (the calibration from
    the motion decides it from the motion and needs no side). A knee flexes far more than it
    hyperextends: an angle that goes 25 deg and more the wrong way, twice as far as it goes the
    right way, was processed with the wrong side. The warning, or None."""
    if cal.source == "motion" or len(angle_deg) < 2:
        return None
    finite = _finite_sample(angle_deg)
    if not len(finite):
        return None
    lo, hi = (float(v) for v in np.percentile(finite, [1, 99]))
    if lo >= MIRRORED_BELOW_DEG or -lo <= MIRRORED_RATIO * hi:
        return None
    other = (Side.LEFT if cal.side == Side.RIGHT else Side.RIGHT).value
    return (f"the knee angle bends the wrong way: it goes down to {lo:.0f}° and up to only {hi:.0f}° "
            f"(1st/99th percentile), so flexion came out negative. This looks like a {other} leg processed "
            f"as {cal.side}: {fix.format(other=other)}.")


RIGID_PAIR_RANGE_DEG = 10.0  # a knee angle spanning less than this (1st-99th percentile) ...
RIGID_PAIR_RATE_RAD_S = 1.0  # ... while a sensor turns faster than this (99th percentile)


def rigid_pair_warning(trial: Recording, angle_deg: np.ndarray) -> str | None:
    """Sensors that turn while the knee angle stays put: both on one segment, or one file given
    for both. (A motion with the knee kept straight on purpose, e.g. a straight-leg raise, looks
    the same; the message says so.) The warning, or None."""
    finite = _finite_sample(angle_deg)
    if len(finite) < 2:
        return None
    lo, hi = (float(v) for v in np.percentile(finite, [1, 99]))
    rate = max(float(np.percentile(_subsample_norms(trial.gyr(seg)), 99)) for seg in Segment.values())
    if hi - lo >= RIGID_PAIR_RANGE_DEG or rate <= RIGID_PAIR_RATE_RAD_S:
        return None
    return (f"the knee angle hardly changes ({hi - lo:.1f}° between its 1st and 99th percentile) while the sensors "
            f"turn at up to {np.degrees(rate):.0f}°/s: the two sensors look as if they were on the same segment, or "
            "the same file was given for both. Check which sensor is on the thigh and which on the shank (unless the "
            "knee was kept straight on purpose, e.g. a straight-leg raise).")


KNEE_RANGE_DEG = (-60.0, 170.0)  # no knee hyperextends or flexes beyond these
OUT_OF_RANGE_FRACTION = 0.02  # ... for more than this fraction of the samples


def out_of_range_warning(angle_deg: np.ndarray, method: str | None = None) -> str | None:
    """An angle that spends time where no knee goes (beyond 170 deg of flexion or 60 deg of
    hyperextension, e.g. near +-180 deg): with the fusion method the zero or the frames are not
    this knee's; the paper method's own drift gets there too (jogging, running). The estimator
    ``method`` (None: the default) says why (its ``out_of_range_hint``). The warning, or None."""
    a = _finite_sample(angle_deg)
    if not len(a):
        return None
    lo, hi = KNEE_RANGE_DEG
    out = float(np.mean((a < lo) | (a > hi)))
    if out <= OUT_OF_RANGE_FRACTION:
        return None
    where = f"{100 * out:.0f}% of the knee angle lies where no knee goes (beyond {hi:.0f}° of flexion or {-lo:.0f}° of hyperextension)"
    return f"{where}: {estimators.get(method or estimators.default()).out_of_range_hint}"


CALIBRATION_AXIS_MISMATCH_DEG = 25.0  # still/AA flexion axis this far from the trial's own fit
MIN_FIT_CONFIDENCE = 0.5  # ... when the trial's fit is at least this confident
SIGN_RULE_TRUSTED = "knee-centre acceleration"
# The range-of-motion rule of planar motions (it assumes the feet on the ground) is trusted only
# when it is clear-cut (motion_calibration.ROM_SIGN_CLEAR_CUT: one sign gives at least twice the
# other's range): on the simulator it chose right in 96 of 96 squats and jumps (seeds 301-312,
# soft-tissue scales 0-3), and leg swings in the air (open chain, where it would choose wrong)
# were decided by the accelerations.


def calibration_mismatch_warning(trial: Recording, cal: Calibration, fit: Any = NOT_FITTED) -> str | None:
    """A still + AA calibration whose flexion axes are far from the ones the trial's own motion
    gives (the hinge fit of the calibration from the motion), or whose two axes have the other
    relative sign (a sensor turned round): the sensors were moved or swapped since the
    calibration, or the calibration belongs to other sensors. On the simulator the two
    agree within 11 deg (10 athletes x 5 motions); another athlete's calibration is >= 28 deg off
    (benchmarks/calibration_check.py). ``fit``: the trial's fit (``axis_refinement.trial_hinge_fit``)
    if already computed (None: the trial had none; NOT_FITTED: fit here). The warning, or None (also when the trial has
    too little knee motion, or its own fit is unsure)."""
    if cal.source == "motion":
        return None
    from kneetrack.estimators.fusion.axis_refinement import axis_offsets_deg, trial_hinge_fit
    from kneetrack.estimators.fusion.motion_calibration import PLANAR_SIGN_RULE, ROM_SIGN_CLEAR_CUT

    own = trial_hinge_fit(trial, cal, split_half=False) if fit is NOT_FITTED else fit
    if own is None or (own.confidence or 0.0) < MIN_FIT_CONFIDENCE:
        return None
    dots = [float(a[0] @ b[0]) for a, b in ((cal.R_jcs_thigh, own.R_jcs_thigh), (cal.R_jcs_shank, own.R_jcs_shank))]
    off = list(axis_offsets_deg(cal, own))
    if max(off) < CALIBRATION_AXIS_MISMATCH_DEG:
        # the relative sign of the trial's own fit: from the knee-centre accelerations, or from a
        # clear-cut range-of-motion rule of planar motions
        rule, margin = own.axis_sign_rule, own.axis_sign_margin or 0.0
        trusted = rule == SIGN_RULE_TRUSTED or (rule == PLANAR_SIGN_RULE and margin >= ROM_SIGN_CLEAR_CUT)
        if np.sign(dots[0]) == np.sign(dots[1]) or not trusted:
            return None
        return ("the still + AA calibration does not fit this trial: one sensor's flexion axis points the other way "
                "than in the calibration (the two sensors' axes agree with this trial's own motion within "
                f"{max(off):.0f}°, but with opposite relative sign), so the angle adds the two segments' inclinations "
                "instead of subtracting them. Was a sensor turned round (strapped on facing the other way) since the "
                "calibration? Record still and AA again, or process without them (calibration from the motion).")
    return (f"the still + AA calibration does not fit this trial: the flexion axis this trial's own motion gives is "
            f"{off[0]:.0f}° (thigh sensor) and {off[1]:.0f}° (shank sensor) from the calibration's. Were the sensors "
            "moved, re-strapped or swapped since the calibration, or is it another session's? Record still and AA "
            "again, or process without them (calibration from the motion). If nothing was moved, the AA-rotation "
            "was probably not sideways." + _swapped_hint(own))


def _swapped_hint(own: Calibration) -> str:
    """A sentence for a mismatch warning when the trial's own fit puts the knee above the thigh
    sensor and below the shank sensor, else ""."""
    from kneetrack.estimators.fusion.sign_test import SWAPPED_ROLES_MARGIN, swapped_roles_warning

    roles = own.sensor_roles_margin
    if roles is None or roles > -SWAPPED_ROLES_MARGIN:
        return ""
    return " In this trial " + swapped_roles_warning(roles) + " Swap --thigh and --shank (or the columns)."


STANDING_VERTICAL_MISMATCH_DEG = 10.0  # a sensor's vertical in the trial's standing this far from the still trial's


def standing_vertical_warning(trial: Recording, cal: Calibration, fit: Calibration | None) -> str | None:
    """A still + AA calibration whose still-standing verticals (``R_jcs[2]``, sensor frames) differ
    from the ones in the trial's own standing (the quiet period the trial's fit took as standing)
    by more than ``STANDING_VERTICAL_MISMATCH_DEG``: a sensor slipped or was re-strapped (the zero is
    then off by about that much), or thigh and shank were swapped. Standing twice in a session
    moved the verticals by 2.6-4.9 deg on the real gaittoolbox walk (before and after it), by < 1 deg
    on the simulator. The warning, or None (also when the trial has no standing)."""
    if cal.source == "motion" or fit is None or not fit.standing_s:
        return None
    t0, t1 = fit.standing_s
    sel = (trial.t_s >= t0) & (trial.t_s <= t1)
    if not sel.any():
        return None
    off = {seg: angle_between_deg(trial.acc(seg)[sel].mean(0), np.asarray(getattr(cal, f"R_jcs_{seg}"))[2])
           for seg in Segment.values()}
    if max(off.values()) <= STANDING_VERTICAL_MISMATCH_DEG:
        return None
    return (f"the still + AA calibration does not fit this trial: while standing at {t0:.1f}-{t1:.1f} s the sensors "
            f"see the vertical {off['thigh']:.0f}° (thigh) and {off['shank']:.0f}° (shank) away from where they saw it "
            "in the still trial. Did a sensor slip or was it re-strapped, or are thigh and shank swapped? The angle's "
            "zero is then off by about as much. Record still and AA again, or process without them (calibration "
            "from the motion)." + _swapped_hint(fit))


def plausibility_warnings(trial: Recording, angle_deg: np.ndarray, cal: Calibration, method: str | None = None,
                          knee_motion_expected: bool = True, fit: Any = NOT_FITTED) -> list[str]:
    """All checks of this module that apply to an angle of the estimator ``method`` (None: the
    default); ``knee_motion_expected`` False for still/AA recordings (a straight knee on purpose);
    ``fit`` as for ``calibration_mismatch_warning``."""
    found = [out_of_range_warning(angle_deg, method), mirrored_side_warning(angle_deg, cal)]
    if knee_motion_expected:
        if fit is NOT_FITTED and cal.source != "motion":
            from kneetrack.estimators.fusion.axis_refinement import trial_hinge_fit

            fit = trial_hinge_fit(trial, cal, split_half=False)
        found += [rigid_pair_warning(trial, angle_deg),
                  calibration_mismatch_warning(trial, cal, fit) or standing_vertical_warning(trial, cal, fit)]
    return [w for w in found if w]
