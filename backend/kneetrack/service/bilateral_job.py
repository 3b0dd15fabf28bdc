"""What a job does with a recording of a session of both legs: read its stored files
(:mod:`bilateral_inputs`), run :func:`kneetrack.bilateral_pipeline.process_bilateral`, find each
leg's bouts as a one-leg result does (:func:`processing.find_bouts`), and calibrate such a session
from its still + AA recordings (one still standing for both legs; the AA of each leg in turn,
found by the engine). No database and no HTTP here.

The session's calibration of both legs is stored as ``{"bilateral": true, "left": Calibration.to_dict(),
"right": ...}`` (:class:`BilateralCalibration`); its quality is ``{"left": ..., "right": ...}``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from kneetrack import bouts, estimators
from kneetrack.bilateral import LEGS, aa_of_leg
from kneetrack.bilateral_pipeline import BilateralResult, process_bilateral
from kneetrack.calibration import Calibration, calibrate
from kneetrack.errors import CalibrationError
from kneetrack.jsonsafe import json_safe
from kneetrack.service import processing
from kneetrack.service.bilateral_inputs import load_stored
from kneetrack.symmetry_reps import with_landing
from kneetrack.vocab import Role


@dataclass(frozen=True)
class BilateralCalibration:
    """Each leg's calibration of a bilateral session (what the session stores)."""

    left: Calibration
    right: Calibration

    @property
    def quality(self) -> dict[str, Any]:
        return {"left": self.left.quality, "right": self.right.quality}

    def to_dict(self) -> dict[str, Any]:
        return {"bilateral": True, "left": self.left.to_dict(), "right": self.right.to_dict()}

    @staticmethod
    def legs_of(stored: Mapping[str, Any] | None) -> dict[str, Calibration] | None:
        """Each leg's Calibration of a stored session calibration (None if it is not of both legs)."""
        if not stored or not stored.get("bilateral"):
            return None
        return {leg: Calibration.from_dict(stored[leg]) for leg in LEGS}


def calibrate_session(still: processing.JobInput, aa: processing.JobInput) -> BilateralCalibration:
    """Both legs' calibration: the one still standing, and each leg's AA found in the AA recording."""
    still_rec, _ = load_stored(still.files, still.format, still.reader_options)
    aa_rec, _ = load_stored(aa.files, aa.format, aa.reader_options)
    cals = {}
    for leg in LEGS:
        try:
            cals[leg] = calibrate(still_rec.leg(leg), aa_of_leg(aa_rec, leg), side=leg)
        except CalibrationError as exc:
            raise CalibrationError(f"{leg} leg: {exc}", quality=exc.quality) from None
    return BilateralCalibration(cals["left"], cals["right"])


def run(job: processing.JobInput, progress: Callable[[float], None]) -> processing.JobOutput:
    """Process one stored recording of both legs according to its role."""
    estimator = estimators.get(job.method)
    progress(0.02)
    rec, conversion = load_stored(job.files, job.format, job.reader_options)
    progress(0.10)
    warnings = [str(w) for w in conversion.get("warnings") or []]
    if job.role.is_calibration:  # read and summarised; the session's calibration follows
        summary = processing.basic_summary(rec.t_s, None, len(rec)) | {"side": "both"}
        return processing.JobOutput(
            t_s=np.asarray(rec.t_s, float), knee_flexion_deg=np.full(len(rec), np.nan), method="none",
            summary=summary, strides={"kind": "none", "items": [], "cycle": None, "summary": None},
            conversion=conversion, warnings=warnings)
    params = dict(job.params or {})
    calibrations = None
    if job.role == Role.CONTINUOUS:
        params.setdefault("calibration", "auto")
    else:
        calibrations = BilateralCalibration.legs_of(job.calibration)
        if calibrations is None and estimator.needs_calibration:
            raise CalibrationError(
                f"The {estimator.name} method needs this session's still-standing and AA-rotation recordings (the AA "
                "of each leg in turn). Upload them (role 'still' and 'aa') and this trial is processed again "
                f"automatically, or reprocess it with method '{estimators.default()}'.")
        if calibrations is None:
            warnings.append("No accepted calibration in this session yet: each leg processed calibration-free "
                            f"({estimator.name}). It is reprocessed automatically when still + AA are uploaded.")
    kind = processing.motion_kind(job.motion)
    result = process_bilateral(rec, method=job.method, calibrations=calibrations, params=params or None,
                               analysis="gait" if kind == "gait" else "auto" if kind == "auto" else "none",
                               progress=lambda f: progress(0.10 + 0.80 * min(max(float(f), 0.0), 1.0)))
    progress(0.92)
    return output(result, rec, conversion, warnings)


