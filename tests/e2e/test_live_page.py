"""The live page in headless Chromium while `kneetrack stream` replays a
recording (still, AA, walking) to the session's ingest socket at 5x real time:
the coach runs the wizard (still countdown, AA feedback, accept) and sees live
angles and the current angle arrive, then stops and gets a stored recording."""

from __future__ import annotations

import shutil
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from .conftest import api_call, screenshot

pytestmark = pytest.mark.browser

RATE = 5.0
SAMPLING_RATE_HZ = 200.0


def stream_file(tmp_path, sample_dir) -> Path:
    """A continuous recording: still (13 s), AA (25 s), then walking."""
    from kneetrack.io.native_csv import read_native_csv, write_native_csv
    from kneetrack.recording import Recording

    out = tmp_path / "continuous.csv"
    try:
        from kneetrack.simulate import random_athlete, simulate_continuous
    except ImportError:
        simulate_continuous = None
    if simulate_continuous is not None:
        trial = simulate_continuous(random_athlete(5), seed=5, motions=("walking",), sampling_rate_hz=SAMPLING_RATE_HZ,
                                    still_s=13.0, aa_s=25.0, motion_s=70.0, settle_s=0.5, transition_s=1.0)
        write_native_csv(trial.recording, out)
        return out
    parts = [read_native_csv(sample_dir / f"{n}.csv") for n in ("still", "aa", "walking")]
    t, chunks, t0 = [], [], 0.0
    for rec in parts:
        dt = float(np.median(np.diff(rec.t_s)))
        t.append(rec.t_s - rec.t_s[0] + t0)
        t0 = t[-1][-1] + dt
        chunks.append(rec)
    cat = lambda name: np.concatenate([getattr(r, name) for r in chunks])
    write_native_csv(Recording(t_s=np.concatenate(t), thigh_acc_m_s2=cat("thigh_acc_m_s2"), thigh_gyr_rad_s=cat("thigh_gyr_rad_s"),
                               shank_acc_m_s2=cat("shank_acc_m_s2"), shank_gyr_rad_s=cat("shank_gyr_rad_s"), side="right"), out)
    return out


def stream_command(path, url: str, token: str, rate: float = RATE) -> list[str]:
    exe = shutil.which("kneetrack")
    base = [exe] if exe else [sys.executable, "-m", "kneetrack.cli"]
    return base + ["stream", str(path), "--url", url, f"--token={token}", "--rate", str(rate)]


def live_session(server, page, athlete_name: str, day: str) -> int:
    """A new athlete and right-leg session; the session id."""
    pytest.importorskip("kneetrack.service.live.routes", reason="the live service is not in this checkout")
    athlete = page.request.post(f"{server.url}/api/athletes", data={"name": athlete_name, "side": "right"}).json()
    return api_call(page.request, "POST", f"{server.url}/api/sessions",
                    data={"athlete_id": athlete["id"], "date": day, "side": "right"}).json()["id"]


