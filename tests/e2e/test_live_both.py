"""The live page of a both-knees session in headless Chromium: a simulated athlete limping on the
left streams four sensors (the test plays the gateway and presses the timed steps once the sensors
are connected, as a coach at the treadmill would); the page shows the wizard's AA step of each leg in
turn, then two big numbers (Left, Right), two traces in two colours and the symmetry below it, with
the limp flagged."""

from __future__ import annotations

import asyncio
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from .conftest import api_call, screenshot

pytestmark = pytest.mark.browser


def _both_session(server, page) -> int:
    athlete = page.request.post(f"{server.url}/api/athletes", data={"name": "Both Knees", "side": "right"}).json()
    return api_call(page.request, "POST", f"{server.url}/api/sessions",
                    data={"athlete_id": athlete["id"], "date": "2026-12-20", "side": "both"}).json()["id"]


def _stream(server, sid: int, rec, press: str | None = None, rate: float = 0.0, wait: bool = True):
    """Replay ``rec`` (``rate`` 0: as fast as acks allow); ``press``: the phase the coach asks for once
    connected. ``wait`` False: in the background (-> the pool and the replay's future)."""
    from kneetrack.service.live.gateway import Gateway

    headers = {"Authorization": f"Bearer {server.token}"}

    async def pressed():
        async with httpx.AsyncClient(base_url=server.url, headers=headers, timeout=30) as c:
            r = await c.post(f"/api/sessions/{sid}/live/phase", json={"phase": press})
            assert r.status_code == 200, r.text

    url = f"ws://127.0.0.1:{server.port}/ws/sessions/{sid}/ingest"
    gateway = Gateway(rec, url, rate=rate, binary=True, token=server.token, once_connected=pressed if press else None)
    pool = ThreadPoolExecutor(1)  # (the page's Playwright loop runs in this thread)
    future = pool.submit(asyncio.run, gateway.run())
    if not wait:
        return pool, future
    try:
        assert future.result(timeout=120).last_acked_seq is not None
    finally:
        pool.shutdown()


def test_live_page_shows_both_knees_and_the_symmetry(server, page):
    from tests.live.synth import limping_stream

    rec, spans, _truth = limping_stream(rate_hz=100.0, walking_s=20.0)
    aa0, aa1 = spans["aa"]
    live_from = spans["walking"][0]
    sid = _both_session(server, page)
    page.goto(f"{server.url}/#/sessions/{sid}/live")
    page.wait_for_selector("#btn-still")
    assert "both knees" in page.locator("h1").inner_text()

    _stream(server, sid, rec.slice_time(0.0, aa0), press="still")
    page.wait_for_selector("#aa-title:has-text('left leg')", timeout=30_000)  # the wizard names the leg
    assert "left leg" in page.locator("#btn-aa").inner_text()
    assert page.locator(".steps .step-current .step-label").inner_text() == "AA left leg"
    _stream(server, sid, rec.slice_time(aa0, 0.5 * (aa0 + aa1)), press="aa")
    page.wait_for_selector("#aa-title:has-text('right leg')", timeout=30_000)
    assert page.locator(".steps .step-current .step-label").inner_text() == "AA right leg"
    screenshot(page, "live-both-aa-right")
    _stream(server, sid, rec.slice_time(0.5 * (aa0 + aa1), live_from), press="aa")
    page.wait_for_selector("#btn-accept", timeout=60_000)
    for leg in ("left", "right"):  # each leg's calibration quality
        assert "AA: amplitude" in page.locator(f"#quality-{leg}").inner_text()
    page.click("#btn-accept")
    page.click("#btn-live", timeout=20_000)
    page.wait_for_selector("#btn-stop", timeout=20_000)  # live (the sensors come next: the banner waits for them)

    # the walk in real time x2: the page is looked at while the sensors stream
    pool, replay = _stream(server, sid, rec.slice_time(live_from, 1e9), rate=2.0, wait=False)
    # two traces, in two colours, each filled; two big numbers; the symmetry with the limp flagged
    page.wait_for_function("() => { const p = document.getElementById('live-plot'); return p && p.data && p.data.length === 2"
                           " && p.data[0].x.length > 100 && p.data[1].x.length === p.data[0].x.length; }", timeout=30_000)
    colors = page.evaluate("document.getElementById('live-plot').data.map(d => d.line.color)")
    assert len(set(colors)) == 2
    names = page.evaluate("document.getElementById('live-plot').data.map(d => d.name)")
    assert names == ["Left knee", "Right knee"]
    for leg in ("left", "right"):
        page.wait_for_function(f"() => /^-?\\d+$/.test(document.getElementById('current-angle-{leg}').textContent)")
    page.wait_for_selector("#symmetry-list li.symmetry-flagged[data-metric='peak_swing_flexion_deg']", timeout=30_000)
    swing = page.locator("#symmetry-list li[data-metric='peak_swing_flexion_deg']").inner_text()
    assert "left" in swing and "right" in swing and "%" in swing and "⚑" in swing
    assert "⚑" not in page.locator("#symmetry-list li[data-metric='stride_time_s']").inner_text()
    assert page.locator("#strides-left li").count() > 0 and page.locator("#strides-right li").count() > 0
    assert page.locator("#sensor-list li").count() == 4
    screenshot(page, "live-both", full_page=True)
    assert replay.result(timeout=120).last_acked_seq is not None
    pool.shutdown()
    page.click("#btn-stop")  # the stream is stored as a recording (a native bilateral CSV)
    page.locator("#stopped-recording").wait_for(timeout=30_000)
    assert not page.js_errors, page.js_errors


