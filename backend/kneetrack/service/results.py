"""Read-side of processed recordings: angle series (decimated for plots),
strides, reference comparison and an athlete's progress across sessions.
Nothing here computes an angle: another method's angle is a queued job (jobs.py)."""

from __future__ import annotations

import io
from collections.abc import Iterator
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session as DbSession

from kneetrack.io.reference import read_reference
from kneetrack.other_leg import other_leg_reason
from kneetrack.service import bilateral_results, processing
from kneetrack.service.crud import get_athlete, require_done
from kneetrack.service.errors import BadRequest, NotFound, Unprocessable
from kneetrack.service.job_inputs import load_reference, reference_file
from kneetrack.service.models import MethodResult, Recording, Session, User
from kneetrack.service.storage import FileStore
from kneetrack.vocab import JobStatus, Role

STRIDE_METRICS = ("peak_stance_flexion_deg", "peak_swing_flexion_deg", "range_of_motion_deg",
                  "stride_time_s", "cadence_steps_per_min", "peak_flexion_deg")


def decimate_minmax(t: np.ndarray, y: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """At most ``max_points`` samples keeping each bucket's min and max (in time order),
    so peaks survive. Returns (t, y, decimated)."""
    n = len(t)
    if max_points <= 0 or n <= max_points:
        return t, y, False
    n_buckets = max(1, max_points // 2)
    edges = np.linspace(0, n, n_buckets + 1).astype(int)
    keep: list[int] = []
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        seg = y[a:b]
        if np.all(np.isnan(seg)):
            keep.append(a)
            continue
        i_min, i_max = a + int(np.nanargmin(seg)), a + int(np.nanargmax(seg))
        keep.extend(sorted({i_min, i_max}))
    idx = np.asarray(keep, dtype=int)
    return t[idx], y[idx], True


def load_angle(store: FileStore, r: Recording) -> tuple[np.ndarray, np.ndarray]:
    require_done(r)
    data = store.load_angle(r.id)
    if data is None:
        if Role(r.role).is_calibration:
            raise NotFound("A knee angle for calibration recording", f"{r.id} (it was read before the "
                           "session was calibrated; reprocess it to compute one)")
        raise NotFound("Knee angle of recording", r.id)
    return data


def method_result(db: DbSession, r: Recording, method: str | None) -> MethodResult | None:
    """None when the angle asked for is stored (``method`` is the recording's own, or its comparison
    is done); else the comparison's row, queued if it is new or was for an older generation (the
    caller commits, then submits a QUEUED row to the job runner, which runs it once). A failed
    comparison raises Unprocessable with its reason."""
    if method is None or method == (r.result_method or r.method):
        return None
    require_done(r)
    if Role(r.role).is_calibration:
        raise BadRequest("Only trials can be compared across methods; calibration recordings have one angle.")
    row = next((m for m in r.method_results if m.method == method), None)
    if row is not None and row.job_generation == r.job_generation:
        if row.status == JobStatus.FAILED:
            raise Unprocessable(row.error or f"The {method} method failed on recording {r.id}.")
        return None if row.status == JobStatus.DONE else row
    if row is None:
        row = MethodResult(recording_id=r.id, method=method)
        r.method_results.append(row)
    row.job_generation, row.status, row.progress_pct, row.error = r.job_generation, JobStatus.QUEUED, 0.0, None
    row.job_attempts = 0
    try:
        db.flush()
    except IntegrityError:  # another request queued it at the same moment
        db.rollback()
        return method_result(db, db.get(Recording, r.id), method)
    return row


def pending_json(row: MethodResult) -> dict[str, Any]:
    return {"recording_id": row.recording_id, "method": row.method, "status": row.status,
            "progress_pct": float(row.progress_pct or 0.0),
            "detail": f"The angle by the {row.method} method is being computed ({row.status}); "
                      "ask again in a moment."}


def angle_by_method(store: FileStore, r: Recording, method: str | None) -> tuple[np.ndarray, np.ndarray, str]:
    """The stored angle, or the one by ``method`` its comparison job stored
    (:func:`method_result` said it is there)."""
    stored_method = r.result_method or r.method
    if method is None or method == stored_method:
        t, y = load_angle(store, r)
        return t, y, stored_method
    data = store.load_method_angle(r.id, method, r.job_generation)
    if data is None:
        raise NotFound(f"The {method} angle of recording", r.id)
    return data[0], data[1], method


def knee_angle_json(store: FileStore, r: Recording, max_points: int | None, method: str | None = None, *,
                    cap: int) -> dict[str, Any]:
    """The angle as JSON, at most ``max_points`` points and never more than ``cap`` (the full
    resolution of a long recording is the CSV)."""
    if method is None and bilateral_results.is_bilateral(r):
        require_done(r)
        return {"recording_id": r.id, "method": r.result_method or r.method,
                **bilateral_results.angle_fields(store, r, min(max_points or cap, cap))}
    t, y, used = angle_by_method(store, r, method)
    n_total = len(t)
    td, yd, decimated = decimate_minmax(t, y, min(max_points or cap, cap))
    return {"recording_id": r.id, "method": used, "t": processing.json_safe(td),
            "knee_flexion_deg": processing.json_safe(yd), "decimated": decimated, "n_total": n_total}


_CSV_CHUNK_ROWS = 50_000


def knee_angle_csv(store: FileStore, r: Recording, method: str | None = None) -> Iterator[str]:
    """The angle at full resolution as CSV text in chunks (for a StreamingResponse: a long recording
    is never one string in memory). Missing results raise here, before the answer starts."""
    if method is None and bilateral_results.is_bilateral(r):
        return bilateral_results.angle_csv(store, r, _CSV_CHUNK_ROWS)
    t, y, _ = angle_by_method(store, r, method)

    def chunks() -> Iterator[str]:
        yield "t,knee_flexion_deg\n"
        for start in range(0, len(t), _CSV_CHUNK_ROWS):
            buf = io.StringIO()
            stop = start + _CSV_CHUNK_ROWS
            np.savetxt(buf, np.column_stack([t[start:stop], y[start:stop]]), delimiter=",", fmt=("%.6f", "%.6f"))
            yield buf.getvalue()

    return chunks()


def strides_json(store: FileStore, r: Recording) -> dict[str, Any]:
    require_done(r)
    data = store.load_strides(r.id) or {"kind": "none", "items": [], "cycle": None}
    return {"kind": data.get("kind", "none"), "items": data.get("items", []), "cycle": data.get("cycle"),
            "activity": data.get("activity")}


def reference_json(store: FileStore, r: Recording) -> dict[str, Any]:
    path = reference_file(r, store)
    if path is None:
        raise NotFound("Reference of recording", r.id)
    t, y = load_angle(store, r)
    if bilateral_results.is_bilateral(r):  # the left leg's here; each leg's metrics: /symmetry
        t_ref, ref, _ = bilateral_results.read_reference(path, side="left")
        metrics = (r.reference_metrics or {}).get("left") or processing.reference_metrics(t, y, t_ref, ref)
        return processing.reference_series(t, y, t_ref, ref, metrics)
    t_ref, ref = load_reference(r, path)
    metrics = r.reference_metrics or processing.reference_metrics(t, y, t_ref, ref)
    return processing.reference_series(t, y, t_ref, ref, metrics)


def compute_reference(store: FileStore, r: Recording) -> dict[str, Any]:
    """Metrics for the newest reference file (raises FormatError for a bad file)."""
    path = reference_file(r, store)
    if bilateral_results.is_bilateral(r):
        d = bilateral_results.load(store, r)
        return bilateral_results.reference_metrics(path, d["t"], d["left"], d["right"])
    t_ref, ref = load_reference(r, path)
    t, y = store.load_angle(r.id)
    return processing.reference_metrics(t, y, t_ref, ref)


def other_leg_doubt(store: FileStore, r: Recording, file_name: str) -> str | None:
    """Why the newest reference looks like the other knee's (kneetrack.other_leg), or None.
    A recording of both knees has each leg's reference column by name: nothing to doubt."""
    if bilateral_results.is_bilateral(r):
        return None
    side = r.session.side if r.session else None
    t_ref, ref, info = read_reference(reference_file(r, store), side=side)
    t, y = store.load_angle(r.id)
    return other_leg_reason(str(side), [file_name, str(info.get("column") or "")], t, y, t_ref, ref)


def progress_json(db: DbSession, user: User, store: FileStore, athlete_id: int, motion: str | None, metric: str
                  ) -> dict[str, Any]:
    get_athlete(db, user, athlete_id)
    return athlete_progress(db, store, athlete_id, motion, metric)


def athlete_progress(db: DbSession, store: FileStore, athlete_id: int, motion: str | None, metric: str
                     ) -> dict[str, Any]:
    """:func:`progress_json` for an athlete already checked (the session report, the command line)."""
    if metric not in STRIDE_METRICS:
        raise BadRequest(f"Unknown metric '{metric}'. Use one of {', '.join(STRIDE_METRICS)}.")
    stmt = (select(Recording, Session).join(Session, Recording.session_id == Session.id)
            .where(Session.athlete_id == athlete_id, Recording.status == JobStatus.DONE,
                   Recording.role.in_((Role.TRIAL, Role.CONTINUOUS)))
            .order_by(Session.date, Recording.id))
    points = []
    wanted = (motion or "").strip().lower()
    for rec, ses in db.execute(stmt).all():
        items = _progress_items(store, rec, wanted)
        if items is None:
            continue
        values = np.array([_metric_value(it, metric) for it in items], dtype=float)
        values = values[np.isfinite(values)]
        if not len(values):
            continue
        points.append({"session_id": ses.id, "date": ses.date.isoformat(), "recording_id": rec.id,
                       "motion": rec.motion or "", "mean": float(values.mean()),
                       "sd": float(values.std(ddof=1)) if len(values) > 1 else 0.0, "n": int(len(values))})
    return {"athlete_id": athlete_id, "motion": motion, "metric": metric, "points": points}


def _progress_items(store: FileStore, rec: Recording, wanted: str) -> list[dict[str, Any]] | None:
    """The cycles of ``rec`` that count for ``wanted``: an activity (walking, running, squats,
    jumps; "jogging": running bouts at a jogging pace) takes the cycles of the recording's bouts of
    that activity, whatever the recording's label (a live session's running counts as running), with
    the coach's corrections applied; any other word (and a recording processed before bouts existed),
    the recording labelled so. None: the recording does not count."""
    from kneetrack.bouts import Activity, Pace
    from kneetrack.service import bouts_results

    labelled = (rec.motion or "").strip().lower() == wanted
    found = bouts_results.load(store, rec.id) if wanted in Activity.values() + (Pace.JOGGING.value,) else None
    if found is not None:
        match = [b for b in found["bouts"] if (b["activity"] == wanted if wanted != Pace.JOGGING else
                                                 b["activity"] == Activity.RUNNING and b.get("pace") == Pace.JOGGING)]
        return [it for b in match for it in b.get("items") or []] or None
    if wanted and not labelled:  # a recording processed before bouts existed counts by its label
        return None
    return (store.load_strides(rec.id) or {}).get("items", [])


def _metric_value(item: dict[str, Any], metric: str) -> float:
    if metric == "cadence_steps_per_min":
        st = item.get("stride_time_s")
        return 120.0 / st if st else np.nan
    v = item.get(metric)
    return float(v) if v is not None else np.nan
