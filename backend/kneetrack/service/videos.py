"""A recording's videos: the upload (streamed to disk, type checked by its bytes, stored before
anything is read from it), the lookups scoped by club, the offset, and the impacts in the
sensors' data to synchronise on. No HTTP here except the upload's request stream."""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

from fastapi import Request
from sqlalchemy.orm import Session as DbSession
from starlette.concurrency import run_in_threadpool

from kneetrack import impacts
from kneetrack.service import crud, schemas
from kneetrack.service.db import session_scope
from kneetrack.service.errors import BadRequest, NotFound, UnsupportedMedia, UploadTooLarge, VideoTooLarge
from kneetrack.service.job_inputs import job_input
from kneetrack.service.models import Recording, User, Video
from kneetrack.service.processing import load_recording
from kneetrack.service.storage import FileStore, ReceivedForm, StagedFile, receive_multipart
from kneetrack.service.video_probe import MEDIA_TYPES, SNIFF_BYTES, not_a_video_message, probe, sniff_container
from kneetrack.vocab import FileRole

IMPACTS_FILE = "impacts.json"  # in the recording's results folder: the impacts found in its raw data


def _utc(value: dt.datetime | None) -> dt.datetime | None:
    return None if value is None else (value if value.tzinfo else value.replace(tzinfo=dt.timezone.utc))


def video_public(v: Video) -> schemas.VideoPublic:
    return schemas.VideoPublic(
        id=v.id, recording_id=v.recording_id, name=v.name, size_bytes=v.size_bytes, sha256=v.sha256,
        container=v.container, media_type=v.media_type, frame_rate_hz=v.frame_rate_hz, duration_s=v.duration_s,
        width_px=v.width_px, height_px=v.height_px, offset_s=float(v.offset_s or 0.0), synced_at=_utc(v.synced_at),
        uploaded_by=v.uploaded_by or "", created_at=_utc(v.created_at), content_url=f"/api/videos/{v.id}/content")


def get_video(db: DbSession, user: User, video_id: int) -> Video:
    """The video, if ``user`` may see its recording; another club's id is NotFound like a missing one."""
    v = db.get(Video, video_id)
    if v is None:
        raise NotFound("Video", video_id)
    try:
        crud.get_recording(db, user, v.recording_id)
    except NotFound:
        raise NotFound("Video", video_id) from None
    return v


def list_videos(db: DbSession, user: User, recording_id: int) -> list[Video]:
    return list(crud.get_recording(db, user, recording_id).videos)


def update_video(db: DbSession, user: User, video_id: int, body: schemas.VideoUpdate) -> Video:
    v = get_video(db, user, video_id)
    if body.offset_s is not None:
        v.offset_s, v.synced_at = float(body.offset_s), dt.datetime.now(dt.timezone.utc)
    if body.frame_rate_hz is not None:
        v.frame_rate_hz = float(body.frame_rate_hz)
    db.flush()
    return v


def delete_video(db: DbSession, store: FileStore, v: Video) -> None:
    """The row (committed first), then the file: a failed commit never leaves a row without its file."""
    path = store.abspath(v.rel_path)
    db.delete(v)
    db.commit()
    path.unlink(missing_ok=True)


def opens_the_video(range_header: str | None) -> bool:
    """A request for the whole video or from its first byte (a player opening it), not a later range
    (a seek or the next piece while it plays)."""
    return range_header is None or range_header.replace(" ", "").lower().startswith("bytes=0-")


def content_path(db: DbSession, user: User, store: FileStore, video_id: int) -> tuple[Path, Video]:
    v = get_video(db, user, video_id)
    path = store.abspath(v.rel_path)
    if not path.is_file():
        raise NotFound("The file of video", f"{video_id} (it is missing on the server; upload it again)")
    return path, v


# ------------------------------------------------------------------ upload
def _staged_video(form: ReceivedForm) -> tuple[StagedFile, str]:
    """The one video of the form and its container; refused (nothing stored) when it is not one."""
    files = [f for f in form.files if f.field == FileRole.FILE]
    if not files:
        raise BadRequest("No video received: send the video file in the form field 'file'.")
    staged = files[0]
    if staged.size_bytes == 0:
        raise BadRequest(f"The file {staged.filename} is empty (0 bytes): choose the video itself.")
    with open(staged.path, "rb") as fh:
        head = fh.read(SNIFF_BYTES)
    container = sniff_container(head)
    if container is None:
        raise UnsupportedMedia(not_a_video_message(staged.filename, head))
    return staged, container


