from __future__ import annotations

import re
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.encoders import jsonable_encoder
from fastapi.responses import FileResponse, JSONResponse, Response

from kneetrack import estimators
from kneetrack.service import crud, results, schemas, uploads
from kneetrack.service.api.deps import CurrentUser, DbDep, JobsDep, StoreDep
from kneetrack.vocab import JobStatus

router = APIRouter(prefix="/recordings", tags=["recordings"])
_METHOD_PATTERN = f"^({'|'.join(map(re.escape, estimators.names()))})$"

_REFERENCE_BODY = {"requestBody": {"required": True, "content": {"multipart/form-data": {"schema": {
    "type": "object", "required": ["file"],
    "properties": {"file": {"type": "string", "format": "binary",
                            "description": "CSV with columns t,knee_flexion_deg (any rate)"}}}}}}}


@router.get("/{recording_id}", response_model=schemas.RecordingPublic)
def get_recording(recording_id: int, user: CurrentUser, db: DbDep):
    return crud.recording_public(crud.get_recording(db, user, recording_id))


@router.get("/{recording_id}/knee-angle", response_model=schemas.KneeAngleSeries,
            responses={200: {"content": {"text/csv": {}}},
                       202: {"model": schemas.MethodResultPending,
                             "description": "The angle by `method` is being computed: ask again"},
                       422: {"description": "The angle by `method` could not be computed (the reason)"}})
def knee_angle(recording_id: int, user: CurrentUser, db: DbDep, store: StoreDep, jobs: JobsDep,
               max_points: Annotated[int | None, Query(ge=2, le=2_000_000)] = None,
               format: Annotated[str, Query(pattern="^(json|csv)$")] = "json",
               method: Annotated[str | None, Query(pattern=_METHOD_PATTERN,
                                                   description="Another method than the stored result: "
                                                               "the first request queues its computation "
                                                               "and answers 202 until it is done")] = None):
    rec = crud.get_recording(db, user, recording_id)
    pending = results.method_result(db, rec, method)
    if pending is not None:
        body = results.pending_json(pending)
        db.commit()  # the job reads the row
        if pending.status == JobStatus.QUEUED:
            jobs.submit_method(rec.id, pending.job_generation, pending.method)
        return JSONResponse(jsonable_encoder(body), status_code=202, headers={"Retry-After": "1"})
    if format == "csv":
        return Response(results.knee_angle_csv(store, rec, method), media_type="text/csv", headers={
            "Content-Disposition": f'attachment; filename="recording-{rec.id}-knee-angle.csv"'})
    return results.knee_angle_json(store, rec, max_points, method)


@router.get("/{recording_id}/strides", response_model=schemas.StridesPublic)
def strides(recording_id: int, user: CurrentUser, db: DbDep, store: StoreDep):
    return results.strides_json(store, crud.get_recording(db, user, recording_id))


@router.post("/{recording_id}/reprocess", status_code=202, response_model=schemas.RecordingQueued)
def reprocess(recording_id: int, user: CurrentUser, db: DbDep, jobs: JobsDep, body: schemas.ReprocessRequest | None = None):
    rec = crud.request_reprocess(db, crud.get_recording(db, user, recording_id), body or schemas.ReprocessRequest())
    db.commit()
    jobs.submit(rec.id)
    return {"id": rec.id, "status": rec.status}


@router.post("/{recording_id}/reference", openapi_extra=_REFERENCE_BODY)
async def upload_reference(recording_id: int, user: CurrentUser, request: Request):
    """Store a reference angle (e.g. motion capture) and score the estimate against it."""
    out = await uploads.upload_reference(request, recording_id)
    return JSONResponse(out, status_code=202 if out.get("status") == "pending" else 200)


@router.get("/{recording_id}/reference", response_model=schemas.ReferencePublic)
def get_reference(recording_id: int, user: CurrentUser, db: DbDep, store: StoreDep):
    return results.reference_json(store, crud.get_recording(db, user, recording_id))


@router.get("/{recording_id}/files/{file_index}", response_class=FileResponse,
            responses={200: {"content": {"application/octet-stream": {}}}})
def download_file(recording_id: int, file_index: int, user: CurrentUser, db: DbDep, store: StoreDep):
    """The uploaded file as received (``file_index`` counts the recording's ``files`` from 0)."""
    path, name = crud.input_file(db, user, store, recording_id, file_index)
    return FileResponse(path, filename=name, media_type="application/octet-stream")
