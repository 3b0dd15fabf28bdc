"""The log-in page against the real service (no mocked routes, unlike test_auth_pages.py), in
headless Chromium: a wrong password is told plainly and logs nobody in; the right one lands on
the dashboard with the user's name and a log-out button in the header; log-out ends the session."""

from __future__ import annotations

import uuid

import pytest

from .conftest import VIEWPORT

pytestmark = pytest.mark.browser


def _new_coach(server, club: str) -> tuple[str, str]:
    """A coach of a club of its own (the test's athlete is theirs only) -> (user name, password)."""
    from kneetrack.service.auth import accounts
    from kneetrack.service.db import session_scope
    from kneetrack.service.models import Athlete

    username, password = f"coach-{uuid.uuid4().hex[:8]}", f"pw {uuid.uuid4().hex}"
    with session_scope(server.app.state.sessionmaker) as db:
        user = accounts.create_user(db, accounts.club_named(db, club), username, password, "coach")
        db.flush()
        db.add(Athlete(club_id=user.club_id, name="Real Login Athlete"))
    return username, password


def test_log_in_through_the_real_server(server, browser):
    club = f"Login club {uuid.uuid4().hex[:6]}"
    username, password = _new_coach(server, club)
    context = browser.new_context(viewport=VIEWPORT)  # no cookie: a browser that has never logged in
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    try:
        page.goto(f"{server.url}/#/athletes")
        page.wait_for_selector("#login-form")  # the real 401 of /api/auth/me sent it to the log-in page
        assert page.locator("#user-menu").inner_text() == ""

        page.fill("#login-username", username)
        page.fill("#login-password", password + "-wrong")
        page.click("#login-submit")
        page.wait_for_selector("#login-error:has-text('Wrong user name or password.')")
        assert page.locator("#login-password").input_value() == ""  # cleared for the next try
        assert not [c for c in context.cookies() if c["name"] == "kneetrack_session"]
        assert page.locator("#user-menu").inner_text() == ""

        page.fill("#login-password", password)
        page.press("#login-password", "Enter")
        page.wait_for_url("**#/athletes")
        page.wait_for_selector(f"#user-name:has-text('{username}')")
        assert page.locator("#user-role").inner_text() == "Coach"
        assert page.locator("#user-club").inner_text() == club
        assert page.locator("#logout").is_visible()
        page.wait_for_selector("text=Real Login Athlete")  # the club's data, read with the new session
        (cookie,) = [c for c in context.cookies() if c["name"] == "kneetrack_session"]
        assert cookie["httpOnly"] and cookie["sameSite"] == "Strict"

        page.click("#logout")
        page.wait_for_url("**#/login")
        assert page.locator("#user-menu").inner_text() == ""
        assert page.request.get(f"{server.url}/api/auth/me").status == 401  # the server ended the session
        assert not errors, errors
    finally:
        context.close()
