"""The live page never hides trouble (issue 25), in headless Chromium against a real server: a
gateway that stays connected but stops sending (a sensor's battery died) is shown within 2 s, loud
(banner colour and words, the big number greyed, the time since the last sample) and recovers by
itself; a gateway that drops says so; a reload keeps the plot and the strides; elapsed time and a
stride counter; a start without sensors says why instead of counting down; the coach's target band
marks each stride. Screenshots at 1280 x 800 and 800 x 1280."""

from __future__ import annotations

import asyncio
import re
import threading
import time

import numpy as np
import pytest

from .conftest import api_call, screenshot

pytestmark = pytest.mark.browser


class PausingGateway(threading.Thread):
    """Streams ``rec`` in real time over the ingest socket; sends nothing for ``pause_s`` from
    ``pause_at_s`` (connection kept open); closes after ``close_at_s`` of stream."""

    def __init__(self, url: str, token: str, rec, pause_at_s: float, pause_s: float, close_at_s: float):
        super().__init__(daemon=True)
        self.url, self.token, self.rec = url, token, rec
        self.pause_at_s, self.pause_s, self.close_at_s = pause_at_s, pause_s, close_at_s
        self.paused_at_wall = self.resumed_at_wall = self.closed_at_wall = None
        self.error: Exception | None = None

    def run(self):
        try:
            asyncio.run(self._run())
        except Exception as exc:  # reported by the test
            self.error = exc

    async def _run(self):
        from websockets.asyncio.client import connect

        from kneetrack.service.live import protocol as P

        r = self.rec
        values = np.column_stack([r.thigh_acc_m_s2, r.thigh_gyr_rad_s, r.shank_acc_m_s2, r.shank_gyr_rad_s])
        rate_hz = r.sampling_rate_hz
        n_per = max(1, int(round(rate_hz * 0.02)))  # 20 ms packets
        async with connect(self.url, additional_headers={"Authorization": f"Bearer {self.token}"}) as ws:
            await ws.send(P.hello_message(rate_hz))
            await ws.recv()
            start = time.monotonic()
            paused = 0.0
            for seq, i in enumerate(range(0, len(r), n_per)):
                t_stream = float(r.t_s[i] - r.t_s[0])
                if t_stream >= self.close_at_s:
                    break
                if self.paused_at_wall is None and t_stream >= self.pause_at_s:
                    self.paused_at_wall = time.time()
                    await asyncio.sleep(self.pause_s)
                    paused = self.pause_s
                    self.resumed_at_wall = time.time()
                wait = start + paused + t_stream - time.monotonic()
                if wait > 0:
                    await asyncio.sleep(wait)
                await ws.send(P.encode_samples_json(seq, r.t_s[i:i + n_per], values[i:i + n_per]))
            self.closed_at_wall = time.time()


def _calibrated_session(page, server, sample_dir) -> int:
    a = api_call(page.request, "POST", f"{server.url}/api/athletes", data={"name": "Trouble Tester", "side": "right"}).json()
    s = api_call(page.request, "POST", f"{server.url}/api/sessions",
                 data={"athlete_id": a["id"], "date": "2026-12-20", "side": "right"}).json()
    for role in ("still", "aa"):
        path = sample_dir / f"{role}.csv"
        r = page.request.post(f"{server.url}/api/sessions/{s['id']}/recordings",
                              multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()},
                                         "role": role})
        assert r.ok, r.text()
    deadline = time.monotonic() + 90
    while api_call(page.request, "GET", f"{server.url}/api/sessions/{s['id']}").json()["calibration"] is None:
        assert time.monotonic() < deadline, "the session's calibration was not accepted"
        time.sleep(0.3)
    return s["id"]


def _state(page) -> str:
    return page.locator("#live-status").get_attribute("data-state")


def test_a_start_without_sensors_says_why_and_starts_nothing(server, page, sample_dir):
    a = api_call(page.request, "POST", f"{server.url}/api/athletes", data={"name": "Early Presser"}).json()
    s = api_call(page.request, "POST", f"{server.url}/api/sessions", data={"athlete_id": a["id"], "date": "2026-12-21"}).json()
    page.goto(f"{server.url}/#/sessions/{s['id']}/live")
    page.click("#btn-still")
    page.wait_for_selector("#live-error:has-text('sensors are not connected')")
    assert page.locator("#countdown").count() == 0 and _state(page) == "waiting"
    page.reload()
    page.wait_for_selector("#btn-still")
    assert page.locator("#countdown").count() == 0
    assert not page.js_errors, page.js_errors


