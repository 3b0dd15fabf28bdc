"""Results of a recording of both legs: stored beside the one-leg files, read back for the API,
the exports and the report. The symmetry is not stored: it is computed on each read from each
leg's stored strides at the session's threshold (:func:`threshold_pct`), so a coach's new
threshold re-flags every recording of the session without processing an angle again.

Files in ``recordings/<id>/results/`` (FileStore owns the folder): ``knee_angle.npy`` holds the
left leg (the one-leg bookkeeping works unchanged), ``knee_angle_right.npy`` the right leg on the
same time base, ``bilateral.json`` each leg's strides (``kneetrack.strides``) and bouts
(``kneetrack.bouts``, without per-sample arrays; a squat or jump bout with its repetitions) and each
leg's calibration quality. The symmetry of squats and jumps (:mod:`kneetrack.symmetry_reps`) is that
of the repetitions of each leg's squat and jump bouts, also computed on each read.
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from kneetrack.bilateral import LEGS
from kneetrack.errors import FormatError
from kneetrack.evaluation import compare
from kneetrack.io.reference import read_reference
from kneetrack.jsonsafe import json_safe
from kneetrack.service.crud import require_done
from kneetrack.service.errors import NotFound
from kneetrack.service.models import Recording, Session
from kneetrack.service.storage import FileStore, write_atomic
from kneetrack.symmetry import SymmetryParams, symmetry
from kneetrack.symmetry_reps import bout_repetitions, repetition_symmetry
from kneetrack.vocab import Side

DEFAULT_THRESHOLD_PCT = SymmetryParams().threshold_pct
RIGHT_ANGLE = "knee_angle_right.npy"
BILATERAL = "bilateral.json"
ANGLE_COLUMNS = ("t", "knee_flexion_left_deg", "knee_flexion_right_deg")


def is_bilateral(rec: Recording) -> bool:
    return rec.session is not None and Side(rec.session.side).is_bilateral


def threshold_pct(session: Session) -> float:
    """The session's symmetry threshold (%), the default 10 % when the coach set none."""
    value = getattr(session, "symmetry_threshold_pct", None)
    return float(value) if value else DEFAULT_THRESHOLD_PCT


# ----------------------------------------------------------------- storing
def save(store: FileStore, recording_id: int, t_s: np.ndarray, bilateral: dict[str, Any] | None) -> None:
    """Store a job's ``bilateral`` output (bilateral_job.output), or remove a previous one (None:
    the recording was processed as one leg's, e.g. after the session's leg changed)."""
    folder = store.results_dir(recording_id)
    if bilateral is None:
        for name in (RIGHT_ANGLE, BILATERAL):
            (folder / name).unlink(missing_ok=True)
        return
    series = np.vstack([np.asarray(t_s, float), np.asarray(bilateral["knee_flexion_right_deg"], float)])
    write_atomic(folder / RIGHT_ANGLE, lambda tmp: np.save(tmp, series), ".npy")
    store.save_json(recording_id, BILATERAL, json_safe({k: v for k, v in bilateral.items()
                                                        if k != "knee_flexion_right_deg"}))


def load(store: FileStore, rec: Recording) -> dict[str, Any]:
    """Both angles (t, left, right), each leg's strides and bouts of a done recording of both legs."""
    require_done(rec)
    left = store.load_angle(rec.id)
    path = store.results_dir(rec.id) / RIGHT_ANGLE
    data = store.load_json(rec.id, BILATERAL)
    if left is None or data is None or not path.exists():
        raise NotFound("The angles of both legs of recording", f"{rec.id} (it was processed as one leg's; "
                       "reprocess it in this session of both legs)")
    right = np.load(path)
    return {"t": left[0], "left": left[1], "right": right[1], **data}


# ----------------------------------------------------------------- symmetry
def gait_strides(data: dict[str, Any], leg: str) -> list[dict[str, Any]]:
    """A leg's gait strides: the recording's when it was analysed as gait (its motion label), else those
    of its gait bouts (walking, running: a live session or a mixed recording; kneetrack.bouts)."""
    st = (data.get("strides") or {}).get(leg) or {}
    if st.get("kind") == "gait":
        return st.get("items") or []
    return [s for b in (data.get("bouts") or {}).get(leg) or [] if b.get("cycle_kind") == "stride"
            for s in b.get("items") or []]


def symmetry_of(data: dict[str, Any], threshold: float) -> dict[str, Any] | None:
    """The symmetry of the stored strides at ``threshold`` % (None when a leg has no gait strides)."""
    left, right = (gait_strides(data, leg) for leg in LEGS)
    if not (left and right):
        return None
    return symmetry(left, right, SymmetryParams(threshold_pct=threshold))


def repetition_symmetry_of(data: dict[str, Any], threshold: float) -> dict[str, Any] | None:
    """The symmetry of the repetitions of the stored squat and jump bouts of both legs at ``threshold`` %
    (None when a leg has none, e.g. a walk, or a recording processed before bouts kept their repetitions)."""
    legs_bouts = data.get("bouts") or {}
    reps = {leg: bout_repetitions(legs_bouts.get(leg) or []) for leg in LEGS}
    if not all(reps[leg] for leg in LEGS):
        return None
    return repetition_symmetry(reps["left"], reps["right"], SymmetryParams(threshold_pct=threshold))


