"""One entry point from recordings to knee angles: ``process``.

The method is one of the registered estimators (``kneetrack.estimators``: ``"fusion"``, the
default, causal VQF inclinations and the hinge constraint, works with a still+AA calibration or
calibrates itself from the motion; ``"paper"``, Jakob et al. 2013). The pipeline resolves the
calibration, runs the estimator and adds the checks every method gets. Pure: no I/O.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from kneetrack import estimators
from kneetrack.calibration import Calibration, calibrate
from kneetrack.checks import plausibility_warnings
from kneetrack.errors import CalibrationError, InputError
from kneetrack.estimators.base import Estimator
from kneetrack.jsonsafe import json_safe
from kneetrack.recording import Recording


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
                         calibration: Calibration | None, estimator: Estimator,
                         params: dict[str, Any]) -> tuple[Calibration | None, list[str]]:
    """The calibration to use; None: the estimator calibrates itself from the motion."""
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
            f"Give both, or neither to let the {estimators.default()} method calibrate from the motion itself."
        )
    if estimator.needs_calibration:
        raise CalibrationError(
            f"the {estimator.name} method needs the still-standing and AA-rotation calibration trials (--still and "
            f"--aa). Use --method {estimators.default()} to calibrate from the motion itself."
        )
    return None, []


def process(trial: Recording, still: Recording | None = None, aa: Recording | None = None, *,
            method: str | None = None, calibration: Calibration | None = None, params: dict | None = None,
            progress: Callable[[float], None] | None = None) -> KneeAngleResult:
    """Knee flexion (deg, positive in flexion) for every sample of ``trial``, by the estimator
    ``method`` (None: the default, ``estimators.default()``).

    Calibration, in order: ``calibration`` (e.g. a session's accepted one); ``still`` + ``aa``
    recordings; ``params["calibration"] == "auto"`` (or ``params["still_range"]`` /
    ``params["aa_range"]``, (t0_s, t1_s)): the segments are found inside ``trial``; otherwise,
    for an estimator that does not need one (fusion), from the motion itself.
    """
    estimator = estimators.get(method or estimators.default())
    params = dict(params or {})
    if params.get("knee_motion_expected", True) and np.array_equal(
            trial.thigh_gyr_rad_s, trial.shank_gyr_rad_s) and np.array_equal(trial.thigh_acc_m_s2, trial.shank_acc_m_s2):
        raise InputError("the thigh and shank samples are identical: the same sensor or file was given for both. "
                         "Give the thigh sensor's file with --thigh and the shank sensor's with --shank.",
                         source=str(trial.meta.get("source")) if trial.meta.get("source") else None)
    report = progress or (lambda f: None)
    report(0.0)
    cal, warnings = _resolve_calibration(trial, still, aa, calibration, estimator, params)
    out = estimator.run(trial, cal, params, progress)
    warnings += list(out.warnings) + _gap_warnings(trial) + _moving_start_warnings(out.health)
    warnings += plausibility_warnings(trial, out.angle_deg, out.checked or out.calibration, estimator.name,
                                      knee_motion_expected=params.get("knee_motion_expected", True),
                                      fit=out.hinge_fit)
    report(1.0)
    return KneeAngleResult(trial.t_s, out.angle_deg, estimator.name, out.calibration, out.health, warnings)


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