def _store(db: DbSession, user: User, store: FileStore, recording_id: int, form: ReceivedForm) -> Video:
    rec = crud.get_recording(db, user, recording_id)
    staged, container = _staged_video(form)
    v = Video(recording_id=rec.id, name=staged.filename, rel_path="", size_bytes=staged.size_bytes,
              sha256=staged.sha256, container=container, media_type=MEDIA_TYPES[container], offset_s=0.0,
              uploaded_by_id=user.id, uploaded_by=user.username)
    db.add(v)
    db.flush()
    path = store.adopt(staged, store.video_path(rec.id, v.id, staged.filename))
    v.rel_path = store.relpath(path)
    db.flush()
    return v


def _describe(factory: Any, store: FileStore, video_id: int) -> None:
    """Read the stored video's headers (frame rate, duration, size) into its row."""
    with session_scope(factory) as db:
        v = db.get(Video, video_id)
        if v is None:
            return
        path, container = store.abspath(v.rel_path), v.container
    info = probe(path, container)
    with session_scope(factory) as db:
        v = db.get(Video, video_id)
        if v is None:
            return
        v.frame_rate_hz = round(info.frame_rate_hz, 4) if info.frame_rate_hz else None
        v.duration_s, v.width_px, v.height_px = info.duration_s, info.width_px, info.height_px


async def upload_video(request: Request, recording_id: int) -> dict[str, Any]:
    """Stream the form's video to disk, check it is one, store it with its row (committed), then
    read its headers; the answer is the stored video."""
    state, user = request.app.state, request.state.user

    def in_db(fn, *args):
        def run():
            with session_scope(state.sessionmaker) as db:
                return fn(db, *args)
        return run_in_threadpool(run)

    await in_db(crud.get_recording, user, recording_id)  # 404 before reading the body
    limit = state.settings.max_video_bytes
    try:
        form = await receive_multipart(request.headers, request.stream(), state.store.new_staging_dir(),
                                       file_fields=(FileRole.FILE,), limit_bytes=limit,
                                       max_fields=state.settings.max_form_fields,
                                       max_field_bytes=state.settings.max_form_field_bytes)
    except UploadTooLarge:
        raise VideoTooLarge(limit) from None
    try:
        video_id = await in_db(lambda db: _store(db, user, state.store, recording_id, form).id)
    finally:
        form.discard()
    await run_in_threadpool(_describe, state.sessionmaker, state.store, video_id)
    return await in_db(lambda db: video_public(db.get(Video, video_id)).model_dump(mode="json"))


# ------------------------------------------------------------------ synchronisation
def recording_impacts(store: FileStore, rec: Recording) -> dict[str, Any]:
    """The impacts of the recording's shank acceleration (its raw data, read again; kept in the
    results folder for the recording's generation). Blocking: call it in a worker thread."""
    cached = store.load_json(rec.id, IMPACTS_FILE)
    if cached is not None and cached.get("generation") == rec.job_generation:
        return cached
    files = job_input(rec, store).files
    raw, _ = load_recording(files, rec.format, rec.session.side, dict(rec.reader_options or {}))
    found = impacts.find_impacts(raw.t_s, raw.shank_acc_m_s2)
    out = {"generation": rec.job_generation, "sensor": "shank", "impacts": [i.to_dict() for i in found],
           "best": impacts.best_impact(found)}
    store.save_json(rec.id, IMPACTS_FILE, out)
    return out


def sync_suggestion(v: Video, found: dict[str, Any]) -> dict[str, Any]:
    """Where to look in the video: the best impact's contact and where the video shows it with the
    current offset (video time = recording time + offset_s)."""
    items, best = found["impacts"], found["best"]
    if best is None:
        raise NotFound("An impact to synchronise on in recording",
                       f"{v.recording_id}: its data has no landing or stomp (a peak above 2.5 g). Record a "
                       "stomp or a jump at the start of the next recording; this video's offset can still be "
                       "set by hand")
    event = items[best]
    offset_s = float(v.offset_s or 0.0)
    return {"video_id": v.id, "recording_id": v.recording_id, "sensor": found["sensor"], "impacts": items,
            "best": best, "event_t_s": event["contact_t_s"], "offset_s": offset_s,
            "video_t_s": event["contact_t_s"] + offset_s, "frame_rate_hz": v.frame_rate_hz}
