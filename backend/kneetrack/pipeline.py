"""One entry point from recordings to knee angles: ``process``.

Methods: ``"paper"`` (Jakob et al. 2013: functional calibration, one EKF per segment,
eq. 15) and ``"fusion"`` (the default: causal VQF inclinations and the hinge constraint;
works with a still+AA calibration or calibrates itself from the motion). Pure: no I/O.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from kneetrack.calibration import Calibration, calibrate
from kneetrack.checks import plausibility_warnings
from kneetrack.errors import CalibrationError, InputError
from kneetrack.jsonsafe import json_safe
from kneetrack.recording import Recording

METHODS = ("fusion", "paper")


@dataclass(frozen=True)
class KneeAngleResult:
    t_s: np.ndarray
    knee_flexion_deg: np.ndarray
    method: str
    calibration: Calibration
    health: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def calibration_quality(self) -> dict[str, Any]:
        return json_safe(self.calibration.quality)

    def summary(self) -> dict[str, Any]:
        a = self.knee_flexion_deg
        return {
            "method": self.method,
            "n_samples": int(len(a)),
            "duration_s": float(self.t_s[-1] - self.t_s[0]) if len(a) else 0.0,
            "sampling_rate_hz": float(1.0 / np.median(np.diff(self.t_s))) if len(a) > 1 else None,
            "min_deg": float(np.min(a)),
            "max_deg": float(np.max(a)),
            "range_deg": float(np.ptp(a)),
            "mean_deg": float(np.mean(a)),
            "calibration_source": self.calibration.source,
            "calibration_quality": self.calibration_quality,
            "health": json_safe(self.health),
            "warnings": list(self.warnings),
        }


def _resolve_calibration(trial: Recording, still: Recording | None, aa: Recording | None,
                         calibration: Calibration | None, method: str,
                         params: dict[str, Any]) -> tuple[Calibration | None, list[str]]:
    """The calibration to use; None: the fusion method calibrates from the motion itself."""
    if calibration is not None:
        return calibration, []
    if params.get("calibration") == "auto" or params.get("still_range") or params.get("aa_range"):
        from kneetrack.segment_detect import resolve_calibration_segments

        still, aa, info = resolve_calibration_segments(
            trial, still_range=params.get("still_range"), aa_range=params.get("aa_range"))
        return replace(calibrate(still, aa, side=trial.side), segments=json_safe(info)), []
    if still is not None and aa is not None:
        return calibrate(still, aa, side=trial.side), []
    if (still is None) != (aa is None):
        missing = "--aa (the AA-rotation)" if aa is None else "--still (the still-standing trial)"
        raise CalibrationError(
            f"a calibration needs both the still-standing and the AA-rotation trial; {missing} is missing. "
            "Give both, or neither to let the fusion method calibrate from the motion itself."
        )
    if method == "paper":
        raise CalibrationError(
            "the paper method needs the still-standing and AA-rotation calibration trials (--still and --aa). "
            "Use --method fusion to calibrate from the motion itself."
        )
    return None, []


def process(trial: Recording, still: Recording | None = None, aa: Recording | None = None, *,
            method: str = "fusion", calibration: Calibration | None = None, params: dict | None = None,
            progress: Callable[[float], None] | None = None) -> KneeAngleResult:
    """Knee flexion (deg, positive in flexion) for every sample of ``trial``.

    Calibration, in order: ``calibration`` (e.g. a session's accepted one); ``still`` + ``aa``
    recordings; ``params["calibration"] == "auto"`` (or ``params["still_range"]`` /
    ``params["aa_range"]``, (t0_s, t1_s)): the segments are found inside ``trial``; otherwise,
    for the fusion method, from the motion itself.
    """
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}.")
    params = dict(params or {})
    if params.get("knee_motion_expected", True) and np.array_equal(
            trial.thigh_gyr_rad_s, trial.shank_gyr_rad_s) and np.array_equal(trial.thigh_acc_m_s2, trial.shank_acc_m_s2):
        raise InputError("the thigh and shank samples are identical: the same sensor or file was given for both. "
                         "Give the thigh sensor's file with --thigh and the shank sensor's with --shank.",
                         source=str(trial.meta.get("source")) if trial.meta.get("source") else None)
    report = progress or (lambda f: None)
    report(0.0)
    cal, warnings = _resolve_calibration(trial, still, aa, calibration, method, params)
    checked, fit = None, {}  # the calibration the checks judge, when not the one used, and the trial's fit if made
    if method == "paper":
        from kneetrack.estimators.paper.method import knee_angle_paper

        report(0.2)
        angle_deg, health = knee_angle_paper(trial, cal, params)
    elif cal is None:
        angle_deg, cal, health, more = _fusion_calibrated_from_motion(trial, params.get("fusion"), report,
                                                                      in_packets=progress is not None)
        warnings += list(cal.warnings or ()) + more
    else:
        from kneetrack.estimators.fusion import StreamingKneeEstimator

        checked, cal, fit = cal, *_refined_axes(trial, cal, params)
        report(0.2)
        est = StreamingKneeEstimator(cal, trial.sampling_rate_hz, params.get("fusion"))
        if progress is None:
            angle_deg = est.batch(trial)
        else:  # packets give the same numbers as one batch, and let the caller see progress
            angle_deg = _in_packets(est.step, trial, lambda f: report(0.2 + 0.75 * f))
        health = est.health
        if cal.source == "motion":  # a calibration from the motion passed in
            from kneetrack.estimators.fusion.motion_calibration import finalize_motion_angle

            angle_deg, more = finalize_motion_angle(trial, angle_deg, cal)
            warnings += more
    warnings += _gap_warnings(trial) + _moving_start_warnings(health)
    warnings += plausibility_warnings(trial, angle_deg, checked or cal, method,
                                      knee_motion_expected=params.get("knee_motion_expected", True), **fit)
    report(1.0)
    return KneeAngleResult(trial.t_s, angle_deg, method, cal, health, warnings)


def _fusion_calibrated_from_motion(trial: Recording, fusion_params: Any,
                                   report: Callable[[float], None], in_packets: bool = False,
                                   ) -> tuple[np.ndarray, Calibration, dict[str, Any], list[str]]:
    """Calibration from the motion with one pass of the filters: they run in the sensor frames
    (where they need no calibration), the calibration uses their verticals, and the angle is
    the calibrated verticals' (the same as filtering again with the calibration, half the work)."""
    from kneetrack.estimators.fusion import FusionParams, StreamingKneeEstimator
    from kneetrack.estimators.fusion.motion_calibration import (
        block_average,
        calibrate_from_motion,
        finalize_motion_angle,
        standing_bias,
    )
    from kneetrack.estimators.fusion.verticals import SensorVerticals

    fp = FusionParams(**fusion_params) if isinstance(fusion_params, dict) else fusion_params or FusionParams()
    coarse = block_average(trial)
    _, bias1, bias2 = standing_bias(coarse)
    filters = SensorVerticals(trial.sampling_rate_hz, fp, bias1, bias2, bias_from_standing=True)
    parts = _in_packets(filters.step, trial, lambda f: report(0.75 * f), n_packets=20 if in_packets else 1)
    g1, g2 = (parts if isinstance(parts, tuple) else
              (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])))
    k = max(1, int(round(trial.sampling_rate_hz / coarse.sampling_rate_hz)))
    at_blocks = (filters.thigh.to_sensor(g1[k // 2::k][: len(coarse)]),
                 filters.shank.to_sensor(g2[k // 2::k][: len(coarse)]))  # the block centres
    cal = calibrate_from_motion(trial, verticals=at_blocks, coarse=coarse)
    report(0.9)
    est = StreamingKneeEstimator(cal, trial.sampling_rate_hz, fp, filters=filters)
    angle_deg = est.angles(g1, g2, trial.thigh_acc_m_s2, trial.shank_acc_m_s2)
    angle_deg, warnings = finalize_motion_angle(trial, angle_deg, cal)
    return angle_deg, cal, est.health, warnings


def _refined_axes(trial: Recording, cal: Calibration, params: dict[str, Any]) -> tuple[Calibration, dict[str, Any]]:
    """A still + AA calibration with its flexion axes refined by the trial's own hinge fit
    (``axis_refinement``; off with ``params["refine_axes"] = False``, and for still/AA recordings),
    and the fit as a keyword for the plausibility checks, which compare it with the calibration."""
    if cal.source == "motion" or not params.get("refine_axes", True) or not params.get("knee_motion_expected", True):
        return cal, {}
    from kneetrack.estimators.fusion.axis_refinement import refined_calibration, trial_hinge_fit

    fit = trial_hinge_fit(trial, cal)
    return refined_calibration(cal, fit), {"fit": fit}


def _in_packets(step: Callable[..., Any], rec: Recording, report: Callable[[float], None], n_packets: int = 20):
    """``step`` over the recording in about ``n_packets`` packets, reporting progress. One packet
    (no progress wanted, or a short recording): its result as it is; else the list of results,
    or their concatenation when they are arrays."""
    size = max(10_000, -(-len(rec) // n_packets))
    arrays = (rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s)
    if size >= len(rec):
        out = step(*arrays)
        report(1.0)
        return out
    out = []
    for start in range(0, len(rec), size):
        out.append(step(*(a[start:start + size] for a in arrays)))
        report(min(1.0, (start + size) / len(rec)))
    return np.concatenate(out) if isinstance(out[0], np.ndarray) else out


def _moving_start_warnings(health: dict[str, Any]) -> list[str]:
    """The fusion filters started on a moving athlete (their health says how long they settle)."""
    settle_s = float((health or {}).get("converging_s") or 0.0)
    if settle_s <= 0:
        return []
    return [f"the recording starts with the athlete moving: the filters settle over its first {settle_s:.0f} s, "
            "which are less accurate (flagged 'converging'). Start the logger before the athlete moves, with "
            "1-2 s of standing still."]


def _gap_warnings(rec: Recording, factor: float = 5.0) -> list[str]:
    """The filters assume a constant sample interval; say where the recording has holes."""
    dt = np.diff(rec.t_s)
    med = float(np.median(dt))
    gaps = np.flatnonzero(dt > factor * med)
    if not len(gaps):
        return []
    worst = int(gaps[np.argmax(dt[gaps])])
    return [f"the recording has {len(gaps)} gap(s) longer than {factor:g} sample intervals (the longest "
            f"{dt[worst]:.3f} s at t = {rec.t_s[worst]:.3f} s); angles right after a gap can be off for a few "
            "seconds. Convert logger files with `kneetrack convert`, which interpolates short gaps and "
            "refuses long ones."]
