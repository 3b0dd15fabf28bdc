from __future__ import annotations

import re
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.encoders import jsonable_encoder
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse

from kneetrack import estimators
from kneetrack.service import crud, deletion, edits, results, schemas, uploads
from kneetrack.service.api.deps import CurrentUser, DbDep, JobsDep, SettingsDep, StoreDep
from kneetrack.service.api.params import Id
from kneetrack.service.audit import AuditDep
from kneetrack.vocab import AuditAction, JobStatus

router = APIRouter(prefix="/recordings", tags=["recordings"])
_METHOD_PATTERN = f"^({'|'.join(map(re.escape, estimators.names()))})$"

_REFERENCE_BODY = {"requestBody": {"required": True, "content": {"multipart/form-data": {"schema": {
    "type": "object", "required": ["file"],
    "properties": {"file": {"type": "string", "format": "binary",
                            "description": "CSV with columns t,knee_flexion_deg (any rate)"}}}}}}}


@router.get("/{recording_id}", response_model=schemas.RecordingPublic)
def get_recording(recording_id: Id, user: CurrentUser, db: DbDep, audit: AuditDep):
    rec = crud.get_recording(db, user, recording_id)
    audit(db, AuditAction.VIEW, athlete_id=rec.session.athlete_id, target=f"recording {rec.id}")
    return crud.recording_public(rec)


@router.patch("/{recording_id}", response_model=schemas.RecordingPublic)
def update_recording(recording_id: Id, body: schemas.RecordingUpdate, user: CurrentUser, db: DbDep, jobs: JobsDep,
                     audit: AuditDep):
    """Change the recording's motion label or notes. A new motion label analyses the recording
    again (its status is ``queued`` until then); the raw files never change."""
    rec, changes, requeue = edits.update_recording(db, user, recording_id, body)
    if changes:
        audit(db, AuditAction.CHANGE, athlete_id=rec.session.athlete_id, target=f"recording {rec.id}",
              detail={"changed": sorted(changes), "reprocess": requeue})
    out = crud.recording_public(rec)
    db.commit()
    if requeue:
        jobs.submit(rec.id)
    return out


@router.delete("/{recording_id}", status_code=204, response_class=Response)
async def delete_recording(recording_id: Id, user: CurrentUser, request: Request, audit: AuditDep):
    """Delete the recording with its files (as received, results, references) and method results."""
    await deletion.delete_recording(request.app.state, user, recording_id, audit)
    return Response(status_code=204)


@router.get("/{recording_id}/knee-angle", response_model=schemas.KneeAngleSeries,
            responses={200: {"content": {"text/csv": {}}},
                       202: {"model": schemas.MethodResultPending,
                             "description": "The angle by `method` is being computed: ask again"},
                       422: {"description": "The angle by `method` could not be computed (the reason)"}})
def knee_angle(recording_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, jobs: JobsDep, settings: SettingsDep, audit: AuditDep,
               max_points: Annotated[int | None, Query(ge=2, le=2_000_000, description=(
                   "At most this many points (min/max per bucket, so peaks survive); the server's "
                   "KNEETRACK_MAX_ANGLE_POINTS (50,000) when absent or larger. The full resolution: format=csv"))
               ] = None,
               format: Annotated[str, Query(pattern="^(json|csv)$")] = "json",
               method: Annotated[str | None, Query(pattern=_METHOD_PATTERN,
                                                   description="Another method than the stored result: "
                                                               "the first request queues its computation "
                                                               "and answers 202 until it is done")] = None):
    rec = crud.get_recording(db, user, recording_id)
    pending = results.method_result(db, rec, method)
    audit(db, AuditAction.VIEW, athlete_id=rec.session.athlete_id, target=f"recording {rec.id} knee-angle")
    if pending is not None:
        body = results.pending_json(pending)
        db.commit()  # the job reads the row
        if pending.status == JobStatus.QUEUED:
            jobs.submit_method(rec.id, pending.job_generation, pending.method)
        return JSONResponse(jsonable_encoder(body), status_code=202, headers={"Retry-After": "1"})
    if format == "csv":
        return StreamingResponse(results.knee_angle_csv(store, rec, method), media_type="text/csv", headers={
            "Content-Disposition": f'attachment; filename="recording-{rec.id}-knee-angle.csv"'})
    return results.knee_angle_json(store, rec, max_points, method, cap=settings.max_angle_points)


@router.get("/{recording_id}/strides", response_model=schemas.StridesPublic)
def strides(recording_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, audit: AuditDep):
    rec = crud.get_recording(db, user, recording_id)
    out = results.strides_json(store, rec)
    audit(db, AuditAction.VIEW, athlete_id=rec.session.athlete_id, target=f"recording {rec.id} strides")
    return out


@router.post("/{recording_id}/reprocess", status_code=202, response_model=schemas.RecordingQueued)
def reprocess(recording_id: Id, user: CurrentUser, db: DbDep, jobs: JobsDep, audit: AuditDep,
              body: schemas.ReprocessRequest | None = None):
    rec = crud.request_reprocess(db, crud.get_recording(db, user, recording_id), body or schemas.ReprocessRequest())
    audit(db, AuditAction.CHANGE, athlete_id=rec.session.athlete_id, target=f"recording {rec.id}",
          detail={"reprocess": True, "method": rec.method})
    db.commit()
    jobs.submit(rec.id)
    return {"id": rec.id, "status": rec.status}


@router.post("/{recording_id}/reference", openapi_extra=_REFERENCE_BODY)
async def upload_reference(recording_id: Id, user: CurrentUser, request: Request, audit: AuditDep):
    """Store a reference angle (e.g. motion capture) and score the estimate against it."""
    out = await uploads.upload_reference(request, recording_id)
    await audit.in_thread(AuditAction.CHANGE, recording_id=recording_id, target=f"recording {recording_id}",
                          detail={"reference": True})
    return JSONResponse(out, status_code=202 if out.get("status") == "pending" else 200)


@router.get("/{recording_id}/reference", response_model=schemas.ReferencePublic)
def get_reference(recording_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, audit: AuditDep):
    rec = crud.get_recording(db, user, recording_id)
    out = results.reference_json(store, rec)
    audit(db, AuditAction.VIEW, athlete_id=rec.session.athlete_id, target=f"recording {rec.id} reference")
    return out


@router.get("/{recording_id}/files/{file_index}", response_class=FileResponse,
            responses={200: {"content": {"application/octet-stream": {}}}})
def download_file(recording_id: Id, user: CurrentUser, file_index: int, db: DbDep, store: StoreDep, audit: AuditDep):
    """The uploaded file as received (``file_index`` counts the recording's ``files`` from 0)."""
    path, name = crud.input_file(db, user, store, recording_id, file_index)
    audit(db, AuditAction.VIEW, athlete_id=crud.get_recording(db, user, recording_id).session.athlete_id,
          target=f"recording {recording_id} file {file_index}")
    return FileResponse(path, filename=name, media_type="application/octet-stream")
