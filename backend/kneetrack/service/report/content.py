"""What a session's report and tables say, read with the functions the routes use: the session,
athlete and recordings as their public schemas give them (crud), the strides and the angle as
results.py serves them, the progress as ``GET /api/athletes/{id}/progress`` answers. Nothing is
computed here that the API does not already answer, so every number of the report is the API's.

A report's *parts* are the activity bouts of the session's trials, as ``GET /api/recordings/{id}/bouts``
answers them (the coach's corrections applied): one part per bout with strides or repetitions
(walking, running, squats, jumps; standing has none), with that bout's strides, cycle and statistics.
A recording without bouts (processed before they existed) is one part, the whole recording; a
result's own ``summary["bouts"]`` list is split the same way (``split_bouts``)."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from fastapi.encoders import jsonable_encoder
from sqlalchemy import select
from sqlalchemy.orm import Session as DbSession

from kneetrack.service import bilateral_results, bouts_results, crud, results
from kneetrack.service.models import Recording, Session
from kneetrack.service.report import bilateral
from kneetrack.service.storage import FileStore
from kneetrack.vocab import JobStatus, Role

TRACE_POINTS = 3000  # the angle trace of the report, at most (min/max per bucket: the peaks are kept)
PROGRESS_METRIC = {"gait": "peak_swing_flexion_deg", "repetitions": "peak_flexion_deg"}


@dataclass
class Part:
    """One activity bout (today: one processed trial, the whole recording)."""

    recording: dict[str, Any]          # GET /api/recordings/{id}
    strides: dict[str, Any]            # GET /api/recordings/{id}/strides, the items of this bout
    angle: dict[str, Any]              # GET /api/recordings/{id}/knee-angle?max_points=TRACE_POINTS
    label: str
    t_start_s: float | None = None
    t_end_s: float | None = None
    summary: dict[str, Any] | None = None  # the bout's summary (the recording's for a whole recording)
    bout: int | None = None            # 1, 2, ... of the recording's bouts; None: the whole recording
    activity: str | None = None        # the bout's activity (walking, running, ...): its progress chart
    leg: str | None = None             # a session of both legs: the leg of this part (report/bilateral.py)

    @property
    def kind(self) -> str:
        return self.strides.get("kind", "none")


@dataclass
class Content:
    session: dict[str, Any]            # GET /api/sessions/{id} without its recordings
    athlete: dict[str, Any]            # GET /api/athletes/{id} without its sessions
    parts: list[Part]
    calibration_recordings: list[dict[str, Any]]
    other_recordings: list[dict[str, Any]]  # trials not processed (failed, still queued): named, not shown
    progress: dict[str, dict[str, Any]] = field(default_factory=dict)  # motion -> GET .../progress answer
    symmetry: list[dict[str, Any]] = field(default_factory=list)  # both legs: GET .../symmetry per trial


def trial_recordings(s: Session) -> list[Recording]:
    return [r for r in s.recordings if Role(r.role) in (Role.TRIAL, Role.CONTINUOUS)]


def gather(db: DbSession, store: FileStore, s: Session, *, with_angle: bool = True) -> Content:
    """The content of session ``s`` (already checked to be visible to whoever asked)."""
    parts, others = [], []
    for r in trial_recordings(s):
        if r.status != JobStatus.DONE:
            others.append(jsonable_encoder(crud.recording_public(r)))
            continue
        parts.extend(recording_parts(store, r, with_angle=with_angle))
    cals = [jsonable_encoder(crud.recording_public(r)) for r in s.recordings if Role(r.role).is_calibration]
    session = jsonable_encoder(crud.session_public(db, s))
    athlete = jsonable_encoder(crud.athlete_public(db, s.athlete))
    out = Content(session, athlete, parts, cals, others)
    out.progress = progress(db, store, s, parts)
    out.symmetry = bilateral.session_symmetry(store, [r for r in trial_recordings(s) if r.status == JobStatus.DONE])
    return out


def recording_parts(store: FileStore, r: Recording, *, with_angle: bool = True) -> list[Part]:
    rec = jsonable_encoder(crud.recording_public(r))
    if bilateral_results.is_bilateral(r):
        return bilateral.leg_parts(store, r, rec, with_angle, Part, TRACE_POINTS)
    strides = results.strides_json(store, r)
    angle = (results.knee_angle_json(store, r, TRACE_POINTS, cap=TRACE_POINTS) if with_angle
             else {"t": [], "knee_flexion_deg": []})
    found = bouts_results.public(r.id, bouts_results.load(store, r.id))["bouts"]
    if any(b.get("n_cycles") for b in found):
        return bout_parts(rec, found, angle)
    return split_bouts(rec, strides, angle)


_CYCLE_KIND = {"stride": ("gait", "strides"), "repetition": ("repetitions", "repetitions")}


def bout_parts(rec: dict[str, Any], found: list[dict[str, Any]], angle: dict[str, Any]) -> list[Part]:
    """A part per bout with cycles (the API's bouts of one recording): its strides, cycle and
    statistics as the bouts route answers them, the recording's angle points inside it."""
    out = []
    for b in found:
        if not b.get("n_cycles") or b.get("cycle_kind") not in _CYCLE_KIND:
            continue
        kind, key = _CYCLE_KIND[b["cycle_kind"]]
        t0, t1 = float(b["t_start_s"]), float(b["t_end_s"])
        inside = [(t, y) for t, y in zip(angle.get("t") or [], angle.get("knee_flexion_deg") or []) if t0 <= t <= t1]
        ys = [y for _, y in inside if y is not None]
        summary = {"duration_s": b["duration_s"], "min_deg": min(ys) if ys else None,
                   "max_deg": b.get("peak_flexion_deg"), "range_deg": b.get("range_of_motion_deg"),
                   "calibration_source": (rec.get("summary") or {}).get("calibration_source"), key: b.get("summary")}
        word = b.get("pace") or b["activity"]  # a running bout at a jogging pace: "jogging"
        out.append(Part(rec, {"kind": kind, "items": b.get("items") or [], "cycle": b.get("cycle")},
                        {"t": [t for t, _ in inside], "knee_flexion_deg": [y for _, y in inside]},
                        f"{word} (bout {b['index'] + 1})", t0, t1, summary, b["index"] + 1, b["activity"]))
    return out


def split_bouts(rec: dict[str, Any], strides: dict[str, Any], angle: dict[str, Any]) -> list[Part]:
    """The parts of one recording (its API answers): a part per bout of ``summary["bouts"]`` with
    the strides that start inside it, else one part, the whole recording."""
    label = rec["motion"] or f"Recording {rec['id']}"
    bouts = (rec.get("summary") or {}).get("bouts") or []
    if not bouts:
        return [Part(rec, strides, angle, label, summary=rec.get("summary"))]
    out = []
    for i, b in enumerate(bouts, start=1):
        t0, t1 = float(b["t_start_s"]), float(b["t_end_s"])
        items = [it for it in strides["items"] if t0 <= float(it["t_start_s"]) < t1]
        out.append(Part(rec, {**strides, "items": items, "cycle": b.get("cycle", strides.get("cycle"))},
                        angle, f"{b.get('label') or b.get('motion') or label} (bout {i})", t0, t1,
                        b.get("summary"), i))
    return out


def progress(db: DbSession, store: FileStore, s: Session, parts: list[Part]) -> dict[str, dict[str, Any]]:
    """Per motion of the session's parts: the athlete's progress on the motion's main metric (as
    ``GET /api/athletes/{id}/progress?motion=&metric=`` answers), up to this session's date."""
    out: dict[str, dict[str, Any]] = {}
    for p in parts:
        motion, metric = p.activity or p.recording["motion"], PROGRESS_METRIC.get(p.kind)
        if not motion or metric is None or motion in out:
            continue
        answer = jsonable_encoder(results.athlete_progress(db, store, s.athlete_id, motion, metric))
        answer["points"] = [pt for pt in answer["points"] if pt["date"] <= s.date.isoformat()]
        out[motion] = answer
    return out


def fingerprint(db: DbSession, s: Session) -> str:
    """Changes whenever what the report of ``s`` says may change: the session, its athlete, and the
    results of the athlete's sessions up to this one's date (the progress chart)."""
    rows = db.execute(select(Recording.id, Recording.job_generation, Recording.status, Recording.updated_at,
                             Recording.motion, Session.id, Session.date)
                      .join(Session, Recording.session_id == Session.id)
                      .where(Session.athlete_id == s.athlete_id, Session.date <= s.date)
                      .order_by(Recording.id)).all()
    pending = {JobStatus.QUEUED, JobStatus.PROCESSING}
    key = {"session": [s.id, s.date.isoformat(), s.notes, str(s.side), s.calibration_version, s.symmetry_threshold_pct,
                       s.athlete.name, s.athlete.notes, str(s.athlete.side)],
           # a recording being processed: not its updated_at, which every progress report moves
           "recordings": [[str(v) for v in (row[:3] if row[2] in pending else row)] for row in rows], "format": 1}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:24]


def today() -> str:
    return dt.date.today().isoformat()
