"""A coach's corrections of the records (``PATCH`` of an athlete, a session, a recording): only the
fields sent change; what depends on a changed field is recomputed (a session's leg: every recording
and the calibration; a recording's motion label: its analysis). Raw files are never touched."""

from __future__ import annotations

from sqlalchemy.orm import Session as DbSession

from kneetrack.service import crud, schemas
from kneetrack.service.job_inputs import mark_queued
from kneetrack.service.models import Athlete, Recording, Session, User
from kneetrack.vocab import JobStatus, Role


def _sent(body: schemas.BaseModel) -> dict:
    """The fields the request set to a value (absent or null = unchanged)."""
    return {k: v for k, v in body.model_dump(exclude_unset=True).items() if v is not None}


def update_athlete(db: DbSession, user: User, athlete_id: int, body: schemas.AthleteUpdate) -> tuple[Athlete, dict]:
    a = crud.get_athlete(db, user, athlete_id)
    changes = {k: v for k, v in _sent(body).items() if getattr(a, k) != v}
    for k, v in changes.items():
        setattr(a, k, v)
    db.flush()
    return a, changes


def update_session(db: DbSession, user: User, session_id: int,
                   body: schemas.SessionUpdate) -> tuple[Session, dict, list[int]]:
    """-> (session, changed fields, recordings to process again). A new leg drops the calibration
    (it was computed for the other leg) and queues every recording: the still and AA recordings
    calibrate again, the trials are processed now and once more with the new calibration."""
    s = crud.get_session(db, user, session_id)
    changes = {k: v for k, v in _sent(body).items() if getattr(s, k) != v}
    for k, v in changes.items():
        setattr(s, k, v)
    requeue: list[int] = []
    if "side" in changes:
        s.calibration, s.calibration_quality = None, None
        s.calibration_still_id = s.calibration_aa_id = None
        s.calibration_version = (s.calibration_version or 0) + 1
        for r in s.recordings:
            if r.input_files:
                mark_queued(r)
                requeue.append(r.id)
    db.flush()
    return s, changes, requeue


def update_recording(db: DbSession, user: User, recording_id: int,
                     body: schemas.RecordingUpdate) -> tuple[Recording, dict, bool]:
    """-> (recording, changed fields, queued again). The motion label chooses the analysis of a
    trial (strides, repetitions, jumps): a new label analyses it again."""
    r = crud.get_recording(db, user, recording_id)
    sent = _sent(body)
    if "motion" in sent:
        sent["motion"] = sent["motion"].strip()
    changes = {k: v for k, v in sent.items() if (getattr(r, k) or "") != v}
    for k, v in changes.items():
        setattr(r, k, v)
    requeue = ("motion" in changes and not Role(r.role).is_calibration and bool(r.input_files)
               and r.status != JobStatus.QUEUED)
    if requeue:
        mark_queued(r)
    db.flush()
    return r, changes, requeue
