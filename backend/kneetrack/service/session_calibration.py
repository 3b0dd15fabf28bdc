"""A session's calibration from its still + AA recordings, run by the job runner after a
calibration recording is read: the newest readable pair is calibrated; on success the
calibration is accepted and every trial processed with another calibration (or none) is
queued again; on failure the recording that triggered it says why."""

from __future__ import annotations

from collections.abc import Callable

from sqlalchemy import select
from sqlalchemy.orm import Session as DbSession
from sqlalchemy.orm import sessionmaker

from kneetrack.calibration import Calibration
from kneetrack.errors import CalibrationError, KneetrackError
from kneetrack.service import processing
from kneetrack.service.db import session_scope
from kneetrack.service.job_inputs import job_input, mark_queued
from kneetrack.service.messages import coach_message
from kneetrack.service.models import Recording, Session
from kneetrack.service.storage import FileStore
from kneetrack.vocab import JobStatus, Role


def refresh(factory: sessionmaker[DbSession], store: FileStore, submit: Callable[[int], None], session_id: int,
            trigger_id: int | None = None) -> None:
    """Calibrate the session from its newest readable still + AA pair (if both exist)."""
    with session_scope(factory) as db:
        session = db.get(Session, session_id)
        if session is None:
            return  # deleted meanwhile
        if session.calibration is not None and trigger_id in (session.calibration_still_id,
                                                              session.calibration_aa_id):
            return  # this recording is part of the accepted calibration (re-read for its angle)
        pair = {}
        for role in (Role.STILL, Role.AA):
            pair[role] = db.scalars(select(Recording).where(
                Recording.session_id == session_id, Recording.role == role, Recording.parsed.is_(True),
                Recording.status.in_((JobStatus.DONE, JobStatus.FAILED)) | (Recording.id == trigger_id))
                .order_by(Recording.id.desc())).first()
        if pair[Role.STILL] is None or pair[Role.AA] is None:
            missing = "AA-rotation" if pair[Role.AA] is None else "still-standing"
            trig = db.get(Recording, trigger_id) if trigger_id else None
            note = f"Waiting for the {missing} recording to calibrate this session."
            if trig is not None and note not in (trig.warnings or []):
                trig.warnings = list(trig.warnings or []) + [note]
            return
        if (session.calibration is not None and session.calibration_still_id == pair[Role.STILL].id
                and session.calibration_aa_id == pair[Role.AA].id):
            return
        still_in, aa_in = job_input(pair[Role.STILL], store), job_input(pair[Role.AA], store)
        still_id, aa_id, side = pair[Role.STILL].id, pair[Role.AA].id, session.side
    files = {**still_in.display_names(), **aa_in.display_names()}
    target = trigger_id or max(still_id, aa_id)
    try:
        cal = processing.calibrate_from_files(still_in, aa_in, side)
    except CalibrationError as exc:
        _calibration_failed(factory, target, coach_message(str(exc), files), exc.quality)
        return
    except KneetrackError as exc:
        _calibration_failed(factory, target, coach_message(f"Calibration failed: {exc}", files), None)
        return
    _accept_calibration(factory, submit, session_id, still_id, aa_id, cal)

def _calibration_failed(factory: sessionmaker[DbSession], recording_id: int, message: str, quality: dict | None) -> None:
    with session_scope(factory) as db:
        rec = db.get(Recording, recording_id)
        if rec is not None:
            rec.status, rec.error = JobStatus.FAILED, f"Calibration failed: {message}" if not message.startswith(
                "Calibration failed") else message
            rec.calibration_quality = processing.json_safe(quality) if quality else None

def _accept_calibration(factory: sessionmaker[DbSession], submit: Callable[[int], None], session_id: int,
                        still_id: int, aa_id: int, cal: Calibration) -> None:
    quality = processing.json_safe(cal.quality or {})
    with session_scope(factory) as db:
        session = db.get(Session, session_id)
        session.calibration = processing.json_safe(cal.to_dict())
        session.calibration_quality = quality
        session.calibration_still_id, session.calibration_aa_id = still_id, aa_id
        session.calibration_version = (session.calibration_version or 0) + 1
        to_requeue = []
        for rid in (still_id, aa_id):
            r = db.get(Recording, rid)
            r.calibration_quality, r.error = quality, None
            if r.status == JobStatus.FAILED:
                r.status = JobStatus.DONE
            r.warnings = [w for w in (r.warnings or []) if not w.startswith("Waiting for the")]
            # its angle (if any) came from another calibration: recompute it with this one
            stale = r.calibration_version_used != session.calibration_version
            if stale and r.status in (JobStatus.DONE, JobStatus.PROCESSING):
                mark_queued(r)
                to_requeue.append(r.id)
        for r in session.recordings:
            if r.role == Role.TRIAL and r.status in (JobStatus.DONE, JobStatus.FAILED) and \
                    r.calibration_version_used != session.calibration_version:
                mark_queued(r)
                to_requeue.append(r.id)
    for rid in to_requeue:
        submit(rid)
