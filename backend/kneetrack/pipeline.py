"""One entry point from recordings to knee angles: ``process``.

Methods: ``"paper"`` (Jakob et al. 2013: functional calibration, one EKF per segment,
eq. 15) and ``"fusion"`` (the default: causal VQF inclinations and the hinge constraint;
works with a still+AA calibration or calibrates itself from the motion). Pure: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from kneetrack.calibration import Calibration, calibrate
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
        cal = calibrate(still, aa, side=trial.side)
        cal.quality["segments"] = json_safe(info)
        return cal, []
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
    if np.array_equal(trial.thigh_gyr_rad_s, trial.shank_gyr_rad_s) and np.array_equal(trial.thigh_acc_m_s2,
                                                                                        trial.shank_acc_m_s2):
        raise InputError("the thigh and shank samples are identical: the same sensor or file was given for both. "
                         "Give the thigh sensor's file with --thigh and the shank sensor's with --shank.",
                         source=str(trial.meta.get("source")) if trial.meta.get("source") else None)
    report = progress or (lambda f: None)
    report(0.0)
    cal, warnings = _resolve_calibration(trial, still, aa, calibration, method, params)
    if method == "paper":
        from kneetrack.paper_method import knee_angle_paper

        report(0.2)
        angle_deg, health = knee_angle_paper(trial, cal, params)
    elif cal is None:
        angle_deg, cal, health, more = _fusion_calibrated_from_motion(trial, params.get("fusion"), report,
                                                                      in_packets=progress is not None)
        warnings += list(cal.quality.get("warnings", [])) + more
    else:
        from kneetrack.fusion import StreamingKneeEstimator

        report(0.2)
        est = StreamingKneeEstimator(cal, trial.sampling_rate_hz, params.get("fusion"))
        if progress is None:
            angle_deg = est.batch(trial)
        else:  # packets give the same numbers as one batch, and let the caller see progress
            angle_deg = _in_packets(est.step, trial, lambda f: report(0.2 + 0.75 * f))
        health = est.health
        if cal.source == "motion":  # a calibration from the motion passed in
            from kneetrack.fusion.motion_calibration import finalize_motion_angle

            angle_deg, more = finalize_motion_angle(trial, angle_deg, cal)
            warnings += more
    warnings += _gap_warnings(trial) + _moving_start_warnings(health)
    warnings += [w for w in [mirrored_side_warning(angle_deg, cal)] if w]
    if params.get("knee_motion_expected", True):
        warnings += [w for w in [rigid_pair_warning(trial, angle_deg)] if w]
    report(1.0)
    return KneeAngleResult(trial.t_s, angle_deg, method, cal, health, warnings)


def _fusion_calibrated_from_motion(trial: Recording, fusion_params: Any,
                                   report: Callable[[float], None], in_packets: bool = False,
                                   ) -> tuple[np.ndarray, Calibration, dict[str, Any], list[str]]:
    """Calibration from the motion with one pass of the filters: they run in the sensor frames
    (where they need no calibration), the calibration uses their verticals, and the angle is
    the calibrated verticals' (the same as filtering again with the calibration, half the work)."""
    from kneetrack.fusion import FusionParams, StreamingKneeEstimator
    from kneetrack.fusion.verticals import SensorVerticals
    from kneetrack.fusion.motion_calibration import (block_average, calibrate_from_motion,
                                                     finalize_motion_angle, standing_bias)

    fp = FusionParams(**fusion_params) if isinstance(fusion_params, dict) else fusion_params or FusionParams()
    coarse = block_average(trial)
    _, bias1, bias2 = standing_bias(coarse)
    filters = SensorVerticals(trial.sampling_rate_hz, fp, bias1, bias2)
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
    finite = np.asarray(angle_deg, float)
    finite = finite[np.isfinite(finite)]
    if not len(finite):
        return None
    lo, hi = (float(v) for v in np.percentile(finite, [1, 99]))
    if lo >= MIRRORED_BELOW_DEG or -lo <= MIRRORED_RATIO * hi:
        return None
    other = "left" if cal.side == "right" else "right"
    return (f"the knee angle bends the wrong way: it goes down to {lo:.0f}° and up to only {hi:.0f}° "
            f"(1st/99th percentile), so flexion came out negative. This looks like a {other} leg processed "
            f"as {cal.side}: {fix.format(other=other)}.")


RIGID_PAIR_RANGE_DEG = 10.0  # a knee angle spanning less than this (1st-99th percentile) ...
RIGID_PAIR_RATE_RAD_S = 1.0  # ... while a sensor turns faster than this (99th percentile)


def rigid_pair_warning(trial: Recording, angle_deg: np.ndarray) -> str | None:
    """Sensors that turn while the knee angle stays put: both on one segment, or one file given
    for both. (A motion with the knee kept straight on purpose, e.g. a straight-leg raise, looks
    the same; the message says so.) The warning, or None."""
    finite = np.asarray(angle_deg, float)
    finite = finite[np.isfinite(finite)]
    if len(finite) < 2:
        return None
    lo, hi = (float(v) for v in np.percentile(finite, [1, 99]))
    from kneetrack.recording import _subsample

    rate = max(float(np.percentile(np.linalg.norm(_subsample(trial.gyr(seg)), axis=1), 99)) for seg in ("thigh", "shank"))
    if hi - lo >= RIGID_PAIR_RANGE_DEG or rate <= RIGID_PAIR_RATE_RAD_S:
        return None
    return (f"the knee angle hardly changes ({hi - lo:.1f}° between its 1st and 99th percentile) while the sensors "
            f"turn at up to {np.degrees(rate):.0f}°/s: the two sensors look as if they were on the same segment, or "
            "the same file was given for both. Check which sensor is on the thigh and which on the shank (unless the "
            "knee was kept straight on purpose, e.g. a straight-leg raise).")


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
