"""Both knees of a bilateral recording: each leg through the one-leg pipeline
(:func:`kneetrack.pipeline.process`, unchanged, so each leg has the one-leg accuracy), then each
leg's strides or repetitions (:mod:`kneetrack.strides`) and their left-right symmetry: of gait
strides (:mod:`kneetrack.symmetry`), or of squat and jump repetitions (:mod:`kneetrack.symmetry_reps`).

The repetitions compared are those of each leg's squat and jump bouts (:mod:`kneetrack.bouts`, found
on each leg as a one-leg result finds them), so a recording with walking and squats gets the gait
symmetry of its strides and the symmetry of its squats; with ``analysis`` "squats" or "jumps", each
leg's repetitions over the whole recording.

Calibration of each leg, in order: a ``calibrations`` mapping (e.g. a session's accepted ones);
``still`` + ``aa`` bilateral recordings (one still standing for both legs; each leg's AA found in
the AA recording by :func:`kneetrack.bilateral.leg_aa_windows`, or given per leg with
``aa_per_leg``); ``params["calibration"] == "auto"`` (still + AA found in each leg's trial);
otherwise from each leg's motion, as one-leg processing does. Pure: no I/O.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kneetrack import bouts, strides
from kneetrack.bilateral import LEGS, BilateralRecording, aa_of_leg, require_calibration_pair
from kneetrack.calibration import Calibration
from kneetrack.errors import KneetrackError
from kneetrack.jsonsafe import json_safe
from kneetrack.pipeline import KneeAngleResult, process
from kneetrack.recording import Recording
from kneetrack.symmetry import SymmetryParams, symmetry
from kneetrack.symmetry_reps import bout_repetitions, repetition_symmetry, with_landing


@dataclass(frozen=True)
class BilateralResult:
    """Each leg's one-leg result, its strides, and the symmetry of the two."""

    t_s: np.ndarray
    left: KneeAngleResult
    right: KneeAngleResult
    strides: dict[str, dict[str, Any]] = field(default_factory=dict)
    symmetry: dict[str, Any] | None = None
    repetition_symmetry: dict[str, Any] | None = None
    bouts: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def leg(self, side: str) -> KneeAngleResult:
        return self.left if side == "left" else self.right

    def summary(self) -> dict[str, Any]:
        """JSON-safe: per leg the one-leg summary, its stride summary and mean normalised cycle, then
        the symmetry of gait strides and of repetitions (squats, jumps)."""
        legs = {}
        for leg in LEGS:
            s = self.leg(leg).summary()
            st = self.strides.get(leg) or {}
            s["strides"] = st.get("summary")
            cycle = st.get("cycle")  # the normalised cycle (0-100 %), for overlaying left and right
            s["cycle"] = {k: cycle[k] for k in ("pct", "mean_deg", "sd_deg")} if cycle else None
            legs[leg] = s
        return json_safe({
            "side": "both", "method": self.left.method, "n_samples": int(len(self.t_s)),
            "duration_s": float(self.t_s[-1] - self.t_s[0]) if len(self.t_s) else 0.0,
            "left": legs["left"], "right": legs["right"], "symmetry": self.symmetry,
            "repetition_symmetry": self.repetition_symmetry,
            "warnings": list(self.warnings),
        })


def _leg_calibration_inputs(leg: str, still: BilateralRecording | None, aa: BilateralRecording | None,
                            aa_per_leg: Mapping[str, Recording] | None) -> tuple[Recording | None, Recording | None]:
    if still is None:
        return None, None
    if aa_per_leg and leg in aa_per_leg:
        return still.leg(leg), aa_per_leg[leg]
    return still.leg(leg), aa_of_leg(aa, leg)  # type: ignore[arg-type]


def leg_strides(t_s: np.ndarray, angle_deg: np.ndarray, rec: Recording, calibration: Calibration,
                kind: str = "gait") -> dict[str, Any]:
    """One leg's gait strides (kneetrack.strides) with the shank's flexion axis of its calibration."""
    axis = np.asarray(calibration.flexion_axis_shank, float)
    try:
        return strides.analyse(kind, t_s, angle_deg, rec.shank_gyr_rad_s, shank_acc_m_s2=rec.shank_acc_m_s2,
                               shank_axis=axis if np.all(np.isfinite(axis)) else None)
    except KneetrackError as exc:
        return {"kind": "none", "items": [], "cycle": None, "summary": None, "error": str(exc)}


