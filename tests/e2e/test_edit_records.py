"""A coach corrects records from the dashboard (Chromium against a real server): the athlete's
name and notes, the session's date and leg (which processes its recordings again), a recording's
motion label and notes (which analyses it again). Only changed fields are sent."""

from __future__ import annotations

import pytest

from .conftest import api_call

pytestmark = pytest.mark.browser


def _post(page, url, body):
    resp = api_call(page.request, "POST", url, data=body)
    assert resp.ok, resp.text()
    return resp.json()


def _upload(page, server, sid, path, role, motion=""):
    resp = page.request.post(f"{server.url}/api/sessions/{sid}/recordings",
                             multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()},
                                        "role": role, "motion": motion})
    assert resp.ok, resp.text()
    return resp.json()["id"]


def test_coach_edits_athlete_session_and_recording(server, page, sample_dir):
    a = _post(page, f"{server.url}/api/athletes", {"name": "Edit Me", "side": "right"})
    s = _post(page, f"{server.url}/api/sessions", {"athlete_id": a["id"], "date": "2026-05-01", "side": "right"})
    rid = _upload(page, server, s["id"], sample_dir / "walking.csv", "trial", "squats")
    sent = []
    page.on("request", lambda r: sent.append((r.method, r.url, r.post_data)) if r.method == "PATCH" else None)

    page.goto(f"{server.url}/#/athletes/{a['id']}")
    page.click("#edit-athlete")
    page.fill("#edit-name", "Edith Runner")
    page.fill("#edit-notes", "ACL right, week 14")
    page.click("#edit-save")
    page.wait_for_selector("h1:has-text('Edith Runner')")
    assert "ACL right, week 14" in page.locator(".lede").first.inner_text()
    assert sent[-1][2] and "side" not in sent[-1][2]  # only the changed fields

    page.goto(f"{server.url}/#/sessions/{s['id']}")
    page.click("#edit-session")
    assert page.locator("#edit-notice").is_hidden()
    page.select_option("#edit-side", "left")
    assert "processes every recording again" in page.locator("#edit-notice").inner_text()
    page.fill("#edit-date", "2026-05-02")
    page.click("#edit-save")
    page.wait_for_selector(".lede:has-text('Left leg')")
    page.wait_for_selector("h1:has-text('2')")
    body = api_call(page.request, "GET", f"{server.url}/api/sessions/{s['id']}").json()
    assert (body["side"], body["date"]) == ("left", "2026-05-02")

    page.wait_for_function("id => fetch(`/api/recordings/${id}`).then(r => r.json()).then(b => b.status === 'done')",
                           arg=rid, timeout=60_000)
    page.goto(f"{server.url}/#/recordings/{rid}")
    page.click("#edit-recording")
    page.fill("#edit-motion", "walking")
    page.fill("#edit-notes", "8 km/h")
    assert "analyses this recording again" in page.locator("#edit-notice").inner_text()
    page.click("#edit-save")
    page.wait_for_selector("h1:has-text('Walking')", timeout=60_000)
    page.wait_for_selector("#recording-notes:has-text('8 km/h')", timeout=60_000)
    strides = api_call(page.request, "GET", f"{server.url}/api/recordings/{rid}/strides").json()
    assert strides["kind"] == "gait"
    assert not page.js_errors, page.js_errors


def test_an_unchanged_edit_sends_nothing_and_cancel_keeps_everything(server, page):
    a = _post(page, f"{server.url}/api/athletes", {"name": "Keep Me", "notes": "as is"})
    sent = []
    page.on("request", lambda r: sent.append(r.url) if r.method == "PATCH" else None)
    page.goto(f"{server.url}/#/athletes/{a['id']}")
    page.click("#edit-athlete")
    page.click("#edit-save")
    page.wait_for_selector("#edit-dialog", state="detached")
    page.click("#edit-athlete")
    page.fill("#edit-name", "")
    page.click("#edit-save")
    assert "needs a name" in page.locator("#edit-dialog .form-error").inner_text()
    page.click("#edit-cancel")
    assert sent == []
    assert api_call(page.request, "GET", f"{server.url}/api/athletes/{a['id']}").json()["name"] == "Keep Me"