def test_both_knees_page_parts_known_answers(server, page):
    """The symmetry line's words and flag, the two-trace figure, the four-sensor gateway command (pure)."""
    page.goto(f"{server.url}/#/athletes")
    page.wait_for_selector("h1")
    got = page.evaluate("""async () => {
        const b = await import('/js/components/live_both.js');
        const s = await import('/js/components/sensors.js');
        const w = await import('/js/components/wizard.js');
        const m = {left: 44.25, right: 59.45, difference: 15.2, si_pct: 29.3, flagged: true};
        const t = {left: 1.0975, right: 1.1006, difference: 0.003, si_pct: 0.28, flagged: false};
        const fig = b.liveFigureBoth(10);
        return {swing: b.symmetryLine('peak_swing_flexion_deg', m, 10), time: b.symmetryLine('stride_time_s', t, 10),
                none: b.symmetryLine('range_of_motion_deg', null, 10),
                traces: fig.data.map(d => [d.name, d.line.color]), legend: fig.layout.showlegend,
                cmd: s.gatewayCommand('ws://h/ws/sessions/3/ingest', 'T', 'dot', true),
                one: s.gatewayCommand('ws://h/ws/sessions/3/ingest', 'T', 'dot'),
                steps: w.BOTH_STEPS.map(x => x.key),
                stepsEl: w.stepsList('aa_right', w.BOTH_STEPS).querySelector('.step-current .step-label').textContent};
    }""")
    assert got["swing"] == {"label": "Peak swing flexion", "flagged": True,
                            "text": "left 44° · right 59° · index +29 % ⚑ over 10 %"}
    assert got["time"] == {"label": "Stride time", "flagged": False, "text": "left 1.10 s · right 1.10 s · index +0 %"}
    assert got["none"]["text"] == "–" and not got["none"]["flagged"]
    assert [t[0] for t in got["traces"]] == ["Left knee", "Right knee"] and got["traces"][0][1] != got["traces"][1][1]
    assert got["legend"] is True
    assert got["cmd"] == ("kneetrack gateway dot --left-thigh ID --left-shank ID --right-thigh ID --right-shank ID "
                          "--url ws://h/ws/sessions/3/ingest --token=T")
    assert got["one"] == "kneetrack gateway dot --thigh ID --shank ID --url ws://h/ws/sessions/3/ingest --token=T"
    assert got["steps"] == ["still", "aa_left", "aa_right", "review", "live"] and got["stepsEl"] == "AA right leg"
