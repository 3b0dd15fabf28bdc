"""Browser-test fixtures: a real kneetrack server on a free loopback port (tmp
data dir, SQLite) and headless Debian Chromium driven by Playwright.

Everything skips with a clear reason when Chromium, Playwright or the service
is absent on this machine."""

from __future__ import annotations

import os
import shutil
import socket
import threading
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCREENSHOTS = REPO / "docs" / "screenshots"
VIEWPORT = {"width": 1366, "height": 768}
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
SAMPLE_NAMES = ("still", "aa", "walking")


def chromium_path() -> str | None:
    for cand in ("/usr/bin/chromium", shutil.which("chromium"), shutil.which("chromium-browser")):
        if cand and Path(cand).exists():
            return cand
    return None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# package scope: the browser and the server end with tests/e2e, not with the whole run
@pytest.fixture(scope="package")
def browser():
    exe = chromium_path()
    if exe is None:
        pytest.skip("Debian's chromium is not installed (apt-get install chromium); .ci/run installs it")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright for Python is not installed")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        yield b
        b.close()


class LiveServer:
    """uvicorn serving ``create_app(settings)`` in a thread."""

    def __init__(self, data_dir: Path):
        app_mod = pytest.importorskip("kneetrack.service.app", reason="the kneetrack service is not in this checkout")
        settings_mod = pytest.importorskip("kneetrack.service.settings")
        import uvicorn

        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        settings = settings_mod.Settings(data_dir=data_dir)  # default settings (workers=1), as `kneetrack serve`
        self.app = app_mod.create_app(settings)
        config = uvicorn.Config(self.app, host="127.0.0.1", port=self.port, log_level="warning")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def start(self) -> LiveServer:
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the kneetrack server did not start within 30 s")
            time.sleep(0.05)
        self.token = self._log_in()
        return self

    def _log_in(self, username: str = "e2e-coach", password: str = "e2e coach password") -> str:
        """A coach of the server's club, logged in through POST /api/auth/login: the session token."""
        import json
        import urllib.request

        from kneetrack.service.auth import accounts
        from kneetrack.service.db import session_scope

        with session_scope(self.app.state.sessionmaker) as db:
            if accounts.find_user(db, username) is None:
                accounts.create_user(db, accounts.club_named(db, "E2E club"), username, password, "coach")
        req = urllib.request.Request(f"{self.url}/api/auth/login", method="POST",
                                     data=json.dumps({"username": username, "password": password}).encode(),
                                     headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=10) as r:
            return json.loads(r.read())["access_token"]

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=15)


@pytest.fixture(scope="package")
def server(tmp_path_factory):
    srv = LiveServer(tmp_path_factory.mktemp("kneetrack-data")).start()
    yield srv
    srv.stop()


def _complete(d: Path) -> bool:
    return all((d / f"{n}.csv").is_file() for n in SAMPLE_NAMES)


@pytest.fixture(scope="package")
def sample_dir(tmp_path_factory) -> Path:
    """still/aa/walking (+ walking_truth.csv) native CSVs: the repo's sample session,
    else simulated now with kneetrack.simulate."""
    for cand in (os.environ.get("KNEETRACK_E2E_SAMPLES"), REPO / "sample_sessions" / "athlete-01"):
        if cand and _complete(Path(cand)):
            return Path(cand)
    sim = pytest.importorskip("kneetrack.simulate", reason="neither sample_sessions/athlete-01 nor kneetrack.simulate exists")
    if not hasattr(sim, "simulate_trial"):
        pytest.skip("kneetrack.simulate.simulate_trial is not available yet")
    from kneetrack.io.native_csv import write_angle_csv, write_native_csv

    out = tmp_path_factory.mktemp("samples")
    athlete = sim.random_athlete(1, side="right") if hasattr(sim, "random_athlete") else None
    for motion, dur in (("still", 12.0), ("aa", 22.0), ("walking", 25.0)):
        trial = sim.simulate_trial(motion, dur, sampling_rate_hz=200.0, athlete=athlete, seed=3)
        write_native_csv(trial.recording, out / f"{motion}.csv")
        if motion == "walking":
            write_angle_csv(trial.recording.t_s, trial.knee_flexion_deg, out / "walking_truth.csv")
    return out


def log_in(context, server: LiveServer):
    """The browser context, logged in as the server's coach (the session cookie an API log-in sets)."""
    context.add_cookies([{"name": "kneetrack_session", "value": server.token, "url": server.url,
                          "httpOnly": True, "sameSite": "Strict"}])
    return context


class PageErrors(list):
    """JavaScript errors seen by a page (uncaught exceptions and console.error)."""


@pytest.fixture
def page(browser, server):
    context = log_in(browser.new_context(viewport=VIEWPORT, accept_downloads=True), server)
    pg = context.new_page()
    errors = PageErrors()
    pg.on("pageerror", lambda exc: errors.append(f"uncaught: {exc}"))
    # HTTP errors the test provokes on purpose are logged by Chromium as "Failed to load
    # resource"; those are not script errors.
    pg.on("console", lambda msg: errors.append(f"console.error: {msg.text}")
          if msg.type == "error" and not msg.text.startswith("Failed to load resource") else None)
    pg.js_errors = errors
    yield pg
    context.close()


def module_runner(page):
    """``run(module, body, arg)``: ``body`` run in ``page`` with ``m`` the frontend module ``/js/<module>``
    (how the tests call the frontend's pure functions)."""
    def run(module: str, body: str, arg=None):
        return page.evaluate(f"async (arg) => {{ const m = await import('/js/{module}'); {body} }}", arg)
    return run


@pytest.fixture(scope="module")
def js(server, browser):
    """A logged-in dashboard page for the frontend's pure functions: ``js(module, body, arg)``
    (:func:`module_runner`); a page error on it fails the module's tests."""
    context = log_in(browser.new_context(), server)
    page = context.new_page()
    errors = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(f"{server.url}/#/athletes")
    page.wait_for_selector("h1")
    yield module_runner(page)
    context.close()
    assert not errors, errors


def screenshot(page, name: str, full_page: bool = False) -> Path:
    """Save docs/screenshots/<name>.png (the README shows them)."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    path = SCREENSHOTS / f"{name}.png"
    page.evaluate("() => { window.scrollTo(0, 0); const t = document.getElementById('toast'); if (t) t.hidden = true; }")
    page.wait_for_timeout(150)
    page.screenshot(path=str(path), full_page=full_page)
    return path


def api_call(request_context, method: str, url: str, **kwargs):
    """An API call from a test; a 404 right after creating the parent is retried a few
    times: the service commits after sending its 201 (FastAPI runs a yield dependency's
    exit after the response), so an immediate follow-up may not see the new row yet."""
    for attempt in range(6):
        resp = request_context.fetch(url, method=method, **kwargs)
        if resp.status != 404:
            return resp
        time.sleep(0.2 * (attempt + 1))
    return resp
