"""Calibration from the first seconds of motion, for live sessions without still/AA trials.

Offline, the calibration from the motion sees the whole trial and sets the zero afterwards
(``motion_calibration.finalize_motion_angle``). Live, it must be decided once, early, and then
kept: every angle after it is streamed with that calibration. ``try_early_calibration`` is
called on the stream so far (from the moment the coach asked for it) until it returns a
calibration: it waits for ``min_motion_s`` of knee motion, fits the flexion axes as offline,
and accepts only a fit that is confident (the axis sign is the failure that would mirror the
angle) and stable (the axes within a few degrees of the fit a second of motion earlier: a few
seconds of one motion can leave them ill-determined).
The zero (standing at the start, else the 1st percentile so far) is built into the returned
calibration (``with_zero``), so processing the stored stream offline with it gives exactly the
live angles. Pure: arrays in, a calibration or a progress report out.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from kneetrack.calibration import Calibration
from kneetrack.errors import CalibrationError
from kneetrack.estimators.fusion.motion_calibration import (
    calibrate_from_motion,
    knee_moving,
    motion_zero_deg,
    with_zero,
)
from kneetrack.recording import Recording
from kneetrack.rotations import angle_between_deg


@dataclass(frozen=True)
class EarlyCalibrationLimits:
    min_motion_s: float = 5.0  # knee motion before the first attempt (3-4 strides of walking)
    min_confidence: float = 0.5  # calibration_from_motion's confidence needed to accept
    max_axis_change_deg: float = 5.0  # both axes this close to the fit on >= 1 s less motion
    min_new_motion_s: float = 1.0  # knee motion between the two fits compared
    give_up_after_s: float = 90.0  # stream time without a confident fit: ask for still/AA instead


@dataclass(frozen=True)
class EarlyCalibrationStatus:
    """Where the attempt stands: ``calibration`` once accepted, else what is missing. ``fit``:
    this attempt's calibration (accepted or not), for the next attempt to compare with."""

    calibration: Calibration | None
    elapsed_s: float
    moving_s: float
    confidence: float | None
    message: str
    give_up: bool = False
    fit: Calibration | None = None
    axis_change_deg: float | None = None

    def to_message(self, limits: EarlyCalibrationLimits) -> dict:
        return {"elapsed_s": self.elapsed_s, "moving_s": self.moving_s, "needed_motion_s": limits.min_motion_s,
                "progress": min(1.0, self.moving_s / limits.min_motion_s), "confidence": self.confidence,
                "axis_change_deg": self.axis_change_deg, "hint": self.message}

    def reference_for_next(self, previous: EarlyCalibrationStatus | None,
                           limits: EarlyCalibrationLimits) -> EarlyCalibrationStatus | None:
        """The fit the next attempt compares with: this one once it is on enough new motion."""
        if self.fit is None:
            return previous
        if previous is None or self.moving_s >= previous.moving_s + limits.min_new_motion_s:
            return self
        return previous


def moving_seconds(rec: Recording) -> float:
    return float(np.count_nonzero(knee_moving(rec))) / rec.sampling_rate_hz


def axis_change_deg(a: Calibration, b: Calibration) -> float:
    """The larger angle between the two calibrations' flexion axes (thigh, shank), signed
    directions: a flipped axis sign is a change of 180 deg."""
    return max(angle_between_deg(a.R_jcs_thigh[0], b.R_jcs_thigh[0]),
               angle_between_deg(a.R_jcs_shank[0], b.R_jcs_shank[0]))


def try_early_calibration(rec: Recording, limits: EarlyCalibrationLimits = EarlyCalibrationLimits(),
                          previous: EarlyCalibrationStatus | None = None, fusion_params=None) -> EarlyCalibrationStatus:
    """One attempt on the stream so far (``rec`` starts where the coach asked for the calibration).

    Accepted when confident and stable: both flexion axes within ``max_axis_change_deg`` of
    ``previous.fit`` (an earlier attempt on at least ``min_new_motion_s`` less motion; pass
    ``status.reference_for_next(previous, limits)`` from attempt to attempt)."""
    from kneetrack.estimators.fusion.estimator import StreamingKneeEstimator

    elapsed = float(rec.t_s[-1] - rec.t_s[0]) if len(rec) else 0.0
    moving = moving_seconds(rec) if len(rec) > 1 else 0.0
    late = elapsed >= limits.give_up_after_s
    if moving < limits.min_motion_s:
        hint = ("Start walking or running (or squats): the knee axis is found from the motion."
                if moving < 0.5 else f"Keep moving: {moving:.1f} of {limits.min_motion_s:.0f} s of knee motion.")
        return EarlyCalibrationStatus(None, elapsed, moving, None, hint, give_up=late)
    try:
        cal = calibrate_from_motion(rec)
    except CalibrationError as exc:
        return EarlyCalibrationStatus(None, elapsed, moving, None, str(exc), give_up=late)
    confidence = float(cal.confidence)
    usable = previous is not None and previous.fit is not None and \
        previous.moving_s <= moving - limits.min_new_motion_s
    change = axis_change_deg(cal, previous.fit) if usable else None
    if confidence < limits.min_confidence:
        hint = (f"The knee axis is not certain yet (confidence {confidence:.2f}, needs {limits.min_confidence:.2f}): "
                "keep walking or running; squats alone leave its direction ambiguous.")
        return EarlyCalibrationStatus(None, elapsed, moving, confidence, hint, give_up=late, fit=cal,
                                      axis_change_deg=change)
    if change is None or change > limits.max_axis_change_deg:
        hint = ("Keep moving: checking that the knee axis holds." if change is None else
                f"Keep moving: the knee axis still moves ({change:.0f} deg since the last check).")
        return EarlyCalibrationStatus(None, elapsed, moving, confidence, hint, give_up=late, fit=cal,
                                      axis_change_deg=change)
    angle = StreamingKneeEstimator(cal, rec.sampling_rate_hz, fusion_params).batch(rec)
    zero, warnings = motion_zero_deg(rec, angle, cal)
    fixed = with_zero(cal, zero, warnings)
    fixed = replace(fixed, quality={**fixed.quality, "early": {"moving_s": moving, "elapsed_s": elapsed,
                                                               "t0_s": float(rec.t_s[0]), "axis_change_deg": change}})
    return EarlyCalibrationStatus(fixed, elapsed, moving, confidence, "Calibrated from the motion.", fit=cal,
                                  axis_change_deg=change)
