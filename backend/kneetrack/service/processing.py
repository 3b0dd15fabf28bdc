"""What a background job does with stored files: read them, run the kneetrack
core, summarise. No database and no HTTP here (jobs.py does the bookkeeping)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kneetrack import bouts, estimators, strides
from kneetrack.calibration import Calibration, calibrate
from kneetrack.errors import CalibrationError, InputError, KneetrackError
from kneetrack.evaluation import compare
from kneetrack.io import loaders
from kneetrack.io.options import ReadOptions
from kneetrack.jsonsafe import json_safe
from kneetrack.pipeline import KneeAngleResult, process
from kneetrack.recording import Recording
from kneetrack.vocab import FileRole, Role, Side

GAIT_MOTIONS = ("walk", "jog", "run", "gait", "sprint", "treadmill")
REPETITION_MOTIONS = ("squat", "jump", "lunge", "hop", "repetition", "rep")


@dataclass
class JobInput:
    role: Role
    motion: str
    method: str
    params: dict[str, Any]
    format: str
    reader_options: dict[str, Any]
    side: Side
    files: dict[FileRole, Path]  # FILE, or THIGH + SHANK
    calibration: dict[str, Any] | None = None  # the session's accepted Calibration.to_dict()
    names: dict[FileRole, str] = field(default_factory=dict)  # the names the files were uploaded as

    def display_names(self) -> dict[Path, str]:
        """Stored path -> the name the coach knows it by (for :func:`coach_message`)."""
        return {path: self.names.get(role, path.name) for role, path in self.files.items()}


@dataclass
class JobOutput:
    t_s: np.ndarray
    knee_flexion_deg: np.ndarray
    method: str
    summary: dict[str, Any]
    strides: dict[str, Any]
    calibration_quality: dict[str, Any] | None = None
    health: dict[str, Any] | None = None
    warnings: list[str] = field(default_factory=list)
    conversion: dict[str, Any] | None = None
    bout_signals: np.ndarray | None = None  # kneetrack.bouts.BoutSignals.to_array() (None: no bouts)
    bout_spans: list[dict[str, Any]] | None = None  # the bouts the detector found
    bilateral: dict[str, Any] | None = None  # a session of both legs: bilateral_job.output


# ------------------------------------------------------------------ reading
def load_recording(files: dict[str, Path], fmt: str, side: str, reader_options: dict[str, Any], *, aa: bool = False
                   ) -> tuple[Recording, dict[str, Any]]:
    """Read stored input files into a Recording (+ the reader's conversion report); of a recording of
    both legs, the session's leg (its own AA when ``aa``: bilateral_inputs.one_leg_of_stored)."""
    from kneetrack.service.bilateral_inputs import one_leg_of_stored

    leg = one_leg_of_stored(files, fmt, reader_options, side, aa=aa)
    if leg is not None:
        return leg
    rec, report = loaders.load_recording(files, ReadOptions.from_dict({**reader_options, "format": fmt, "side": side}))
    return rec, json_safe(report or {})


def basic_summary(t_s: np.ndarray, angle_deg: np.ndarray | None, n_samples: int) -> dict[str, Any]:
    t_s = np.asarray(t_s, float)
    out: dict[str, Any] = {
        "n_samples": int(n_samples),
        "duration_s": float(t_s[-1] - t_s[0]) if len(t_s) > 1 else 0.0,
        "sampling_rate_hz": float(1.0 / np.median(np.diff(t_s))) if len(t_s) > 1 else None,
        "min_deg": None, "max_deg": None, "range_deg": None, "mean_deg": None,
        "strides": None, "repetitions": None,
    }
    if angle_deg is not None and len(angle_deg):
        a = np.asarray(angle_deg, float)
        a = a[np.isfinite(a)]
        if len(a):
            out.update(min_deg=float(a.min()), max_deg=float(a.max()), range_deg=float(a.max() - a.min()),
                       mean_deg=float(a.mean()))
    return out


def motion_kind(motion: str) -> str:
    """The analysis for a coach's motion label: 'gait', 'jumps', 'squats' or 'auto'."""
    label = (motion or "").lower()
    if any(k in label for k in GAIT_MOTIONS):
        return "gait"
    if any(k in label for k in ("jump", "hop")):
        return "jumps"
    if any(k in label for k in REPETITION_MOTIONS):
        return "squats"
    return "auto"


def analyse_cycles(kind: str, t_s: np.ndarray, angle_deg: np.ndarray, rec: Recording,
                   shank_axis: np.ndarray | None) -> dict[str, Any]:
    """Stride or repetition analysis (kneetrack.strides) as the API's JSON."""
    same_time_base = len(t_s) == len(rec.t_s)
    if not same_time_base and kind == "gait":
        kind = "auto"
    try:
        result = strides.analyse(kind, t_s, angle_deg, rec.shank_gyr_rad_s if same_time_base else None,
                                 shank_acc_m_s2=rec.shank_acc_m_s2 if same_time_base else None,
                                 shank_axis=shank_axis)
    except KneetrackError as exc:  # the angle is still worth keeping
        return {"kind": "none", "items": [], "cycle": None, "summary": None, "error": str(exc)}
    return json_safe(result)


def _shank_axis(calibration: Calibration) -> np.ndarray | None:
    """The flexion axis in shank-sensor coordinates (None if the calibration has no finite one)."""
    axis = np.asarray(calibration.flexion_axis_shank, float)
    return axis if np.all(np.isfinite(axis)) else None


# --------------------------------------------------------------- processing
def run_job(job: JobInput, progress: Callable[[float], None]) -> JobOutput:
    """Process one stored recording according to its role (see the module doc of jobs.py)."""
    if job.role not in Role.values():
        raise InputError(f"unknown role {job.role!r}; use one of {', '.join(Role.values())}.")
    if Side(job.side).is_bilateral:
        from kneetrack.service import bilateral_job

        return bilateral_job.run(job, progress)
    estimator = estimators.get(job.method)  # an unknown method: InputError
    progress(0.02)
    rec, conversion = load_recording(job.files, job.format, job.side, job.reader_options, aa=job.role == Role.AA)
    progress(0.10)

    def sub_progress(frac: float) -> None:
        progress(0.10 + 0.80 * min(max(float(frac), 0.0), 1.0))

    warnings: list[str] = [str(w) for w in (conversion or {}).get("warnings") or []]  # the reader's first
    params = dict(job.params or {})
    if job.role == Role.CONTINUOUS:
        params.setdefault("calibration", "auto")
        result = process(rec, method=job.method, params=params, progress=sub_progress)
    elif job.role == Role.TRIAL:
        if job.calibration is not None:
            result = process(rec, calibration=Calibration.from_dict(job.calibration), method=job.method, params=params or None,
                             progress=sub_progress)
        elif estimator.needs_calibration:
            raise CalibrationError(
                f"The {estimator.name} method needs this session's still-standing and AA-rotation recordings. Upload "
                "them (role 'still' and 'aa') and this trial is processed again automatically, or reprocess "
                f"it with method '{estimators.default()}'."
            )
        else:
            warnings.append("No accepted calibration in this session yet: processed calibration-free "
                            f"({estimator.name}). It is reprocessed automatically when still + AA are uploaded.")
            result = process(rec, method=job.method, params=params or None, progress=sub_progress)
    elif job.calibration is not None:  # still / aa in a calibrated session: the angle as a check
        result = process(rec, calibration=Calibration.from_dict(job.calibration), method=estimators.default(),
                         params={"knee_motion_expected": False}, progress=sub_progress)
    else:  # still / aa before the session is calibrated: read and summarise; calibration follows
        return JobOutput(
            t_s=np.asarray(rec.t_s, float), knee_flexion_deg=np.full(len(rec), np.nan), method="none",
            summary=basic_summary(rec.t_s, None, len(rec)),
            strides={"kind": "none", "items": [], "cycle": None, "summary": None}, conversion=conversion,
            warnings=warnings,
        )

    progress(0.92)
    kind = motion_kind(job.motion) if not job.role.is_calibration else "none"
    t_s, angle = np.asarray(result.t_s, float), np.asarray(result.knee_flexion_deg, float)
    found = None if job.role.is_calibration else find_bouts(rec, t_s, angle, _shank_axis(result.calibration))
    if kind == "auto" and found is not None:  # the label names no one motion: the bouts are the analysis
        cycles = bouts.stats.as_strides(bouts.analyse_spans(found[0], found[1]))
    elif kind != "none":
        cycles = analyse_cycles(kind, t_s, angle, rec, _shank_axis(result.calibration))
    else:
        cycles = {"kind": "none", "items": [], "cycle": None, "summary": None}
    if found is not None:
        warnings.extend(label_warnings(job.motion, kind, found[1]))
    out = _output(result, rec, cycles, warnings, conversion)
    if found is not None:
        out.bout_signals = found[0].to_array()
        out.bout_spans = [{"activity": s.activity, "t_start_s": s.t_start_s, "t_end_s": s.t_end_s, "pace": s.pace,
                           "source": s.source} for s in found[1]]
    return out


_EXPECTED = {"gait": ("walking", "running"), "squats": ("squats",), "jumps": ("jumps",)}


def label_warnings(motion: str, kind: str, spans: list[bouts.Span]) -> list[str]:
    """A word when the label names a motion the bouts do not show (the label is a hint)."""
    expected = _EXPECTED.get(kind)
    if not expected:
        return []
    seconds: dict[str, float] = {}
    for s in spans:
        if s.activity != "standing":
            seconds[s.activity] = seconds.get(s.activity, 0.0) + s.t_end_s - s.t_start_s
    if any(seconds.get(a, 0.0) > 0 for a in expected) or not seconds:
        return []
    found = ", ".join(f"{a} ({v:.0f} s)" for a, v in sorted(seconds.items(), key=lambda x: -x[1]))
    return [f"Labelled “{motion}”, but no {' or '.join(expected)} was found in it: its bouts are {found}. The strides "
            "follow the label; the bouts follow what was found. Correct a bout on the review page if it is wrong."]


def find_bouts(rec: Recording, t_s: np.ndarray, angle_deg: np.ndarray, shank_axis: np.ndarray | None
               ) -> tuple[bouts.BoutSignals, list[bouts.Span]] | None:
    """The recording's signals for the bouts and the bouts found in them (None without a usable angle)."""
    if len(t_s) < 10 or not np.isfinite(angle_deg).any():
        return None
    try:
        sig = bouts.from_recording(rec, t_s, angle_deg, shank_axis)
        return sig, bouts.detect(sig)
    except KneetrackError:
        return None


def _output(result: KneeAngleResult, rec: Recording, cycles: dict[str, Any], warnings: list[str],
            conversion: dict[str, Any]) -> JobOutput:
    t_s = np.asarray(result.t_s, float)
    angle = np.asarray(result.knee_flexion_deg, float)
    summary = basic_summary(t_s, angle, len(rec))
    for key, value in json_safe(result.summary()).items():
        summary.setdefault(key, value)
    if cycles.get("kind") == "gait":
        summary["strides"] = cycles.get("summary")
    elif cycles.get("kind") == "repetitions":
        summary["repetitions"] = cycles.get("summary")
    return JobOutput(
        t_s=t_s, knee_flexion_deg=angle, method=str(result.method), summary=summary, strides=cycles,
        calibration_quality=json_safe(result.calibration_quality), health=json_safe(result.health),
        warnings=warnings + [str(w) for w in result.warnings], conversion=conversion,
    )


def calibrate_from_files(still: JobInput, aa: JobInput, side: str) -> Any:
    """Calibration from a session's still and AA recordings (raises CalibrationError); of each leg
    for a session of both (bilateral_job.calibrate_session)."""
    if Side(side).is_bilateral:
        from kneetrack.service import bilateral_job

        return bilateral_job.calibrate_session(still, aa)
    still_rec, _ = load_recording(still.files, still.format, side, still.reader_options)
    aa_rec, _ = load_recording(aa.files, aa.format, side, aa.reader_options, aa=True)
    return calibrate(still_rec, aa_rec, side=side)


# ---------------------------------------------------------------- reference
def reference_metrics(t_est: np.ndarray, est_deg: np.ndarray, t_ref: np.ndarray, ref_deg: np.ndarray
                      ) -> dict[str, Any]:
    return json_safe(compare(t_est, est_deg, t_ref, ref_deg))


def reference_series(t_est: np.ndarray, est_deg: np.ndarray, t_ref: np.ndarray, ref_deg: np.ndarray,
                     metrics: dict[str, Any]) -> dict[str, Any]:
    """The estimate on the reference's time base after the time/offset alignment of ``compare``.

    ``time_offset_s`` is the shift added to the reference time to line it up with
    the estimate (see kneetrack.evaluation), so the estimate is read at t_ref + offset.
    The reference's gaps longer than the comparison's ``reference_gaps.max_gap_s`` (occlusions)
    get one NaN row (null in JSON), so a plot breaks its lines there instead of bridging them.
    """
    shift = float(metrics.get("time_offset_s") or 0.0)
    t_ref, ref_deg = np.asarray(t_ref, float), np.asarray(ref_deg, float)  # as read: no NaN rows
    t_query = t_ref + shift
    inside = (t_query >= t_est[0]) & (t_query <= t_est[-1])
    t, ref = t_ref[inside], ref_deg[inside]
    est_on_ref = np.interp(t_query[inside], t_est, est_deg)
    max_gap = (metrics.get("reference_gaps") or {}).get("max_gap_s")
    if max_gap and len(t) > 1:
        at = np.flatnonzero(np.diff(t) > max_gap) + 1
        t = np.insert(t, at, 0.5 * (t[at - 1] + t[at]))
        ref, est_on_ref = np.insert(ref, at, np.nan), np.insert(est_on_ref, at, np.nan)
    return {
        "t": json_safe(t),
        "reference_deg": json_safe(ref),
        "estimate_deg": json_safe(est_on_ref),
        "error_deg": json_safe(est_on_ref - ref),
        "metrics": metrics,
    }