def leg_bouts(t_s: np.ndarray, angle_deg: np.ndarray, rec: Recording, calibration: Calibration) -> list[dict[str, Any]]:
    """One leg's bouts (kneetrack.bouts: activity, statistics, strides or repetitions), without the
    normalised cycle; [] when the angle has none."""
    axis = np.asarray(calibration.flexion_axis_shank, float)
    if len(t_s) < 10 or not np.isfinite(angle_deg).any():
        return []
    try:
        found = bouts.find_bouts(bouts.from_recording(rec, t_s, angle_deg, axis if np.all(np.isfinite(axis)) else None))
    except KneetrackError:
        return []
    return [{k: v for k, v in b.items() if k != "cycle"} for b in found]


def repetitions_of_both(legs_strides: Mapping[str, dict[str, Any]], legs_bouts: Mapping[str, list[dict[str, Any]]],
                        params: SymmetryParams, t_s: np.ndarray | None = None,
                        angles: Mapping[str, np.ndarray] | None = None, activity: str = "repetitions"
                        ) -> dict[str, Any] | None:
    """The repetition symmetry: of each leg's repetitions when both legs were analysed as repetitions
    (of ``activity``, "squats" or "jumps"; jumps with their landing flexion), else of the repetitions of
    each leg's squat and jump bouts; None when a leg has none. ``angles``: each leg's knee flexion on
    ``t_s`` (for the landings)."""
    angles = angles or {}
    if all((legs_strides.get(leg) or {}).get("kind") == "repetitions" for leg in LEGS):
        reps = {leg: [{**it, "activity": activity} for it in legs_strides[leg]["items"]] for leg in LEGS}
        if activity == "jumps" and t_s is not None and all(leg in angles for leg in LEGS):
            reps = {leg: with_landing(reps[leg], t_s, angles[leg]) for leg in LEGS}
    else:
        reps = {leg: bout_repetitions(legs_bouts.get(leg) or [], t_s, angles.get(leg)) for leg in LEGS}
    if not all(reps[leg] for leg in LEGS):
        return None
    return repetition_symmetry(reps["left"], reps["right"], params)


def process_bilateral(trial: BilateralRecording, still: BilateralRecording | None = None,
                      aa: BilateralRecording | None = None, *, method: str | None = None,
                      calibrations: Mapping[str, Calibration] | None = None, params: dict | None = None,
                      aa_per_leg: Mapping[str, Recording] | None = None, analysis: str = "gait",
                      symmetry_params: SymmetryParams | None = None,
                      progress: Callable[[float], None] | None = None) -> BilateralResult:
    """Knee flexion of both legs of ``trial`` (see the module doc), each leg's strides (``analysis``:
    "gait", "squats", "jumps", "auto", or "none") and, when both legs have gait strides, their
    symmetry; when both have repetitions (of squat and jump bouts, see the module doc), their
    repetition symmetry."""
    if not aa_per_leg:
        require_calibration_pair(still, aa)
    report = progress or (lambda f: None)
    results: dict[str, KneeAngleResult] = {}
    warnings: list[str] = []
    for k, leg in enumerate(LEGS):
        rec = trial.leg(leg)
        leg_still, leg_aa = _leg_calibration_inputs(leg, still, aa, aa_per_leg)
        results[leg] = process(rec, leg_still, leg_aa, method=method,
                               calibration=(calibrations or {}).get(leg), params=params,
                               progress=lambda f, k=k: report(0.45 * (k + f)))
        warnings += [f"{leg} leg: {w}" for w in results[leg].warnings]
    legs_strides: dict[str, dict[str, Any]] = {}
    legs_bouts: dict[str, list[dict[str, Any]]] = {}
    sym = rep_sym = None
    sp = symmetry_params or SymmetryParams()
    if analysis != "none":
        for leg in LEGS:
            r = results[leg]
            legs_strides[leg] = leg_strides(trial.t_s, r.knee_flexion_deg, trial.leg(leg), r.calibration, analysis)
            legs_bouts[leg] = leg_bouts(trial.t_s, r.knee_flexion_deg, trial.leg(leg), r.calibration)
        if all(s.get("kind") == "gait" for s in legs_strides.values()):
            sym = symmetry(legs_strides["left"]["items"], legs_strides["right"]["items"], sp)
        rep_sym = repetitions_of_both(legs_strides, legs_bouts, sp, trial.t_s,
                                      {leg: results[leg].knee_flexion_deg for leg in LEGS},
                                      analysis if analysis in ("squats", "jumps") else "repetitions")
    report(1.0)
    return BilateralResult(trial.t_s, results["left"], results["right"], legs_strides, sym, rep_sym, legs_bouts,
                           warnings)
