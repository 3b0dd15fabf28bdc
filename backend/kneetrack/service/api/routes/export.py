"""``GET /api/athletes/{id}/export``: everything kept of one athlete as one zip (the athlete's
right to their data). Layout::

    metadata.json                                  athlete, sessions (calibration), recordings
    session-<sid>/recording-<rid>/<name>           the files as uploaded, under their original names
    session-<sid>/recording-<rid>/reference/<name> reference angle files as uploaded
    session-<sid>/recording-<rid>/video/<name>     videos as uploaded (their offset etc. in metadata.json)
    session-<sid>/recording-<rid>/knee_angle.csv   the result, t,knee_flexion_deg (as ?format=csv)
    session-<sid>/recording-<rid>/strides.json     the strides or repetitions found
    session-<sid>/recording-<rid>/live_meta.json   what a live session said of a recording it stored
    session-<sid>/live/<name>                      the raw live stream (stream.bin, state.json, ...)

``metadata.json`` says which zip member is which file.
"""

from __future__ import annotations

import json
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from fastapi import APIRouter, Request
from fastapi.encoders import jsonable_encoder
from fastapi.responses import StreamingResponse
from sqlalchemy.orm import Session as DbSession
from starlette.concurrency import run_in_threadpool

from kneetrack.service import crud, results, videos
from kneetrack.service.api.deps import CurrentUser
from kneetrack.service.api.params import Id
from kneetrack.service.audit import AuditDep
from kneetrack.service.db import session_scope
from kneetrack.service.errors import ServiceError
from kneetrack.service.models import Athlete, Recording, Session, StoredFile
from kneetrack.service.storage import FileStore
from kneetrack.vocab import AuditAction

router = APIRouter(prefix="/athletes", tags=["athletes"])
_SPOOL_BYTES = 32 * 1024 * 1024  # a zip up to this size stays in memory, a larger one goes to a temp file
_CHUNK = 1 << 20


def _unique(name: str, taken: set[str], prefix: str) -> str:
    """``name``, or ``<prefix>-<name>`` if another file of the folder has it (a pair uploaded under one name)."""
    out = name if name not in taken else f"{prefix}-{name}"
    taken.add(out)
    return out


class _Zip:
    def __init__(self, fileobj: Any):
        self.zip = zipfile.ZipFile(fileobj, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True)
        self.n_files = 0

    def file(self, member: str, path: Path) -> str | None:
        if not path.is_file():
            return None
        self.zip.write(path, member)
        self.n_files += 1
        return member

    def text(self, member: str, text: str) -> str:
        self.zip.writestr(member, text)
        self.n_files += 1
        return member

    def chunks(self, member: str, chunks: Iterable[str]) -> str:
        """A text member written as it comes (a long recording's CSV is never one string)."""
        with self.zip.open(member, "w") as f:
            for chunk in chunks:
                f.write(chunk.encode())
        self.n_files += 1
        return member


def _recording(z: _Zip, store: FileStore, rec: Recording, folder: str) -> dict[str, Any]:
    taken: set[str] = set()
    meta = jsonable_encoder(crud.recording_public(rec))
    meta["inputs"] = [
        {"role": f.role, "name": f.name, "sha256": f.sha256,
         "zip_path": z.file(f"{folder}/{_unique(f.name, taken, f.role)}", store.abspath(f.rel_path))}
        for f in rec.input_files]
    refs = [f for f in rec.files if f.role in (StoredFile.REFERENCE, StoredFile.REFERENCE_REJECTED)]
    ref_taken: set[str] = set()
    meta["reference_files"] = [
        {"name": f.name, "accepted": f.role == StoredFile.REFERENCE, "sha256": f.sha256,
         "zip_path": z.file(f"{folder}/reference/{_unique(f.name, ref_taken, str(i + 1))}",
                            store.abspath(f.rel_path))}
        for i, f in enumerate(refs)]
    video_taken: set[str] = set()
    meta["videos"] = [
        {**jsonable_encoder(videos.video_public(v)),
         "zip_path": z.file(f"{folder}/video/{_unique(v.name, video_taken, str(v.id))}", store.abspath(v.rel_path))}
        for v in rec.videos]
    try:
        meta["knee_angle_csv"] = z.chunks(f"{folder}/knee_angle.csv", results.knee_angle_csv(store, rec))
    except ServiceError:  # not processed (yet), failed, or a calibration recording without an angle
        meta["knee_angle_csv"] = None
    strides = store.load_strides(rec.id) if rec.parsed else None
    meta["strides_json"] = None if strides is None else z.text(f"{folder}/strides.json", json.dumps(strides))
    meta["live_meta_json"] = z.file(f"{folder}/live_meta.json", store.live_meta_path(rec.id))
    return meta


