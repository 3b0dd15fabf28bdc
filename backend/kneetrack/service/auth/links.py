"""Links printed at start-up: the first run's one-time set-up link (``kneetrack serve`` on a
database with no user) and a one-time log-in link (``kneetrack demo``)."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import asynccontextmanager

from fastapi import FastAPI
from starlette.concurrency import run_in_threadpool

from kneetrack.service.auth import accounts, tokens
from kneetrack.service.db import session_scope
from kneetrack.service.models import User
from kneetrack.vocab import TokenKind


def on_startup(app: FastAPI, message: Callable[[FastAPI], str | None]) -> FastAPI:
    """Print ``message(app)`` (run in a thread, after the app's own start-up) when it is not None."""
    inner = app.router.lifespan_context

    @asynccontextmanager
    async def lifespan(a: FastAPI):
        async with inner(a) as state:
            text = await run_in_threadpool(message, a)
            if text:
                print(text, flush=True)
            yield state

    app.router.lifespan_context = lifespan
    return app


def setup_link(app: FastAPI, base_url: str) -> str | None:
    """``BASE/#/setup?token=...`` when the database has no user yet (a new token each start), else None."""
    with session_scope(app.state.sessionmaker) as db:
        secret = accounts.setup_link_token(db, app.state.settings)
    return None if secret is None else f"{base_url}/#/setup?token={secret}"


def login_link_path(app: FastAPI, user_id: int) -> str:
    """``/api/auth/link?token=...``: logs the browser that opens it in as the user, once."""
    with session_scope(app.state.sessionmaker) as db:
        secret, _ = tokens.issue(db, app.state.settings, TokenKind.LOGIN_LINK, user=db.get(User, user_id),
                                 label="log-in link")
    return f"/api/auth/link?token={secret}"
