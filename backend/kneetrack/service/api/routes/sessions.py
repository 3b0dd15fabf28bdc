from __future__ import annotations

from fastapi import APIRouter, Request, Response

from kneetrack import estimators
from kneetrack.io.options import LONG_GAP_POLICIES, SYNC_MODES
from kneetrack.service import crud, deletion, edits, schemas, uploads
from kneetrack.service.api.deps import CurrentUser, DbDep, JobsDep
from kneetrack.service.api.params import Id, IdQuery
from kneetrack.service.audit import AuditDep
from kneetrack.vocab import AuditAction

router = APIRouter(prefix="/sessions", tags=["sessions"])

_UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {"multipart/form-data": {"schema": {
            "type": "object",
            "required": ["role"],
            "properties": {
                "file": {"type": "string", "format": "binary",
                         "description": "One file: native CSV or a single-file format"},
                "thigh": {"type": "string", "format": "binary", "description": "Thigh sensor file (pair)"},
                "shank": {"type": "string", "format": "binary", "description": "Shank sensor file (pair)"},
                "role": {"type": "string", "enum": ["still", "aa", "trial", "continuous"]},
                "motion": {"type": "string", "description": "Free label, e.g. running, squats"},
                "format": {"type": "string", "default": "auto"},
                "method": {"type": "string", "enum": list(estimators.names()), "default": estimators.default()},
                "columns": {"type": "string", "description": "Generic CSV column mapping"},
                "acc_unit": {"type": "string", "enum": ["g", "m/s2"]},
                "gyr_unit": {"type": "string", "enum": ["deg/s", "rad/s"]},
                "rate_hz": {"type": "number"},
                "sync": {"type": "string", "enum": list(SYNC_MODES),
                         "description": "How a thigh + shank pair is put on one clock"},
                "max_gap_s": {"type": "number"},
                "on_long_gap": {"type": "string", "enum": list(LONG_GAP_POLICIES)},
                "still_range": {"type": "string", "description": "continuous: still segment A:B in s"},
                "aa_range": {"type": "string", "description": "continuous: AA segment C:D in s"},
            },
        }}},
    }
}


@router.post("", status_code=201, response_model=schemas.SessionPublic)
def create_session(body: schemas.SessionCreate, user: CurrentUser, db: DbDep, audit: AuditDep):
    s = crud.create_session(db, user, body)
    audit(db, AuditAction.CHANGE, athlete_id=s.athlete_id, target=f"session {s.id}", detail={"created": True})
    return crud.session_public(db, s)


@router.get("", response_model=list[schemas.SessionPublic])
def list_sessions(user: CurrentUser, db: DbDep, audit: AuditDep, athlete_id: IdQuery = None):
    out = [crud.session_public(db, s) for s in crud.list_sessions(db, user, athlete_id)]
    if athlete_id is not None:
        audit(db, AuditAction.VIEW, athlete_id=athlete_id, target=f"athlete {athlete_id} sessions")
    return out


@router.get("/{session_id}", response_model=schemas.SessionDetail)
def get_session(session_id: Id, user: CurrentUser, db: DbDep, audit: AuditDep):
    s = crud.get_session(db, user, session_id)
    audit(db, AuditAction.VIEW, athlete_id=s.athlete_id, target=f"session {s.id}")
    return crud.session_detail(db, s)


@router.patch("/{session_id}", response_model=schemas.SessionPublic)
def update_session(session_id: Id, body: schemas.SessionUpdate, user: CurrentUser, db: DbDep, jobs: JobsDep,
                   audit: AuditDep):
    """Change the session's date, notes or leg. A new leg calibrates the session again and
    processes every recording again (its status is ``queued`` until then)."""
    s, changes, requeue = edits.update_session(db, user, session_id, body)
    if changes:
        audit(db, AuditAction.CHANGE, athlete_id=s.athlete_id, target=f"session {s.id}",
              detail={"changed": sorted(changes), "reprocessed": requeue})
    out = crud.session_public(db, s)
    db.commit()  # the jobs read the queued rows
    for rid in requeue:
        jobs.submit(rid)
    return out


@router.delete("/{session_id}", status_code=204, response_class=Response)
async def delete_session(session_id: Id, user: CurrentUser, request: Request, audit: AuditDep):
    """Delete the session with its recordings, their files and its live stream (closed first)."""
    await deletion.delete_session(request.app.state, user, session_id, audit)
    return Response(status_code=204)


@router.post("/{session_id}/recordings", status_code=202, response_model=schemas.RecordingQueued,
             openapi_extra=_UPLOAD_BODY,
             responses={413: {"description": "Upload larger than KNEETRACK_MAX_UPLOAD_MB"}})
async def upload_recording(session_id: Id, user: CurrentUser, request: Request, audit: AuditDep):
    """Upload one recording (streamed to disk, stored with sha256, then processed in the background)."""
    out = await uploads.upload_recording(request, session_id)
    await audit.in_thread(AuditAction.UPLOAD, session_id=session_id, target=f"recording {out['id']}",
                          detail={"session_id": session_id})
    return out
