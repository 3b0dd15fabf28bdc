"""A recording's bouts of activity, and a coach's corrections of them (docs/api.md, "Bouts")."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from kneetrack.service import bouts_results, crud, schemas
from kneetrack.service.api.deps import CoachUser, CurrentUser, DbDep, StoreDep
from kneetrack.service.api.params import Id
from kneetrack.service.audit import AuditDep
from kneetrack.vocab import AuditAction, JobStatus, Role

router = APIRouter(tags=["bouts"])


@router.get("/recordings/{recording_id}/bouts")
def get_bouts(recording_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, audit: AuditDep) -> dict[str, Any]:
    """The bouts (standing, walking, running, squats, jumps, other) with their strides or repetitions,
    statistics and mean +- SD cycle; the bouts of each activity pooled; the coach's corrections."""
    rec = crud.get_recording(db, user, recording_id)
    crud.require_done(rec)
    audit(db, AuditAction.VIEW, athlete_id=rec.session.athlete_id, target=f"recording {rec.id} bouts")
    return bouts_results.public(rec.id, bouts_results.load(store, rec.id))


# a plain def: FastAPI runs it in a worker thread (the statistics are recomputed, numpy work)
@router.post("/recordings/{recording_id}/bouts/corrections")
def correct_bouts(recording_id: Id, body: schemas.BoutCorrection, user: CoachUser, db: DbDep, store: StoreDep,
                  audit: AuditDep) -> dict[str, Any]:
    """Relabel a bout, split it at a time, merge it with the next, trim the recording's start/end, or
    reset every correction. Stored beside the result (the raw file is never changed); kept when
    the recording is processed again."""
    rec = crud.get_recording(db, user, recording_id)
    crud.require_done(rec)
    out = bouts_results.correct(store, rec.id, body.model_dump())
    audit(db, AuditAction.CHANGE, athlete_id=rec.session.athlete_id, target=f"recording {rec.id} bouts",
          detail={k: v for k, v in body.model_dump().items() if v is not None})
    return out


@router.get("/sessions/{session_id}/bouts")
def session_bouts(session_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, audit: AuditDep) -> dict[str, Any]:
    """The bouts of each activity pooled across the session's processed recordings (trials and
    continuous ones; corrections applied)."""
    ses = crud.get_session(db, user, session_id)
    recs = [r for r in ses.recordings if r.status == JobStatus.DONE and r.role in (Role.TRIAL, Role.CONTINUOUS)]
    audit(db, AuditAction.VIEW, athlete_id=ses.athlete_id, target=f"session {ses.id} bouts")
    return {"session_id": ses.id, "pooled": bouts_results.session_pooled(store, recs)}
