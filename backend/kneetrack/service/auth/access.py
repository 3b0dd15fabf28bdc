"""Who is asking: the credentials of a request or WebSocket, and the one check each door calls.

- HTTP: :func:`current_user` is the dependency of every protected router (``service/app.py``):
  the cookie ``kneetrack_session`` or ``Authorization: Bearer <token>``, else 401; an athlete
  may only read (GET), except for their own log-out and password. It sets ``request.state.user``.
- WebSockets: :func:`admit_socket` is called by both live sockets before they accept: the cookie,
  ``?token=`` or ``Authorization``; the ingest socket also takes that session's gateway token.
  Without valid credentials the handshake is answered HTTP 401 (close code 4401 where the
  server cannot answer HTTP); a session the user may not see is answered like a missing one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fastapi import WebSocket
from fastapi.responses import JSONResponse
from sqlalchemy.orm import Session as DbSession
from starlette.concurrency import run_in_threadpool
from starlette.requests import HTTPConnection

from kneetrack.service.auth import tokens
from kneetrack.service.db import session_scope
from kneetrack.service.errors import ServiceError
from kneetrack.service.models import Athlete, Session, Token, User
from kneetrack.vocab import TokenKind, UserRole

COOKIE = "kneetrack_session"
CLOSE_UNAUTHORIZED = 4401
CLOSE_FORBIDDEN = 4403
_READS = frozenset({"GET", "HEAD", "OPTIONS"})
# what an athlete may send besides reads: their own log-out and password change
_ATHLETE_WRITES = frozenset({"/api/auth/logout", "/api/auth/password"})


class Unauthorized(ServiceError):
    status_code = 401

    def __init__(self, message: str = "Log in first: send the session cookie or 'Authorization: Bearer <token>'."):
        super().__init__(message)


class Forbidden(ServiceError):
    status_code = 403


def presented_secret(conn: HTTPConnection, *, query: bool = False) -> str | None:
    """The token the client sent: ``Authorization: Bearer``, the cookie, or (sockets) ``?token=``."""
    header = conn.headers.get("authorization", "")
    scheme, _, value = header.partition(" ")
    if scheme.lower() == "bearer" and value.strip():
        return value.strip()
    if query and conn.query_params.get("token"):
        return conn.query_params["token"]
    return conn.cookies.get(COOKIE) or None


def session_user(db: DbSession, secret: str | None) -> tuple[User, tokens.Token] | None:
    """The user of a valid log-in session token, with the token row."""
    row = tokens.find(db, secret, TokenKind.SESSION)
    if row is None or row.user_id is None:
        return None
    user = db.get(User, row.user_id)
    return (user, row) if user is not None else None


def may_write(user: User) -> bool:
    return user.role in (UserRole.COACH, UserRole.ADMIN)


def current_user(conn: HTTPConnection) -> User:
    """The dependency of every protected route: the logged-in user (``conn.state.user``), else 401."""
    with session_scope(conn.app.state.sessionmaker) as db:
        found = session_user(db, presented_secret(conn))
        if found is None:
            raise Unauthorized()
        user, row = found
        db.expunge(user)
        conn.state.user, conn.state.token_id = user, row.id
    method = conn.scope.get("method", "GET")
    if not may_write(user) and method not in _READS and conn.url.path not in _ATHLETE_WRITES:
        raise Forbidden("An athlete's account can only read; ask your coach to make changes.")
    return user


def require_role(user: User, *roles: UserRole) -> User:
    if user.role not in roles:
        raise Forbidden(f"This needs a {' or '.join(str(r) for r in roles)} account.")
    return user


def athlete_visible(user: User, athlete: Athlete) -> bool:
    """The athlete is in the user's club (and is the user, for an athlete's account)."""
    if athlete.club_id != user.club_id:
        return False
    return user.role != UserRole.ATHLETE or athlete.id == user.athlete_id


def session_visible(db: DbSession, user: User, session_id: int) -> bool:
    s = db.get(Session, session_id)
    return s is not None and athlete_visible(user, s.athlete)


async def request_sees_session(request: HTTPConnection, session_id: int) -> bool:
    """For the live REST routes: the logged-in user may see the session (its club, its athlete).
    The standalone live app (no accounts, ``open_sockets``) sees every session."""
    state = request.app.state
    if getattr(state, "open_sockets", False):
        return True
    user = request.state.user

    def check() -> bool:
        with session_scope(state.sessionmaker) as db:
            return session_visible(db, user, session_id)

    return await run_in_threadpool(check)


@dataclass(frozen=True)
class SocketVerdict:
    allowed: bool
    user: User | None = None
    visible: bool = True  # False: the session is another club's (answer as for a missing session)
    token_id: int | None = None  # the token that let it in (checked again while the socket is open)
    token_kind: TokenKind | None = None


def _socket_verdict(db: DbSession, ws: WebSocket, session_id: int, ingest: bool) -> SocketVerdict:
    secret = presented_secret(ws, query=True)
    found = session_user(db, secret)
    if found is not None:
        user = found[0]
        db.expunge(user)
        if ingest and not may_write(user):
            return SocketVerdict(False, user)
        return SocketVerdict(True, user, session_visible(db, user, session_id), found[1].id, TokenKind.SESSION)
    if ingest:
        gateway = tokens.find(db, secret, TokenKind.GATEWAY)
        if gateway is not None and gateway.session_id == session_id:
            return SocketVerdict(True, token_id=gateway.id, token_kind=TokenKind.GATEWAY)
    return SocketVerdict(False)


async def admit_socket(ws: WebSocket, session_id: int, *, ingest: bool) -> SocketVerdict:
    """Check a live socket's credentials before it is accepted; refuses it (and says so) when not
    allowed. The standalone live app (``live/app.py``, no accounts) sets ``open_sockets``."""
    state = ws.app.state
    if getattr(state, "open_sockets", False):
        return SocketVerdict(True)

    def check() -> SocketVerdict:
        with session_scope(state.sessionmaker) as db:
            return _socket_verdict(db, ws, session_id, ingest)

    verdict = await run_in_threadpool(check)
    if verdict.allowed:
        ws.state.user = verdict.user
        return verdict
    status, code, detail = ((403, CLOSE_FORBIDDEN, "An athlete's account cannot stream into a session.")
                            if verdict.user is not None else
                            (401, CLOSE_UNAUTHORIZED, "Log in first: send the session cookie or ?token=."))
    if "websocket.http.response" in ws.scope.get("extensions", {}):
        await ws.send_denial_response(JSONResponse({"detail": detail}, status_code=status))
    else:
        await ws.close(code=code, reason=detail)
    return verdict


SOCKET_RECHECK_S = 5.0  # an open socket's token is looked up again this often (one primary-key read)
_GATEWAY_TOKEN_GONE = {"revoked": "was revoked", "expired": "has expired", "unknown": "no longer exists"}


def token_problem(db: DbSession, token_id: int, kind: TokenKind) -> str | None:
    """None while the token is still valid; else what happened, in the user's words."""
    why = tokens.why_invalid(db.get(Token, token_id))
    if why is None:
        return None
    if kind == TokenKind.GATEWAY:
        return (f"this gateway token {_GATEWAY_TOKEN_GONE[why]}; ask the coach for a new one "
                "(the live page makes a new token and QR code)")
    return "your log-in has ended (logged out, expired or the account was removed); log in again"


@dataclass(frozen=True)
class SocketRecheck:
    """Checks an open socket's token again every ``interval_s`` (off the event loop): the database
    is the authority, so this holds whichever server process revoked it."""

    sessionmaker: Any
    token_id: int
    kind: TokenKind
    interval_s: float

    async def problem(self) -> str | None:
        """None while the token is valid, else why the socket must close."""
        def check() -> str | None:
            with session_scope(self.sessionmaker) as db:
                return token_problem(db, self.token_id, self.kind)

        return await run_in_threadpool(check)


def socket_recheck(ws: WebSocket, verdict: SocketVerdict) -> SocketRecheck | None:
    """How an admitted socket's token is checked again (None: nothing to check, e.g. open sockets)."""
    if verdict.token_id is None or verdict.token_kind is None:
        return None
    return SocketRecheck(ws.app.state.sessionmaker, verdict.token_id, verdict.token_kind, SOCKET_RECHECK_S)
