"""The audit log: who did what with which athlete's data (placeholder until the `rights`
helper's module is merged; same signature)."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session as DbSession

from kneetrack.service.models import AuditEvent, User
from kneetrack.vocab import AuditAction


def record(db: DbSession, user: User | None, action: AuditAction, *, athlete_id: int | None = None,
           target: str = "", address: str = "", detail: dict[str, Any] | None = None) -> AuditEvent:
    event = AuditEvent(club_id=user.club_id if user else None, user_id=user.id if user else None,
                       username=user.username if user else "", action=AuditAction(action), athlete_id=athlete_id,
                       target=target[:200], address=address[:100], detail=detail or {})
    db.add(event)
    db.flush()
    return event
