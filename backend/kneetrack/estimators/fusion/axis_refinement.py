"""The flexion axes of a still + AA calibration, refined with the trial's own motion.

The AA-rotation gives the flexion axis only as well as the athlete swings the straight leg
sideways; the trial's hinge fit (the calibration from the motion, Seel et al. 2012) finds the
axis the knee actually turns about. When the fit is good and agrees with the calibration (the
same sensors, as strapped), the fitted axis lines replace the AA-derived ones. Everything else
stays the calibration's: each axis keeps the calibration's direction (so the side and the
relative sign do not come from the fit), and the zero stays the still standing's vertical.
docs/method.md, "Flexion axes refined with the trial's motion".
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from kneetrack.calibration import Calibration
from kneetrack.recording import Recording
from kneetrack.rotations import angle_between_deg

FIT_S = 120.0  # the trial's own fit uses its first 2 minutes (as good an axis, a fifth of the work on 10)
MAX_REFINE_DEG = 25.0  # a fitted axis farther than this from the calibration's: other sensors (checks.py warns)
MAX_HINGE_RELATIVE = 0.55  # the fit's residual relative to the gyro rates (good fits 0.1-0.4; 0.75: no hinge)
# the axes fitted to the two halves of the motion agree within this (deg): the fit is more precise than an
# AA-rotation (simulator: AA axes 2-5 deg off; fits' halves within 0.6 deg but for one jumps trial;
# real gait recordings: the worse axis' halves 2.7-26 deg apart, 6 of 7 pairs above 3 deg)
MAX_SPLIT_HALF_DEG = 3.0


def trial_hinge_fit(trial: Recording, cal: Calibration | None = None, split_half: bool = True) -> Calibration | None:
    """The calibration from the motion of the trial's first ``FIT_S`` seconds, or None when it
    has too little knee motion for one (``split_half``: with the precision that
    ``refined_calibration`` needs; the axis checks do without). When ``cal`` was found inside the trial (``--calibration
    auto``: ``cal.segments``), the fit starts after its still and AA segments: the
    AA-rotation turns the straight leg about the antero-posterior axis, which a hinge fit would
    take for knee motion (fitted to the AA alone, the "flexion axis" comes out ~86 deg off)."""
    from kneetrack.errors import CalibrationError
    from kneetrack.estimators.fusion.motion_calibration import calibrate_from_motion

    segments = (cal.segments or {}) if cal is not None else {}
    start_s = max([float(trial.t_s[0])] + [float(segments[k][1]) for k in ("still", "aa") if segments.get(k)])
    first = int(np.searchsorted(trial.t_s, start_s))
    last = int(np.searchsorted(trial.t_s, trial.t_s[min(first, len(trial) - 1)] + FIT_S))
    if last - first < 2:
        return None
    part = trial.take(slice(first, last))
    try:
        return calibrate_from_motion(part, split_half=split_half)
    except CalibrationError:
        return None


def axis_offsets_deg(cal: Calibration, fit: Calibration) -> tuple[float, float]:
    """Angle (deg) between the calibration's and the fit's flexion axis lines, thigh and shank."""
    return tuple(angle_between_deg(a[0], b[0], lines=True)
                 for a, b in ((cal.R_jcs_thigh, fit.R_jcs_thigh), (cal.R_jcs_shank, fit.R_jcs_shank)))


def refined_calibration(cal: Calibration, fit: Calibration | None) -> Calibration:
    """``cal`` with the fit's flexion axis lines, or ``cal`` itself when the fit is missing, poor
    (hinge residual above ``MAX_HINGE_RELATIVE``), imprecise (its two halves' axes more than
    ``MAX_SPLIT_HALF_DEG`` apart), fitted without the per-sample horizontal prior (a motion that
    tilts the axis with the abducted hip, such as jumping jacks: the hip moves more than the knee,
    and the fit's axes came out 10-18 deg from the AA's, each way consistent, on the simulator) or
    far from it (other sensors: not refined, and checks.calibration_mismatch_warning says so). The still standing's vertical of each sensor is
    ``R_jcs[2]`` (the still calibration maps it to +Z); it stays the segment's Z up to the part
    along the new axis, so the standing posture is still 0 deg."""
    if fit is None or cal.source == "motion" or fit.hinge_fit_relative is None \
            or fit.hinge_fit_relative > MAX_HINGE_RELATIVE:
        return cal
    split = fit.axis_split_half_deg
    if split is None or max(split) > MAX_SPLIT_HALF_DEG:
        return cal
    if (fit.axis_horizontal_prior or "every sample") != "every sample":
        return cal
    offsets = axis_offsets_deg(cal, fit)
    if max(offsets) > MAX_REFINE_DEG:
        return cal
    from kneetrack.estimators.fusion.motion_axes import segment_rotation

    rotations = []
    for old, new in ((cal.R_jcs_thigh, fit.R_jcs_thigh), (cal.R_jcs_shank, fit.R_jcs_shank)):
        j = np.asarray(new[0], float)
        j = j if float(j @ old[0]) >= 0 else -j  # the calibration's direction (medio-lateral, to the right)
        rotations.append(segment_rotation(j, np.asarray(old[2], float)))
    quality = dict(cal.quality, flexion_axes_refined={
        "from": f"the trial's own hinge fit ({FIT_S:g} s of it at most)",
        "turned_deg": {"thigh": offsets[0], "shank": offsets[1]},
        "hinge_fit_relative": fit.hinge_fit_relative,
        "split_half_deg": {"thigh": split[0], "shank": split[1]},
    })
    return replace(cal, R_jcs_thigh=rotations[0], R_jcs_shank=rotations[1], quality=quality)
