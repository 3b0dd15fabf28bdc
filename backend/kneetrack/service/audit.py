"""The audit log: who viewed, uploaded, changed, exported or deleted which athlete's data, when,
from where (``models.AuditEvent``). An event keeps names and ids, never the data: a deleted
athlete's events stay, and say that the deletion happened.

Routes record through :class:`RequestAudit` (the dependency ``AuditDep``): it takes the user the
auth dependency put on ``request.state.user`` and the client's address. Repeated views of the same
thing by the same user within :data:`VIEW_COALESCE_S` are one event (the dashboard polls).
"""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any

from fastapi import Depends, Request
from sqlalchemy import select
from sqlalchemy.orm import Session as DbSession
from starlette.concurrency import run_in_threadpool

from kneetrack.service.db import session_scope
from kneetrack.service.models import Athlete, AuditEvent, Recording, Session, User, utcnow
from kneetrack.vocab import AuditAction

VIEW_COALESCE_S = 60.0
MAX_PAGE = 500


def record(db: DbSession, user: User | None, action: AuditAction | str, *, athlete_id: int | None = None,
           target: str = "", address: str = "", detail: dict[str, Any] | None = None) -> AuditEvent | None:
    """Add an event to ``db`` (committed with the caller's transaction). ``user`` None: anonymous
    or the system; the event then belongs to the athlete's club, if there is an athlete.
    Returns None when a view repeats one recorded less than VIEW_COALESCE_S ago."""
    action = AuditAction(action)
    username = user.username if user is not None else ""
    if action == AuditAction.VIEW and _recent_view(db, username, target):
        return None
    club_id = user.club_id if user is not None else None
    if club_id is None and athlete_id is not None:
        club_id = db.scalar(select(Athlete.club_id).where(Athlete.id == athlete_id))
    event = AuditEvent(club_id=club_id, user_id=user.id if user is not None else None, username=username,
                       action=action, athlete_id=athlete_id, target=target[:200], address=(address or "")[:100],
                       detail=dict(detail or {}))
    db.add(event)
    db.flush()
    return event


def _recent_view(db: DbSession, username: str, target: str) -> bool:
    since = utcnow() - dt.timedelta(seconds=VIEW_COALESCE_S)
    return db.scalar(select(AuditEvent.id).where(
        AuditEvent.action == AuditAction.VIEW, AuditEvent.username == username, AuditEvent.target == target,
        AuditEvent.at >= since).limit(1)) is not None


def list_events(db: DbSession, club_id: int | None, *, athlete_id: int | None = None, limit: int = 100,
                before_id: int | None = None) -> list[AuditEvent]:
    """A club's events, newest first; the next page: ``before_id`` = the last id of this one.
    ``club_id`` None reads every club's (only while the service has no accounts)."""
    stmt = select(AuditEvent).order_by(AuditEvent.id.desc()).limit(max(1, min(int(limit), MAX_PAGE)))
    if club_id is not None:
        stmt = stmt.where(AuditEvent.club_id == club_id)
    if athlete_id is not None:
        stmt = stmt.where(AuditEvent.athlete_id == athlete_id)
    if before_id is not None:
        stmt = stmt.where(AuditEvent.id < before_id)
    return list(db.scalars(stmt))


def event_public(e: AuditEvent) -> dict[str, Any]:
    at = e.at if e.at.tzinfo else e.at.replace(tzinfo=dt.timezone.utc)  # SQLite returns naive UTC
    return {"id": e.id, "at": at, "username": e.username, "action": e.action, "athlete_id": e.athlete_id,
            "target": e.target, "address": e.address, "detail": e.detail or {}}


class RequestAudit:
    """Records the events of one request: its user (``request.state.user``, set by the auth
    dependency; read when an event is recorded) and the client's address."""

    def __init__(self, request: Request):
        self.request = request

    @property
    def user(self) -> User | None:
        return getattr(self.request.state, "user", None)

    @property
    def address(self) -> str:
        return self.request.client.host if self.request.client else ""

    def __call__(self, db: DbSession, action: AuditAction, *, athlete_id: int | None = None, target: str = "",
                 detail: dict[str, Any] | None = None) -> AuditEvent | None:
        """Record in the route's own database session (committed with what the route does)."""
        return record(db, self.user, action, athlete_id=athlete_id, target=target, address=self.address,
                      detail=detail)

    async def in_thread(self, action: AuditAction, *, session_id: int | None = None,
                        recording_id: int | None = None, target: str = "",
                        detail: dict[str, Any] | None = None) -> None:
        """Record from an async route, in a worker thread with a database session of its own (the
        athlete: the one of the session ``session_id`` or of the recording ``recording_id``).
        Nothing is recorded by an app without a database (the standalone live app of tests)."""
        if getattr(self.request.app.state, "sessionmaker", None) is None:
            return
        user, address = self.user, self.address

        def run() -> None:
            with session_scope(self.request.app.state.sessionmaker) as db:
                stmt = select(Session.athlete_id)
                if recording_id is not None:
                    stmt = stmt.join(Recording, Recording.session_id == Session.id).where(
                        Recording.id == recording_id)
                else:
                    stmt = stmt.where(Session.id == session_id)
                record(db, user, action, athlete_id=db.scalar(stmt), target=target, address=address,
                       detail=detail)

        await run_in_threadpool(run)


AuditDep = Annotated[RequestAudit, Depends(RequestAudit)]
