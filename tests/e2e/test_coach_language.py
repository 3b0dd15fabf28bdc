"""Coach language everywhere in the dashboard (issue 25), in Chromium against a real server: every
main page of the demo session and a few error cases are walked, and no visible text may carry a
command-line flag, a ``kneetrack`` command, a server path or a raw snake_case key (raw values stay
behind a closed "Details" toggle). Plus the frontend's mapping of quality keys and messages."""

from __future__ import annotations

import re

import pytest

from .conftest import api_call
from .demo_session import demo_page, load_demo

pytestmark = pytest.mark.browser

FORBIDDEN = {
    "a command-line flag": re.compile(r"(?<![\w-])--[a-z]"),
    "a kneetrack command": re.compile(r"\bkneetrack [a-z]"),
    "a server path": re.compile(r"/work/|/tmp/|\.venv"),
    # a file name the coach uploaded (walking_truth.csv) is theirs, not a key
    "a raw key": re.compile(r"\b[a-z]+_[a-z0-9_]+\b(?!\.[A-Za-z0-9]+\b)"),
    "an internal file name": re.compile(r"\b(?:\d{3}|[a-z]+)__\w"),
}
# the columns a coach's reference file may have: the dashboard names them on purpose (docs/formats.md)
ALLOWED_KEYS = {"knee_flexion_deg", "knee_angle_r", "knee_angle_l"}


def violations(text: str) -> list[str]:
    found = []
    for what, pattern in FORBIDDEN.items():
        for m in pattern.finditer(text):
            if what == "a raw key" and m.group(0) in ALLOWED_KEYS:
                continue
            line = next(ln for ln in text.splitlines() if m.group(0) in ln)
            found.append(f"{what} {m.group(0)!r} in: {line.strip()[:160]}")
    return found


def test_the_forbidden_patterns_catch_what_they_should():
    assert violations("run kneetrack evaluate --column NAME")  # both the command and the flag
    assert violations("pass --side right")
    assert violations("stored at /work/data/recordings/3/thigh__LFemur.csv")
    assert violations("hinge_fit_rms_deg_s 0.3")
    assert violations("axis sign: axis_sign_residual_m_s2")
    assert violations("thigh__LFemur_imu.txt could not be read")
    assert not violations("walking_truth.csv is attached as the reference")
    assert not violations("Name the column knee_flexion_deg. Mean ± SD 61.2 - 3.4 (−12.0 to 70.1°).")


def visible_text(page) -> str:
    """What the coach sees: the page, the breadcrumbs and any toast (closed <details> excluded)."""
    return page.evaluate("""() => ['breadcrumbs', 'app', 'toast'].map((id) => {
        const el = document.getElementById(id); return el && !el.hidden ? el.innerText : ''; }).join('\\n')""")


def settle(page):
    page.wait_for_function("() => { const a = document.getElementById('app'); return a && !a.hasAttribute('aria-busy') "
                           "&& !a.querySelector('.loading'); }", timeout=30_000)
    page.wait_for_load_state("networkidle")


@pytest.fixture(scope="module")
def demo(server):
    return load_demo(server)


def test_every_page_of_the_demo_session_speaks_the_coachs_language(server, browser, demo, tmp_path):
    context, page = demo_page(browser, server, demo, {"width": 1366, "height": 768})
    try:
        pages = ["#/athletes", f"#/athletes/{demo.athlete_id}", f"#/athletes/{demo.athlete_id}/progress",
                 f"#/sessions/{demo.session_id}", f"#/sessions/{demo.session_id}/live"]
        pages += [f"#/recordings/{rid}" for rid in demo.recording_ids.values()]
        walking = demo.recording_ids["walking"]
        pages += [f"#/compare?a={walking}&method=paper", "#/recordings/999999", "#/no-such-page"]
        seen: dict[str, list[str]] = {}
        for hash_ in pages:
            page.goto(f"{server.url}/{hash_}")
            settle(page)
            if hash_.startswith("#/recordings/") and hash_ != "#/recordings/999999":
                page.wait_for_selector("#cal-q-title")
                # the raw values are there, behind the toggle
                assert page.locator("section:has(#cal-q-title) details").count() >= 1
            bad = violations(visible_text(page))
            if bad:
                seen[hash_] = bad
        # error cases: a reference of the other kind, and a recording that fails
        rec_req = page.request
        bad_ref = tmp_path / "mocap.csv"
        bad_ref.write_text("frame,angle\n1,2\n")
        page.goto(f"{server.url}/#/recordings/{walking}")
        page.wait_for_selector("#angle-plot .main-svg", timeout=30_000)
        page.set_input_files("#reference-file", str(bad_ref))
        page.locator(".form-error:has-text('mocap.csv')").wait_for(timeout=15_000)
        if bad := violations(visible_text(page)):
            seen["a refused reference"] = bad
        garbage = b"time,a,b,c\n0,1,2,3\n0.01,1,2,3\n"
        resp = api_call(rec_req, "POST", f"{server.url}/api/sessions/{demo.session_id}/recordings",
                        multipart={"file": {"name": "walking_broken.csv", "mimeType": "text/csv", "buffer": garbage},
                                   "role": "trial", "motion": "walking"})
        if resp.ok:
            rid = resp.json()["id"]
            page.goto(f"{server.url}/#/recordings/{rid}")
            page.wait_for_selector(".error-card", timeout=60_000)
            if bad := violations(visible_text(page)):
                seen["a failed recording"] = bad
            page.goto(f"{server.url}/#/sessions/{demo.session_id}")
            page.wait_for_selector(f'tr[data-recording-id="{rid}"][data-status="failed"]', timeout=30_000)
            if bad := violations(visible_text(page)):
                seen["the session with a failed recording"] = bad
            api_call(rec_req, "DELETE", f"{server.url}/api/recordings/{rid}")
        assert not seen, "\n".join(f"{k}:\n  " + "\n  ".join(v) for k, v in seen.items())
        assert not page.js_errors, page.js_errors
    finally:
        context.close()
