"""Both knees live inside the real service app: a limping athlete streamed through still, AA left,
AA right, accept, live and stop becomes (1) still and AA recordings that give the session its
calibration of both legs, and (2) a trial recording processed as both knees, whose symmetry finds the
limp; the session's stored calibration is then offered to the next live stream of that session in
the live session's shape (service.live_hooks.live_calibration)."""

from __future__ import annotations

import asyncio
import time

import httpx
import pytest

from kneetrack.service import app as app_mod
from kneetrack.service.live.gateway import Gateway
from kneetrack.service.live_hooks import live_calibration
from kneetrack.service.settings import Settings

from .conftest import ViewerLog, post_phase, press, running, wait_phase
from .synth import limping_stream
from .test_service_integration import _coach_token, _wait_done

LIMP_DEG = 15.0


def test_live_calibration_shape_of_both_legs():
    left, right = {"R_jcs_thigh": [[1, 0, 0]], "quality": {"a": 1}}, {"R_jcs_thigh": [[0, 1, 0]], "quality": {"a": 2}}
    live = live_calibration({"bilateral": True, "left": left, "right": right})
    assert live == {"side": "both", "legs": {"left": left, "right": right}, "quality": {"left": {"a": 1}, "right": {"a": 2}}}
    one_leg = {"R_jcs_thigh": [[1, 0, 0]], "side": "right"}
    assert live_calibration(one_leg) is one_leg and live_calibration(None) is None


def _wait_calibrated(base: str, sid: int, headers: dict, timeout_s: float = 90.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        s = httpx.get(f"{base}/api/sessions/{sid}", headers=headers).json()
        if s.get("calibration") or time.monotonic() > deadline:
            return s
        time.sleep(0.2)


@pytest.fixture
def service_app(tmp_path):
    settings = Settings(data_dir=tmp_path / "data", frontend_dir=tmp_path / "no-frontend")
    app = app_mod.create_app(settings)
    with running(app) as srv:
        srv.app, srv.token = app, _coach_token(app)
        srv.headers = {"Authorization": f"Bearer {srv.token}"}
        yield srv


def test_both_knees_live_stream_becomes_a_both_knees_recording(service_app):
    service = service_app
    base, h = service.http, service.headers
    a = httpx.post(f"{base}/api/athletes", json={"name": "Two Knees Live", "side": "right"}, headers=h).json()
    sid = httpx.post(f"{base}/api/sessions", json={"athlete_id": a["id"], "date": "2026-03-02", "side": "both"},
                     headers=h).json()["id"]
    rec, spans, _truth = limping_stream(200.0, LIMP_DEG)
    aa0, aa1 = spans["aa"]
    aa_mid, live_from = 0.5 * (aa0 + aa1), spans["walking"][0]

    async def stream(part, **kw):
        return await Gateway(part, service.ws(f"/ws/sessions/{sid}/ingest"), rate=0, token=service.token, **kw).run()

    async def main():
        async with ViewerLog(service.ws(f"/ws/sessions/{sid}/live?token={service.token}")) as v:
            await stream(rec.slice_time(0.0, aa0), once_connected=press(base, sid, "still", h))
            await wait_phase(base, sid, "still_done", headers=h)
            await stream(rec.slice_time(aa0, aa_mid), once_connected=press(base, sid, "aa", h))
            await wait_phase(base, sid, "still_done", headers=h)
            await stream(rec.slice_time(aa_mid, live_from), once_connected=press(base, sid, "aa", h))
            await wait_phase(base, sid, "review", headers=h)
            await post_phase(base, sid, "accept", h)
            await post_phase(base, sid, "live", h)
            await stream(rec.slice_time(live_from, 1e9))
            t_end = float(rec.t_s[-1])
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - t_end) < 1e-6)
            return (await post_phase(base, sid, "stop", h)).json()

    stopped = asyncio.run(main())
    assert stopped["phase"] == "stopped" and stopped["recording_id"] is not None
    body = _wait_done(base, stopped["recording_id"], h, timeout_s=120.0)
    assert body["status"] == "done", body
    sym = httpx.get(f"{base}/api/recordings/{stopped['recording_id']}/symmetry", headers=h).json()
    assert sym.get("symmetry"), (sym, body)
    swing = sym["symmetry"]["overall"]["metrics"]["peak_swing_flexion_deg"]
    assert swing["flagged"] and swing["right"] - swing["left"] > LIMP_DEG - 4.0, swing

    # the still and AA windows became recordings that calibrate both legs of the session
    s = _wait_calibrated(base, sid, h)
    assert sorted(r["role"] for r in s["recordings"]) == ["aa", "still", "trial"]
    assert s["calibration"] is not None, s
    info = service.app.state.live_hub.hooks.session_info(sid)  # what the next live stream is offered
    assert info["side"] == "both" and set(info["calibration"]["legs"]) == {"left", "right"}
