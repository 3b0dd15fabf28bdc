"""A recording's videos (docs/api.md, "Videos"): upload, list, read, the bytes with HTTP range
requests, the offset to the sensors' clock, the impacts to synchronise on, delete."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from starlette.concurrency import run_in_threadpool

from kneetrack.service import schemas, videos
from kneetrack.service.api.deps import CoachUser, CurrentUser, DbDep, StoreDep
from kneetrack.service.api.params import Id
from kneetrack.service.audit import AuditDep
from kneetrack.service.db import session_scope
from kneetrack.vocab import AuditAction

router = APIRouter(tags=["videos"])

_VIDEO_BODY = {"requestBody": {"required": True, "content": {"multipart/form-data": {"schema": {
    "type": "object", "required": ["file"],
    "properties": {"file": {"type": "string", "format": "binary",
                            "description": "The video as the phone saved it: MP4, MOV or WebM"}}}}}}}


@router.post("/recordings/{recording_id}/videos", status_code=201, response_model=schemas.VideoPublic,
             openapi_extra=_VIDEO_BODY,
             responses={413: {"description": "Larger than the server's video limit"},
                        415: {"description": "Not an MP4, MOV or WebM video (by its content)"}})
async def upload_video(recording_id: Id, user: CoachUser, request: Request, audit: AuditDep):
    """Attach a video: streamed to disk, checked by its content, stored, then its frame rate read."""
    out = await videos.upload_video(request, recording_id)
    await audit.in_thread(AuditAction.UPLOAD, recording_id=recording_id, target=f"video {out['id']}",
                          detail={"recording": recording_id, "bytes": out["size_bytes"]})
    return JSONResponse(out, status_code=201)


@router.get("/recordings/{recording_id}/videos", response_model=list[schemas.VideoPublic])
def list_videos(recording_id: Id, user: CurrentUser, db: DbDep):
    return [videos.video_public(v) for v in videos.list_videos(db, user, recording_id)]


@router.get("/videos/{video_id}", response_model=schemas.VideoPublic)
def get_video(video_id: Id, user: CurrentUser, db: DbDep):
    return videos.video_public(videos.get_video(db, user, video_id))


@router.get("/videos/{video_id}/content", response_class=FileResponse,
            responses={200: {"content": {"video/mp4": {}, "video/webm": {}, "video/quicktime": {}}},
                       206: {"description": "The byte range asked for (Range: bytes=...)"},
                       416: {"description": "The range is outside the file"}})
def video_content(video_id: Id, user: CurrentUser, request: Request, db: DbDep, store: StoreDep, audit: AuditDep):
    """The video's bytes; answers ``Range`` requests with 206 (a player seeks without downloading)."""
    path, v = videos.content_path(db, user, store, video_id)
    if videos.opens_the_video(request.headers.get("range")):  # one audit event per viewing, not per seek
        audit(db, AuditAction.VIEW, athlete_id=v.recording.session.athlete_id, target=f"video {v.id}")
    return FileResponse(path, media_type=v.media_type, filename=v.name, content_disposition_type="inline",
                        headers={"Cache-Control": "private, max-age=3600"})


@router.patch("/videos/{video_id}", response_model=schemas.VideoPublic)
def update_video(video_id: Id, body: schemas.VideoUpdate, user: CoachUser, db: DbDep, audit: AuditDep):
    """Set the offset to the sensors' clock (video time = recording time + offset_s) or the frame rate."""
    v = videos.update_video(db, user, video_id, body)
    audit(db, AuditAction.CHANGE, athlete_id=v.recording.session.athlete_id, target=f"video {v.id}",
          detail=body.model_dump(exclude_none=True))
    return videos.video_public(v)


@router.get("/videos/{video_id}/sync", response_model=schemas.SyncSuggestion)
async def sync_suggestion(video_id: Id, user: CurrentUser, request: Request):
    """The impacts (landings, stomps) in the recording's data and the one to synchronise on."""
    state = request.app.state

    def run():
        with session_scope(state.sessionmaker) as db:
            v = videos.get_video(db, user, video_id)
            return videos.sync_suggestion(v, videos.recording_impacts(state.store, v.recording))

    return await run_in_threadpool(run)


@router.delete("/videos/{video_id}", status_code=204, response_class=Response)
def delete_video(video_id: Id, user: CoachUser, db: DbDep, store: StoreDep, audit: AuditDep):
    v = videos.get_video(db, user, video_id)
    audit(db, AuditAction.DELETE, athlete_id=v.recording.session.athlete_id, target=f"video {v.id}",
          detail={"bytes": v.size_bytes})
    videos.delete_video(db, store, v)
    return Response(status_code=204)
