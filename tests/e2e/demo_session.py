"""The demo session (``kneetrack demo``'s sample_sessions/athlete-01: still, AA, walking, jogging,
running, squats, jumps, each with its mocap truth) loaded into a test server, and a browser page
logged in as the demo coach who owns it."""

from __future__ import annotations

import secrets
from dataclasses import dataclass

from .conftest import REPO, log_in

DEMO_FOLDER = REPO / "sample_sessions" / "athlete-01"


@dataclass
class Demo:
    session_id: int
    athlete_id: int
    recording_ids: dict[str, int]  # motion -> recording id
    token: str  # the demo coach's session token


def load_demo(server) -> Demo:
    """Load the sample session (processed to the end) and log the demo coach in."""
    from kneetrack.service.auth import accounts
    from kneetrack.service.db import session_scope
    from kneetrack.service.demo import demo_coach, load_sample_session
    from kneetrack.service.models import Session

    session_id = load_sample_session(server.app, DEMO_FOLDER)
    assert session_id is not None, f"no sample session at {DEMO_FOLDER}"
    password = secrets.token_urlsafe(18)
    with session_scope(server.app.state.sessionmaker) as db:
        accounts.set_password(db, demo_coach(db), password)
        session = db.get(Session, session_id)
        athlete_id = session.athlete_id
        recordings = {r.motion: r.id for r in session.recordings}
    token = server._log_in(accounts_name(), password)
    return Demo(session_id, athlete_id, recordings, token)


def accounts_name() -> str:
    from kneetrack.service.demo import DEMO_COACH

    return DEMO_COACH


def demo_page(browser, server, demo: Demo, viewport: dict):
    """A page at ``viewport`` logged in as the demo coach (the caller closes its context)."""
    class _As:  # log_in reads .token and .url
        token, url = demo.token, server.url

    context = log_in(browser.new_context(viewport=viewport), _As)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(f"uncaught: {exc}"))
    page.js_errors = errors
    return context, page
