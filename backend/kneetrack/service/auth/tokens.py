"""Tokens: random secrets (``secrets.token_urlsafe(32)``) of which only the SHA-256 is stored.

A token has a kind (:class:`TokenKind`), an expiry and can be revoked; using it records
``last_used_at``. Log-in sessions belong to a user, gateway tokens to one live session.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import secrets

from sqlalchemy import select, update
from sqlalchemy.orm import Session as DbSession

from kneetrack.service.models import Token, User, utcnow
from kneetrack.service.settings import Settings
from kneetrack.vocab import TokenKind

_TOUCH_EVERY = dt.timedelta(minutes=1)


def digest(secret: str) -> str:
    return hashlib.sha256(secret.encode("utf-8", "surrogatepass")).hexdigest()


def utc(value: dt.datetime | None) -> dt.datetime | None:
    """SQLite returns naive datetimes; they are UTC."""
    return value if value is None or value.tzinfo else value.replace(tzinfo=dt.timezone.utc)


def lifetime(settings: Settings, kind: TokenKind) -> dt.timedelta:
    if kind == TokenKind.SESSION:
        return dt.timedelta(hours=settings.session_hours)
    if kind == TokenKind.GATEWAY:
        return dt.timedelta(days=settings.gateway_token_days)
    return dt.timedelta(minutes=settings.link_minutes)


def issue(db: DbSession, settings: Settings, kind: TokenKind, *, user: User | None = None,
          session_id: int | None = None, label: str = "", address: str = "") -> tuple[str, Token]:
    """A new token: (the secret, shown once, and its row)."""
    secret = secrets.token_urlsafe(32)
    row = Token(kind=kind, token_sha256=digest(secret), user_id=user.id if user else None, session_id=session_id,
                label=label[:200], expires_at=utcnow() + lifetime(settings, kind), address=address[:100])
    db.add(row)
    db.flush()
    return secret, row


def find(db: DbSession, secret: str | None, kind: TokenKind, *, touch: bool = True) -> Token | None:
    """The valid (known, not expired, not revoked) token of ``kind`` for ``secret``, or None."""
    if not secret or len(secret) > 200:
        return None
    row = db.scalar(select(Token).where(Token.token_sha256 == digest(secret), Token.kind == kind))
    if row is None or why_invalid(row) is not None:
        return None
    now = utcnow()
    if touch and (row.last_used_at is None or now - utc(row.last_used_at) > _TOUCH_EVERY):
        row.last_used_at = now  # at most once a minute: a read stays a read
    return row


def why_invalid(row: Token | None) -> str | None:
    """None while the token is valid, else "revoked", "expired" or "unknown" (no such row)."""
    if row is None:
        return "unknown"
    if row.revoked_at is not None:
        return "revoked"
    if row.expires_at is not None and utc(row.expires_at) <= utcnow():
        return "expired"
    return None


def revoke(db: DbSession, row: Token) -> None:
    if row.revoked_at is None:
        row.revoked_at = utcnow()
    db.flush()


def consume(db: DbSession, secret: str | None, kind: TokenKind) -> Token | None:
    """A one-time token (set-up, log-in link): the valid row, revoked as it is used."""
    row = find(db, secret, kind)
    if row is not None:
        revoke(db, row)
    return row


def revoke_sessions(db: DbSession, user_id: int, *, keep: Token | None = None) -> int:
    """End every log-in session of the user (but ``keep``); the number ended."""
    stmt = (update(Token).where(Token.user_id == user_id, Token.kind == TokenKind.SESSION,
                                Token.revoked_at.is_(None)).values(revoked_at=utcnow()))
    if keep is not None:
        stmt = stmt.where(Token.id != keep.id)
    return db.execute(stmt, execution_options={"synchronize_session": False}).rowcount or 0