@contextmanager
def streaming(server, sid: int, path, rate: float = RATE):
    """`kneetrack stream` replaying ``path`` to the session's ingest socket while the block runs."""
    proc = subprocess.Popen(stream_command(path, f"ws://127.0.0.1:{server.port}/ws/sessions/{sid}/ingest", server.token, rate),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


def test_live_wizard_with_replayed_stream(server, page, sample_dir, tmp_path):
    sid = live_session(server, page, "Live Tester", "2026-12-05")
    path = stream_file(tmp_path, sample_dir)

    page.goto(f"{server.url}/#/sessions/{sid}/live")
    status = page.locator("#live-status")
    page.wait_for_function("() => { const s = document.getElementById('live-status'); return s && s.dataset.state && s.dataset.state !== 'connecting'; }")
    assert status.get_attribute("data-state") == "waiting"
    assert "Sensors not connected" in status.inner_text()
    screenshot(page, "live-waiting")

    with streaming(server, sid, path):
        page.wait_for_selector("#live-status:has-text('Sensors connected')", timeout=20_000)
        # 1. still: a big countdown that runs down
        page.click("#btn-still")
        page.wait_for_selector("#countdown")
        first = int(page.locator("#countdown").inner_text())
        assert 1 <= first <= 10
        page.wait_for_function("v => { const c = document.getElementById('countdown'); return c && Number(c.textContent) < v; }",
                               arg=first, timeout=10_000)
        screenshot(page, "live-still")
        # 2. AA: instructions with the illustration, then live amplitude / axis feedback
        page.wait_for_selector("#btn-aa", timeout=20_000)
        assert page.locator("svg.illustration-aa").count() == 1
        page.click("#btn-aa")
        page.wait_for_selector("#aa-amplitude .meter-track", timeout=15_000)
        assert "°" in page.locator("#aa-amplitude").inner_text()
        assert "%" in page.locator("#aa-axis").inner_text()
        try:  # for the screenshot: wait until the athlete's swings register
            page.wait_for_selector("#aa-amplitude .ok", timeout=3_000)
        except Exception:
            pass
        screenshot(page, "live-aa")
        # 3. result: accept
        page.wait_for_selector("#btn-accept", timeout=30_000)
        assert page.locator("#live-panel dl.kv").count() >= 1  # the quality report is shown
        screenshot(page, "live-review")
        # keyboard: the wizard moves focus to its main button, so Enter accepts
        page.wait_for_function("() => document.activeElement && document.activeElement.id === 'btn-accept'")
        page.keyboard.press("Enter")
        # 4. live: angles arrive in the moving-window plot and as the big number
        page.click("#btn-live", timeout=10_000)
        page.wait_for_function("() => document.getElementById('live-status').dataset.state === 'live'")
        page.wait_for_function("() => { const p = document.getElementById('live-plot'); return p && p.data && p.data[0].x.length > 100; }",
                               timeout=20_000)
        page.wait_for_function("() => /^-?\\d+$/.test(document.getElementById('current-angle').textContent)")
        xs = page.evaluate("document.getElementById('live-plot').data[0].x")
        assert all(b > a for a, b in zip(xs, xs[1:])), "live trace times must increase"
        current = float(page.locator("#current-angle").inner_text())
        ys = page.evaluate("document.getElementById('live-plot').data[0].y")
        assert min(ys) - 1 <= current <= max(ys) + 1
        window = page.evaluate("document.getElementById('live-plot').layout.xaxis.range")
        assert window[1] - window[0] == pytest.approx(10.0, abs=0.01)
        try:  # strides appear as the live segmentation completes them (needs kneetrack.strides)
            page.wait_for_function("() => document.querySelectorAll('#stride-list li').length >= 6", timeout=15_000)
        except Exception:
            pass
        n_strides = page.locator("#stride-list li").count()
        if n_strides:  # newest first, each a whole sentence for screen readers
            labels = page.eval_on_selector_all("#stride-list li", "ls => ls.map(l => l.getAttribute('aria-label'))")
            numbers = [int(x.split(":")[0].split()[-1]) for x in labels]
            assert numbers == sorted(numbers, reverse=True)
        screenshot(page, "live")
        page.set_viewport_size({"width": 1024, "height": 768})  # a tablet in landscape
        page.wait_for_timeout(400)
        screenshot(page, "live-tablet")
        page.set_viewport_size({"width": 1366, "height": 768})
        # stop: the stream is stored as a reviewable recording
        page.click("#btn-stop")
        link = page.locator("#stopped-recording")
        link.wait_for(timeout=30_000)
        assert page.locator("#live-status").get_attribute("data-state") == "stopped"
        screenshot(page, "live-stopped")
        link.click()
        page.wait_for_url("**#/recordings/*")
    assert not page.js_errors, page.js_errors


def test_moving_during_still_is_reported(server, page, sample_dir, tmp_path):
    """Walking while the wizard asks for still standing: the server aborts the still
    phase and the page says why, in words, and offers the still step again."""
    sid = live_session(server, page, "Restless Runner", "2026-12-06")
    page.goto(f"{server.url}/#/sessions/{sid}/live")
    page.wait_for_selector("#btn-still")
    with streaming(server, sid, sample_dir / "walking.csv"):
        page.wait_for_selector("#live-status:has-text('Sensors connected')", timeout=20_000)
        page.wait_for_timeout(600)  # let the walking start (the file begins with ~1 s of standing)
        page.click("#btn-still")
        err = page.locator("#live-error")
        page.wait_for_function("() => document.getElementById('live-error').textContent.length > 20", timeout=20_000)
        assert "moved" in err.inner_text().lower() or "still" in err.inner_text().lower()
        page.wait_for_selector("#btn-still", timeout=10_000)  # back to step 1, ready to retry
        assert page.locator("#live-status").get_attribute("data-state") in ("ready", "waiting")
        assert err.inner_text().strip(), "the reason stays visible after the phase falls back"
        screenshot(page, "live-error")
    assert not page.js_errors, page.js_errors


def test_live_without_calibration_trials_finds_it_from_the_motion(server, page, sample_dir, tmp_path):
    """No still/AA: the coach presses "Find it from the motion", the athlete stands, then walks;
    the page shows the motion collected so far, then goes live with the angles from the start."""
    sid = live_session(server, page, "Hurried Hurdler", "2026-12-15")
    page.goto(f"{server.url}/#/sessions/{sid}/live")
    page.wait_for_selector("#btn-motion")
    # the sample walk starts with about 1 s of standing: streamed in real time, the coach presses
    # as soon as the sensors are connected (the page refuses before: there is nothing to record)
    with streaming(server, sid, sample_dir / "walking.csv", rate=1.0):
        page.wait_for_selector("#live-status:has-text('Sensors connected')", timeout=20_000)
        page.click("#btn-motion")
        page.wait_for_selector("#motion-hint")
        assert page.locator("#live-status").get_attribute("data-state") in ("calibrating", "trouble")
        page.wait_for_selector("#motion-progress .meter-track", timeout=20_000)
        assert " s" in page.locator("#motion-progress").inner_text()
        screenshot(page, "live-motion-calibration")
        page.wait_for_function("() => document.getElementById('live-status').dataset.state === 'live'", timeout=30_000)
        page.wait_for_function("() => { const p = document.getElementById('live-plot'); return p && p.data && p.data[0].x.length > 100; }",
                               timeout=20_000)
        xs = page.evaluate("document.getElementById('live-plot').data[0].x")
        assert xs[0] < 1.0, "the angles start where the calibration was asked for, not where it was found"
        ys = page.evaluate("document.getElementById('live-plot').data[0].y")
        assert max(ys) > 30 and min(ys) > -10, "a walking knee: flexion positive, swing peaks above 30 deg"
        assert "Calibrated from the motion (confidence" in page.locator("#calibration-note").inner_text()
        page.click("#btn-stop")
        page.locator("#stopped-recording").wait_for(timeout=30_000)
    assert not page.js_errors, page.js_errors
