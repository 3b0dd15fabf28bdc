"""The judged run of issue 25, end to end in Chromium against a real server, as a coach: a simulated
continuous treadmill session (still, AA, walking, jogging, running, squats, with pauses) streamed
live by the gateway client (kneetrack's own ``Gateway``, several times real time); the sensors go
quiet mid-stream (connection open), which the page shows within 2 s and recovers from by itself; a
reload keeps the plot; the coach stops, reviews the stored recording — its bouts found and
labelled as the simulator's truth — and finds its running on the Progress page as running."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest

from .conftest import api_call, screenshot
from .test_coach_language import violations, visible_text

# the cards whose right edge passes the window's or their live area's (a column too narrow for its content)
OVERFLOWING = ("() => { const w = document.documentElement.clientWidth; const out = [];"
               " for (const area of document.querySelectorAll('.live-area')) {"
               "  const edge = Math.min(w, area.getBoundingClientRect().right);"
               "  for (const e of area.querySelectorAll('.card')) {"
               "   const r = e.getBoundingClientRect().right;"
               "   if (r > edge + 0.5) out.push((e.id || e.className) + ' ' + Math.round(r) + ' > ' + Math.round(edge)); } }"
               " return out; }")

pytestmark = pytest.mark.browser

RATE = 6.0  # the stream's speed: six times real time (about 20 s of wall time for the session)
PARTS = (("walking", 20.0), ("jogging", 16.0), ("running", 16.0), ("squats", 18.0))
PAUSES_S = (3.0, 2.5, 4.0, 5.0)
PAUSE_AT_S = 62.0  # stream time of the dropout (inside the jogging bout)
PAUSE_WALL_S = 4.0  # how long the sensors say nothing (wall time)
LOUD_WITHIN_S = 2.0 + 0.3  # the 2 s, and the browser's polling of this test


@pytest.fixture(scope="module")
def treadmill():
    from kneetrack.simulate.treadmill import simulate_treadmill_session

    return simulate_treadmill_session(seed=4, parts=PARTS, pauses_s=PAUSES_S, sampling_rate_hz=100.0)


def _gateway(rec, url: str, token: str, go: threading.Event):
    """The gateway client streaming ``rec`` at RATE; it waits for ``go`` once connected (the coach
    presses Go live), and sends nothing for PAUSE_WALL_S at PAUSE_AT_S (a sensor that stops)."""
    from kneetrack.service.live.gateway import Gateway

    class QuietSensors(Gateway):
        paused_at_wall = resumed_at_wall = None

        async def _pace(self, i: int) -> None:
            t_stream = float(self.packets[i][0][0] - self.packets[0][0][0])
            if self.paused_at_wall is None and self._t0_wall is not None and t_stream >= PAUSE_AT_S:
                self.paused_at_wall = time.time()
                await asyncio.sleep(PAUSE_WALL_S)
                self._t0_wall += PAUSE_WALL_S  # then on at the same pace, nothing lost
                self.resumed_at_wall = time.time()
            await super()._pace(i)

    async def wait_for_coach():
        await asyncio.get_running_loop().run_in_executor(None, go.wait, 60)

    return QuietSensors(rec, url, rate=RATE, token=token, once_connected=wait_for_coach)


def _calibrate_from_the_sessions_start(page, server, sid: int, trial, tmp_path):
    """The still and AA parts of the streamed session uploaded as the session's calibration (the
    same sensors on the same athlete, as a coach who recorded them first would have)."""
    from kneetrack.io.native_csv import write_native_csv

    seg = {label: (t0, t1) for label, t0, t1 in trial.segments if label in ("still", "aa")}
    for role, (t0, t1) in seg.items():
        path = tmp_path / f"{role}.csv"
        write_native_csv(trial.recording.slice_time(t0 + 0.3, t1 - 0.3), path)
        r = page.request.post(f"{server.url}/api/sessions/{sid}/recordings",
                              multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()},
                                         "role": role})
        assert r.ok, r.text()
    deadline = time.monotonic() + 120
    while api_call(page.request, "GET", f"{server.url}/api/sessions/{sid}").json()["calibration"] is None:
        assert time.monotonic() < deadline, "the session's calibration was not accepted"
        time.sleep(0.3)


def _state(page) -> str:
    return page.locator("#live-status").get_attribute("data-state")


def test_the_judged_treadmill_run(server, page, treadmill, tmp_path):
    trial, truth = treadmill
    req = page.request
    athlete = api_call(req, "POST", f"{server.url}/api/athletes", data={"name": "Jude Judged", "side": "right"}).json()
    sid = api_call(req, "POST", f"{server.url}/api/sessions",
                   data={"athlete_id": athlete["id"], "date": "2026-12-22", "side": "right"}).json()["id"]
    _calibrate_from_the_sessions_start(page, server, sid, trial, tmp_path)

    page.set_viewport_size({"width": 1280, "height": 800})
    page.goto(f"{server.url}/#/sessions/{sid}/live")
    page.wait_for_selector("#btn-skip")
    go = threading.Event()
    gw = _gateway(trial.recording, f"ws://127.0.0.1:{server.port}/ws/sessions/{sid}/ingest", server.token, go)
    errors: list[BaseException] = []

    def run():
        try:
            asyncio.run(gw.run())
        except BaseException as exc:  # reported below
            errors.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        page.wait_for_selector("#live-status:has-text('Sensors connected')", timeout=30_000)
        page.click("#btn-skip")  # the session's calibration: go live
        page.wait_for_function("() => document.getElementById('live-status').dataset.state === 'live'", timeout=20_000)
        go.set()  # the athlete starts: the stream flows
        page.wait_for_function("() => { const p = document.getElementById('live-plot'); return p && p.data && p.data[0].x.length > 100; }",
                               timeout=20_000)
        page.evaluate("""() => { window.__states = []; const el = document.getElementById('live-status');
          new MutationObserver(() => window.__states.push([el.dataset.state, Date.now()]))
            .observe(el, { attributes: true, attributeFilter: ['data-state'] }); }""")

        # the dropout: loud within 2 s ...
        page.wait_for_function("() => document.getElementById('live-status').dataset.state === 'trouble'", timeout=60_000)
        assert gw.paused_at_wall is not None, "trouble shown before the sensors went quiet"
        trouble_at = min(t for s, t in page.evaluate("window.__states") if s == "trouble") / 1000
        print(f"dropout shown {trouble_at - gw.paused_at_wall:.2f} s after the sensors went quiet")
        assert trouble_at - gw.paused_at_wall <= LOUD_WITHIN_S, trouble_at - gw.paused_at_wall
        assert "No data from the sensors" in page.locator("#live-status").inner_text()
        assert "stale" in page.locator("#current-angle").get_attribute("class")
        # ... and back to live by itself when the data flows again
        page.wait_for_function("() => document.getElementById('live-status').dataset.state === 'live'", timeout=15_000)
        live_again = max(t for s, t in page.evaluate("window.__states") if s == "live") / 1000
        assert gw.resumed_at_wall is not None
        print(f"live again {live_again - gw.resumed_at_wall:.2f} s after the data came back")
        assert live_again - gw.resumed_at_wall <= LOUD_WITHIN_S
        assert "stale" not in (page.locator("#current-angle").get_attribute("class") or "")

        # a reload keeps the plot (filled from the stored stream at once)
        page.reload()
        page.wait_for_function("() => { const p = document.getElementById('live-plot'); return p && p.data && p.data[0].x.length > 150; }",
                               timeout=5_000)
        xs = page.evaluate("document.getElementById('live-plot').data[0].x")
        assert all(b > a for a, b in zip(xs, xs[1:])) and xs[-1] - xs[0] > 1.5
        # the running's swing (past 100°) stays in view
        top, high = page.evaluate("() => { const p = document.getElementById('live-plot'); "
                                  "return [p.layout.yaxis.range[1], Math.max(...p.data[0].y)]; }")
        assert top >= high, (top, high)
        # the live page at the treadmill's laptop and on an upright tablet (docs/screenshots/), no card
        # running past the window's or its column's right edge
        assert page.evaluate(OVERFLOWING) == []
        screenshot(page, "live-1280x800")
        page.set_viewport_size({"width": 800, "height": 1280})
        page.wait_for_function("() => document.getElementById('live-plot').getBoundingClientRect().width <= 800")
        assert page.evaluate(OVERFLOWING) == []
        screenshot(page, "live-800x1280")
        page.set_viewport_size({"width": 1280, "height": 800})

        # the whole session streamed, then stopped
        thread.join(timeout=120)
        assert not thread.is_alive(), "the stream did not finish"
        assert not errors, errors
        assert not violations(visible_text(page)), violations(visible_text(page))
        page.click("#btn-stop")
        link = page.locator("#stopped-recording")
        link.wait_for(timeout=30_000)
        assert _state(page) == "stopped"
        link.click()
    finally:
        go.set()
        thread.join(timeout=5)

    # reviewed: its bouts found and labelled as the simulator's truth
    page.wait_for_url("**#/recordings/*")
    rid = int(page.url.rsplit("/", 1)[1])
    page.wait_for_selector("#bout-table tbody tr", timeout=120_000)
    bouts = api_call(req, "GET", f"{server.url}/api/recordings/{rid}/bouts").json()["bouts"]
    shown = page.eval_on_selector_all("#bout-table tbody tr", "rs => rs.map(r => r.dataset.activity)")
    assert shown == [b["activity"] for b in bouts]
    assert [b["activity"] for b in bouts] == [b.activity for b in truth]
    worst = max(max(abs(b["t_start_s"] - tb.t_start_s), abs(b["t_end_s"] - tb.t_end_s)) for b, tb in zip(bouts, truth))
    print(f"{len(bouts)} bouts as the truth, worst boundary {worst:.2f} s off")
    assert {"walking", "running", "squats", "standing"} <= set(shown)
    # the stored recording's clock is the stream's: each boundary within the 1.5 s of the truth
    for b, tb in zip(bouts, truth):
        assert abs(b["t_start_s"] - tb.t_start_s) <= 1.5 and abs(b["t_end_s"] - tb.t_end_s) <= 1.5, (b, tb)
    jog = [b.get("pace") for b, tb in zip(bouts, truth) if tb.motion == "jogging"]
    assert jog == ["jogging"], jog
    assert not violations(visible_text(page)), violations(visible_text(page))
    rows = page.locator("#bout-table tbody").inner_text()
    assert "Walking" in rows and "Running (jogging)" in rows and "Squats" in rows

    # Progress: the live session's running counts as running
    page.goto(f"{server.url}/#/athletes/{athlete['id']}/progress?motion=running")
    page.wait_for_selector("#progress-table tbody tr", timeout=30_000)
    assert page.locator("#progress-motion").input_value() == "running"
    assert f"#{rid}" in page.locator("#progress-table tbody tr").first.inner_text()
    assert not page.js_errors, page.js_errors
