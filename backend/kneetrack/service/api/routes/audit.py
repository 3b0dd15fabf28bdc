"""``GET /api/audit``: the audit log of the reader's club (admins)."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any

from fastapi import APIRouter, Query
from pydantic import BaseModel

from kneetrack.service import audit
from kneetrack.service.api.deps import AdminUser, DbDep
from kneetrack.vocab import AuditAction

router = APIRouter(prefix="/audit", tags=["audit"])


class AuditEventPublic(BaseModel):
    id: int
    at: dt.datetime
    username: str  # "" for the system or an anonymous request
    action: AuditAction
    athlete_id: int | None
    target: str  # what was acted on, e.g. "recording 12"
    address: str  # the client's address
    detail: dict[str, Any]


@router.get("", response_model=list[AuditEventPublic])
def audit_log(user: AdminUser, db: DbDep,
              athlete_id: Annotated[int | None, Query(ge=1, le=2**63 - 1, description="Only this athlete's events")] = None,
              limit: Annotated[int, Query(ge=1, le=audit.MAX_PAGE)] = 100,
              before_id: Annotated[int | None, Query(ge=1, le=2**63 - 1, description="The next page: events older than this id")] = None):
    """Who viewed, uploaded, changed, exported or deleted which athlete's data, when, from where:
    newest first, ``limit`` at a time."""
    events = audit.list_events(db, user.club_id, athlete_id=athlete_id, limit=limit, before_id=before_id)
    return [audit.event_public(e) for e in events]
