"""Comparing methods in Chromium without uploading twice: the recording page links to the same
recording by the other method; the compare page waits (the server answers 202 while its job
computes that angle) and then plots both on one time base with the reference."""

from __future__ import annotations

import time

import pytest

from .conftest import api_call

pytestmark = pytest.mark.browser


def _upload(req, url, session_id, path, role, motion):
    resp = api_call(req, "POST", f"{url}/api/sessions/{session_id}/recordings",
                    multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()},
                               "role": role, "motion": motion})
    assert resp.status == 202, resp.text()
    return resp.json()["id"]


def _wait_done(req, url, rid, timeout_s=90):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rec = api_call(req, "GET", f"{url}/api/recordings/{rid}").json()
        if rec["status"] in ("done", "failed"):
            return rec
        time.sleep(0.3)
    raise AssertionError(f"recording {rid} not processed in {timeout_s} s")


def test_compare_a_recording_with_the_other_method(server, page, sample_dir):
    req = page.request
    athlete = api_call(req, "POST", f"{server.url}/api/athletes", data={"name": "Mo Methods", "side": "right"}).json()
    session = api_call(req, "POST", f"{server.url}/api/sessions",
                       data={"athlete_id": athlete["id"], "date": "2026-12-01", "side": "right"}).json()
    for role in ("still", "aa"):
        assert _wait_done(req, server.url, _upload(req, server.url, session["id"], sample_dir / f"{role}.csv",
                                                   role, role))["status"] == "done"
    rid = _upload(req, server.url, session["id"], sample_dir / "walking.csv", "trial", "walking")
    assert _wait_done(req, server.url, rid)["status"] == "done"
    labels = {m["name"]: m["label"] for m in api_call(req, "GET", f"{server.url}/api/methods").json()}

    answers = []  # the page's requests for the paper angle: 202 while computed, then 200
    page.on("response", lambda r: answers.append(r.status) if "method=paper" in r.url else None)
    page.goto(f"{server.url}/#/recordings/{rid}")
    page.click("#compare-method-paper")
    page.wait_for_url("**#/compare?*method=paper*")
    page.wait_for_selector("#compare-plot .main-svg", timeout=60_000)
    names = page.evaluate("document.getElementById('compare-plot').data.map(d => d.name)")
    assert names[:2] == [labels["fusion"], labels["paper"]]
    assert answers[0] == 202 and answers[-1] == 200 and set(answers) == {200, 202}, answers
    paper = api_call(req, "GET", f"{server.url}/api/recordings/{rid}/knee-angle?max_points=6000&method=paper")
    assert paper.status == 200 and paper.json()["method"] == "paper"
    plotted = page.evaluate("document.getElementById('compare-plot').data[1].y")
    assert plotted == pytest.approx([v if v is not None else float("nan") for v in paper.json()["knee_flexion_deg"]],
                                    nan_ok=True)
    assert not page.js_errors, page.js_errors