def _listed(bouts: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in b.items() if k != "items"} for b in bouts]


def _cycle(strides: dict[str, Any] | None) -> dict[str, Any] | None:
    c = (strides or {}).get("cycle")
    return {k: c.get(k) for k in ("pct", "mean_deg", "sd_deg")} if c else None


def symmetry_json(store: FileStore, rec: Recording) -> dict[str, Any]:
    """GET /recordings/{id}/symmetry (docs/api.md, "Both legs")."""
    data = load(store, rec)
    threshold = threshold_pct(rec.session)
    st = data.get("strides") or {}
    return json_safe({
        "recording_id": rec.id, "threshold_pct": threshold, "symmetry": symmetry_of(data, threshold),
        "repetition_symmetry": repetition_symmetry_of(data, threshold),
        "legs": {leg: {"strides": (st.get(leg) or {}).get("items") or [],
                       "stride_summary": (st.get(leg) or {}).get("summary"),
                       "strides_error": (st.get(leg) or {}).get("error"),
                       "cycle": _cycle(st.get(leg)), "bouts": _listed((data.get("bouts") or {}).get(leg) or []),
                       "calibration_quality": (data.get("calibration_quality") or {}).get(leg),
                       "reference": (rec.reference_metrics or {}).get(leg) if (rec.reference_metrics or {}).get(
                           "bilateral") else None}
                 for leg in LEGS},
    })


# ----------------------------------------------------------------- angles
def decimated(t: np.ndarray, left: np.ndarray, right: np.ndarray, max_points: int) -> tuple[np.ndarray, ...]:
    """At most ``max_points`` samples of both legs, on one time base (each bucket's extremes of either leg)."""
    n = len(t)
    if max_points <= 0 or n <= max_points:
        return t, left, right, False
    edges = np.linspace(0, n, max(1, max_points // 4) + 1).astype(int)
    keep: set[int] = set()
    for a, b in zip(edges[:-1], edges[1:]):
        for y in (left[a:b], right[a:b]):
            if b > a and np.isfinite(y).any():
                keep.update((a + int(np.nanargmin(y)), a + int(np.nanargmax(y))))
            elif b > a:
                keep.add(a)
    idx = np.array(sorted(keep), dtype=int)
    return t[idx], left[idx], right[idx], True


def angle_fields(store: FileStore, rec: Recording, max_points: int) -> dict[str, Any]:
    """The knee-angle JSON's fields of both legs (``knee_flexion_deg`` is the left leg's)."""
    d = load(store, rec)
    t, lft, rgt, dec = decimated(d["t"], d["left"], d["right"], max_points)
    return {"t": json_safe(t), "knee_flexion_deg": json_safe(lft), "knee_flexion_left_deg": json_safe(lft),
            "knee_flexion_right_deg": json_safe(rgt), "decimated": dec, "n_total": int(len(d["t"])),
            "side": "both"}


def angle_csv(store: FileStore, rec: Recording, chunk_rows: int = 50_000) -> Iterator[str]:
    """``t,knee_flexion_left_deg,knee_flexion_right_deg`` at full resolution, in chunks."""
    d = load(store, rec)

    def chunks() -> Iterator[str]:
        yield ",".join(ANGLE_COLUMNS) + "\n"
        for start in range(0, len(d["t"]), chunk_rows):
            buf = io.StringIO()
            sl = slice(start, start + chunk_rows)
            np.savetxt(buf, np.column_stack([d["t"][sl], d["left"][sl], d["right"][sl]]), delimiter=",",
                       fmt="%.6f")
            yield buf.getvalue()

    return chunks()


# ----------------------------------------------------------------- reference
def reference_metrics(path: Path, t_s: np.ndarray, left_deg: np.ndarray, right_deg: np.ndarray) -> dict[str, Any]:
    """Each leg's angle against its reference (a CSV with t,knee_flexion_left_deg,knee_flexion_right_deg
    or an OpenSim file with knee_angle_l and knee_angle_r): ``{"bilateral": true, "left": ..., "right": ...}``."""
    out: dict[str, Any] = {"bilateral": True}
    columns = []
    for leg, est in (("left", left_deg), ("right", right_deg)):
        t_ref, ref, info = read_reference(path, side=leg)
        columns.append(info.get("column"))
        out[leg] = compare(t_s, est, t_ref, ref) | {"column": info.get("column")}
    if columns[0] == columns[1]:
        raise FormatError(f"the reference holds one knee angle ({columns[0]}), but this session is of both legs: give "
                          "each leg's, as a CSV with columns t,knee_flexion_left_deg,knee_flexion_right_deg or an "
                          "OpenSim file with knee_angle_l and knee_angle_r.", source=str(path))
    return json_safe(out)