def _leg_bouts(result: BilateralResult, rec, leg: str) -> list[dict[str, Any]]:
    """The leg's bouts (kneetrack.bouts, as a one-leg result), each without its per-sample arrays; a
    gait bout keeps its strides (``items``: the symmetry of a recording not labelled gait pairs them), a
    squat or jump bout its repetitions (``items``, a jump's with its landing flexion), whose
    left-right symmetry :mod:`bilateral_results` computes on each read."""
    r = result.leg(leg)
    if leg in result.bouts:  # the pipeline found them already (kneetrack.bilateral_pipeline.leg_bouts)
        analysed = result.bouts[leg]
    else:
        axis = np.asarray(r.calibration.flexion_axis_shank, float)
        found = processing.find_bouts(rec.leg(leg), result.t_s, r.knee_flexion_deg,
                                      axis if np.all(np.isfinite(axis)) else None)
        analysed = [] if found is None else bouts.analyse_spans(found[0], found[1])
    out = []
    for b in analysed:  # a gait bout keeps its strides, a squat or jump bout its repetitions: the symmetry pairs them
        kept = {k: v for k, v in b.items() if k not in ("items", "cycle")} | {"n_cycles": len(b.get("items") or [])}
        if b.get("cycle_kind") == "stride":
            kept["items"] = b.get("items") or []
        elif b.get("cycle_kind") == "repetition":
            items = b.get("items") or []
            if b.get("activity") == bouts.Activity.JUMPS:
                items = with_landing(items, result.t_s, r.knee_flexion_deg)
            kept["items"] = items
        out.append(kept)
    return json_safe(out)


def output(result: BilateralResult, rec, conversion: dict[str, Any], warnings: list[str]) -> processing.JobOutput:
    """The job's output: the left leg's angle where a one-leg result has its angle (so the generic
    bookkeeping works), and ``bilateral``: both angles, each leg's strides and bouts (what
    :mod:`bilateral_results` stores and serves)."""
    t_s = np.asarray(result.t_s, float)
    summary = processing.basic_summary(t_s, None, len(t_s)) | result.summary()
    for key in ("symmetry", "repetition_symmetry"):  # computed on each read at the session's threshold
        summary.pop(key, None)  # (bilateral_results)
    legs_strides = {leg: json_safe(result.strides.get(leg) or {"kind": "none", "items": [], "cycle": None,
                                                                 "summary": None}) for leg in LEGS}
    bilateral = {
        "knee_flexion_right_deg": np.asarray(result.right.knee_flexion_deg, float),
        "strides": legs_strides,
        "bouts": {leg: _leg_bouts(result, rec, leg) for leg in LEGS},
        "calibration_quality": json_safe({leg: result.leg(leg).calibration_quality for leg in LEGS}),
    }
    return processing.JobOutput(
        t_s=t_s, knee_flexion_deg=np.asarray(result.left.knee_flexion_deg, float), method=str(result.left.method),
        summary=json_safe(summary), strides={"kind": "none", "items": [], "cycle": None, "summary": None, "bilateral": True},
        calibration_quality=None,
        health=json_safe({leg: result.leg(leg).health for leg in LEGS}),
        warnings=warnings + [str(w) for w in result.warnings], conversion=conversion, bilateral=bilateral)
