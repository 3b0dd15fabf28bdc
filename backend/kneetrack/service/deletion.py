"""Deleting an athlete (with every session, recording, stored file, method result, reference, video and
live stream), a session or a recording: the athlete's right to erasure.

An athlete's own log-in (a user with role athlete linked to them) is deleted with them, its tokens
with it: it exists only to read that athlete's data, so with the athlete gone it could see nothing,
and its user name is the athlete's personal data too (a disabled, unlinked account would keep it).
Each such account removed gets an audit event of its own (``user <id>``).

Order: the audit events that say a deletion happened and the rows go first (one transaction;
the database cascades to method results, stored-file rows and tokens), then each deleted
session's live stream is closed and its directory removed (the live hub), then the recordings'
directories. A processing job still running for a deleted recording finds its row gone and stops
without writing (jobs.py). The audit event keeps ids and counts, never names or data.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session as DbSession
from starlette.concurrency import run_in_threadpool

from kneetrack.service import crud
from kneetrack.service.audit import RequestAudit
from kneetrack.service.db import session_scope
from kneetrack.service.models import Athlete, Recording, Session, User
from kneetrack.service.storage import FileStore
from kneetrack.vocab import AuditAction, UserRole


@dataclass
class Deleted:
    """What a deletion removed: the ids whose directories go from disk, and the audit's detail."""

    target: str
    athlete_id: int
    session_ids: list[int] = field(default_factory=list)
    recording_ids: list[int] = field(default_factory=list)
    user_ids: list[int] = field(default_factory=list)  # the athlete's own accounts
    n_files: int = 0
    n_bytes: int = 0

    def add_recording(self, r: Recording) -> None:
        self.recording_ids.append(r.id)
        self.n_files += len(r.files) + len(r.videos)  # the videos go with the recording's folder
        self.n_bytes += sum(int(f.size_bytes or 0) for f in [*r.files, *r.videos])

    def add_session(self, s: Session) -> None:
        self.session_ids.append(s.id)
        for r in s.recordings:
            self.add_recording(r)

    @property
    def detail(self) -> dict[str, Any]:
        out = {"sessions": len(self.session_ids), "recordings": len(self.recording_ids),
               "files": self.n_files, "bytes": self.n_bytes}
        if self.user_ids:
            out["accounts"] = len(self.user_ids)
        return out


def _athlete(db: DbSession, user: User, athlete_id: int) -> tuple[Deleted, Athlete]:
    a = crud.get_athlete(db, user, athlete_id)
    out = Deleted(target=f"athlete {a.id}", athlete_id=a.id)
    for s in a.sessions:
        out.add_session(s)
    out.user_ids = list(db.scalars(select(User.id).where(User.athlete_id == a.id, User.role == UserRole.ATHLETE)
                                   .order_by(User.id)))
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
            for uid in deleted.user_ids:  # the athlete's own log-in goes with them (its tokens cascade)
                audit(db, AuditAction.USER, athlete_id=deleted.athlete_id, target=f"user {uid}",
                      detail={"removed": True, "with": deleted.target})
                db.delete(db.get(User, uid))
            db.delete(row)
            db.flush()
            return deleted

    deleted = await run_in_threadpool(in_db)
    for sid in deleted.session_ids:
        await state.live_hub.discard(sid)
    await run_in_threadpool(_remove_files, state.store, deleted)
    return deleted


def _remove_files(store: FileStore, deleted: Deleted) -> None:
    from kneetrack.service.report.store import ReportStore

    for rid in deleted.recording_ids:
        store.remove_recording(rid)
    for sid in deleted.session_ids:
        ReportStore(store.data_dir).remove_session(sid)


async def delete_athlete(state: Any, user: User, athlete_id: int, audit: RequestAudit) -> Deleted:
    """The athlete, every session and recording of theirs, their files and live streams."""
    return await _delete(state, _athlete, user, athlete_id, audit)


async def delete_session(state: Any, user: User, session_id: int, audit: RequestAudit) -> Deleted:
    """The session, its recordings, their files and its live stream."""
    return await _delete(state, _session, user, session_id, audit)


async def delete_recording(state: Any, user: User, recording_id: int, audit: RequestAudit) -> Deleted:
    """The recording, its files (inputs, results, references) and method results."""
    return await _delete(state, _recording, user, recording_id, audit)