def test_dropout_is_loud_within_2_s_recovers_and_a_reload_keeps_the_plot(server, page, sample_dir):
    from kneetrack.io.native_csv import read_native_csv

    sid = _calibrated_session(page, server, sample_dir)
    walk = read_native_csv(sample_dir / "walking.csv")
    page.set_viewport_size({"width": 1280, "height": 800})
    page.goto(f"{server.url}/#/sessions/{sid}/live")
    page.wait_for_selector("#btn-skip")
    page.click("#targets summary")
    page.select_option("#target-metric", "peak_swing_flexion_deg")
    page.fill("#target-min", "55")
    page.fill("#target-max", "65")
    page.click("#target-set")
    assert "55–65°" in page.locator("#target-summary").inner_text()

    gw = PausingGateway(f"ws://127.0.0.1:{server.port}/ws/sessions/{sid}/ingest", server.token, walk,
                        pause_at_s=9.0, pause_s=4.0, close_at_s=16.0)
    gw.start()
    page.wait_for_selector("#live-status:has-text('Sensors connected')", timeout=20_000)
    page.click("#btn-skip")  # the session's uploaded calibration
    page.wait_for_function("() => document.getElementById('live-status').dataset.state === 'live'", timeout=20_000)
    page.wait_for_function("() => /Elapsed 0:0[2-9]/.test(document.getElementById('live-counts').textContent)", timeout=20_000)

    # a reload mid-stream: the plot comes back at once from the server's last seconds
    page.reload()
    page.wait_for_function("() => { const p = document.getElementById('live-plot'); return p && p.data && p.data[0].x.length > 150; }",
                           timeout=3_000)
    xs = page.evaluate("document.getElementById('live-plot').data[0].x")
    assert all(b > a for a, b in zip(xs, xs[1:])) and xs[-1] - xs[0] > 1.5
    # from here the page notes when it turns to trouble (on this machine's clock)
    page.evaluate("""() => { window.__troubleAt = []; const el = document.getElementById('live-status');
      new MutationObserver(() => { if (el.dataset.state === 'trouble') window.__troubleAt.push(Date.now()); })
        .observe(el, { attributes: true, attributeFilter: ['data-state'] }); }""")

    # the sensors stop sending (connection open): loud within 2 s
    page.wait_for_function("() => document.getElementById('live-status').dataset.state === 'trouble'", timeout=15_000)
    seen = time.time()
    assert gw.paused_at_wall is not None and seen - gw.paused_at_wall <= 2.0 + 0.3, seen - gw.paused_at_wall
    assert "No data from the sensors" in page.locator("#live-status").inner_text()
    assert "stale" in page.locator("#current-angle").get_attribute("class")
    page.wait_for_selector("#last-sample:has-text('Last sample')")
    screenshot(page, "live-dropout-1280x800")
    page.set_viewport_size({"width": 800, "height": 1280})
    page.wait_for_timeout(300)
    screenshot(page, "live-dropout-800x1280")
    page.set_viewport_size({"width": 1280, "height": 800})

    # ... and it recovers by itself when the data comes back
    page.wait_for_function("() => document.getElementById('live-status').dataset.state === 'live'", timeout=8_000)
    assert time.time() - gw.resumed_at_wall <= 2.0 + 0.3
    assert "stale" not in (page.locator("#current-angle").get_attribute("class") or "")

    # strides, per bout, each marked against the target band
    page.wait_for_selector("#stride-list li", timeout=20_000)
    assert re.match(r"Bout \d+: \d+ strides", page.locator("#bout-head").inner_text())
    for li in page.locator("#stride-list li").all():
        label, cls = li.get_attribute("aria-label"), li.get_attribute("class")
        assert label.startswith("Stride ") and "Repetition" not in label
        swing = float(label.split("swing peak ")[1].split("°")[0])
        assert ("on-target" in cls) == (55 <= swing <= 65) and ("off-target" in cls) == (not 55 <= swing <= 65)
    counter = page.locator("#live-counts").inner_text()
    assert "strides" in counter
    screenshot(page, "live-strides-target-1280x800")

    # the gateway drops: said as such
    gw.join(timeout=30)
    assert gw.error is None, gw.error
    page.wait_for_function("() => document.getElementById('live-status').dataset.state === 'trouble'", timeout=5_000)
    first = min(t for t in page.evaluate("window.__troubleAt") if t >= gw.closed_at_wall * 1000 - 50)
    assert first / 1000 - gw.closed_at_wall <= 2.0 + 0.3
    assert "Sensors disconnected" in page.locator("#live-status").inner_text()
    assert not page.js_errors, page.js_errors