def _session(z: _Zip, db: DbSession, store: FileStore, live_root: Path, s: Session) -> dict[str, Any]:
    meta = jsonable_encoder(crud.session_public(db, s))
    meta["calibration_full"] = s.calibration
    meta["calibration_quality"] = s.calibration_quality
    meta["recordings"] = [_recording(z, store, r, f"session-{s.id}/recording-{r.id}") for r in s.recordings]
    live_dir = live_root / f"session-{s.id}"
    meta["live_files"] = [z.file(f"session-{s.id}/live/{p.name}", p)
                          for p in sorted(live_dir.glob("*")) if p.is_file()] if live_dir.is_dir() else []
    return meta


def build_export(db: DbSession, store: FileStore, live_root: Path, a: Athlete, fileobj: Any) -> int:
    """Write the athlete's zip into ``fileobj``; returns the number of files in it."""
    z = _Zip(fileobj)
    meta = {"format": "kneetrack athlete export 1", "athlete": jsonable_encoder(crud.athlete_public(db, a)),
            "sessions": [_session(z, db, store, live_root, s) for s in a.sessions]}
    z.text("metadata.json", json.dumps(meta, indent=1))
    z.zip.close()
    return z.n_files


@router.get("/{athlete_id}/export", response_class=StreamingResponse,
            responses={200: {"content": {"application/zip": {}},
                             "description": "A zip: the files as uploaded, results as CSV, metadata.json"}})
async def export_athlete(athlete_id: Id, user: CurrentUser, request: Request, audit: AuditDep):
    """Everything kept of the athlete as one zip: raw files as uploaded (original names), each
    recording's knee angle as CSV, and metadata.json (athlete, sessions, recordings, calibration
    qualities, summaries, reference metrics)."""
    state = request.app.state

    def build(spool) -> None:
        with session_scope(state.sessionmaker) as db:
            a = crud.get_athlete(db, user, athlete_id)
            n = build_export(db, state.store, state.live_hub.root, a, spool)
            audit(db, AuditAction.EXPORT, athlete_id=a.id, target=f"athlete {a.id}",
                  detail={"files": n, "bytes": spool.tell()})

    return await zip_response(build, f"athlete-{athlete_id}-export.zip")


async def zip_response(build: Callable[[Any], None], filename: str) -> StreamingResponse:
    """``build(fileobj)`` run in a worker thread into a spooled file (memory up to 32 MB, then a
    temporary file), then streamed as ``filename``."""
    spool = tempfile.SpooledTemporaryFile(max_size=_SPOOL_BYTES)

    def run() -> None:
        build(spool)
        spool.seek(0)

    try:
        await run_in_threadpool(run)
    except BaseException:
        spool.close()
        raise

    def chunks() -> Iterator[bytes]:
        try:
            yield from iter(lambda: spool.read(_CHUNK), b"")
        finally:
            spool.close()

    return StreamingResponse(chunks(), media_type="application/zip", headers={
        "Content-Disposition": f'attachment; filename="{filename}"'})
