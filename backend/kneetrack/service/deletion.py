"""Deleting an athlete (with every session, recording, stored file, method result, reference and
live stream), a session or a recording: the athlete's right to erasure.

Order: the audit event that says a deletion happened and the rows go first (one transaction;
the database cascades to method results, stored-file rows and gateway tokens), then each deleted
session's live stream is closed and its directory removed (the live hub), then the recordings'
directories. A processing job still running for a deleted recording finds its row gone and stops
without writing (jobs.py). The audit event keeps ids and counts, never names or data.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy.orm import Session as DbSession
from starlette.concurrency import run_in_threadpool

from kneetrack.service import crud
from kneetrack.service.audit import RequestAudit
from kneetrack.service.db import session_scope
from kneetrack.service.models import Athlete, Recording, Session, User
from kneetrack.service.storage import FileStore
from kneetrack.vocab import AuditAction


@dataclass
class Deleted:
    """What a deletion removed: the ids whose directories go from disk, and the audit's detail."""

    target: str
    athlete_id: int
    session_ids: list[int] = field(default_factory=list)
    recording_ids: list[int] = field(default_factory=list)
    n_files: int = 0
    n_bytes: int = 0

    def add_recording(self, r: Recording) -> None:
        self.recording_ids.append(r.id)
        self.n_files += len(r.files)
        self.n_bytes += sum(int(f.size_bytes or 0) for f in r.files)

    def add_session(self, s: Session) -> None:
        self.session_ids.append(s.id)
        for r in s.recordings:
            self.add_recording(r)

    @property
    def detail(self) -> dict[str, Any]:
        return {"sessions": len(self.session_ids), "recordings": len(self.recording_ids),
                "files": self.n_files, "bytes": self.n_bytes}


def _athlete(db: DbSession, user: User, athlete_id: int) -> tuple[Deleted, Athlete]:
    a = crud.get_athlete(db, user, athlete_id)
    out = Deleted(target=f"athlete {a.id}", athlete_id=a.id)
    for s in a.sessions:
        out.add_session(s)
    return out, a


def _session(db: DbSession, user: User, session_id: int) -> tuple[Deleted, Session]:
    s = crud.get_session(db, user, session_id)
    out = Deleted(target=f"session {s.id}", athlete_id=s.athlete_id)
    out.add_session(s)
    return out, s


def _recording(db: DbSession, user: User, recording_id: int) -> tuple[Deleted, Recording]:
    r = crud.get_recording(db, user, recording_id)
    s = r.session
    out = Deleted(target=f"recording {r.id}", athlete_id=s.athlete_id)
    out.add_recording(r)
    # the session keeps its accepted calibration (its trials were processed with it), but no longer
    # names a recording that does not exist (as a reprocess of a calibration recording does)
    if r.id in (s.calibration_still_id, s.calibration_aa_id):
        s.calibration_still_id = s.calibration_aa_id = None
    return out, r


async def _delete(state: Any, plan: Callable[[DbSession, User, int], tuple[Deleted, Any]], user: User, ident: int,
                  audit: RequestAudit) -> Deleted:
    """Rows and the audit event in one transaction (a worker thread), then live streams, then files."""

    def in_db() -> Deleted:
        with session_scope(state.sessionmaker) as db:
            deleted, row = plan(db, user, ident)
            audit(db, AuditAction.DELETE, athlete_id=deleted.athlete_id, target=deleted.target,
                  detail=deleted.detail)
            db.delete(row)
            db.flush()
            return deleted

    deleted = await run_in_threadpool(in_db)
    for sid in deleted.session_ids:
        await state.live_hub.discard(sid)
    await run_in_threadpool(_remove_files, state.store, deleted)
    return deleted


def _remove_files(store: FileStore, deleted: Deleted) -> None:
    for rid in deleted.recording_ids:
        store.remove_recording(rid)


async def delete_athlete(state: Any, user: User, athlete_id: int, audit: RequestAudit) -> Deleted:
    """The athlete, every session and recording of theirs, their files and live streams."""
    return await _delete(state, _athlete, user, athlete_id, audit)


async def delete_session(state: Any, user: User, session_id: int, audit: RequestAudit) -> Deleted:
    """The session, its recordings, their files and its live stream."""
    return await _delete(state, _session, user, session_id, audit)


async def delete_recording(state: Any, user: User, recording_id: int, audit: RequestAudit) -> Deleted:
    """The recording, its files (inputs, results, references) and method results."""
    return await _delete(state, _recording, user, recording_id, audit)
