"""The live routes inside the real service app: unknown sessions, and a live stream that
becomes a recording processed by the service with the same angles as the live view."""

from __future__ import annotations

import asyncio
import io
import json
import time

import httpx
import numpy as np
import pytest

from kneetrack.service import app as app_mod
from kneetrack.service.live.gateway import Gateway
from kneetrack.service.settings import Settings

from .conftest import ViewerLog, post_phase, press, running, wait_phase
from .synth import continuous_session


@pytest.fixture
def service(tmp_path):
    settings = Settings(data_dir=tmp_path / "data", frontend_dir=tmp_path / "no-frontend")
    app = app_mod.create_app(settings)
    with running(app) as srv:
        srv.token = _coach_token(app)
        srv.headers = {"Authorization": f"Bearer {srv.token}"}
        yield srv


def _coach_token(app) -> str:
    """A coach's log-in token (the live routes and sockets of the service need one)."""
    from kneetrack.service.auth import accounts, tokens
    from kneetrack.service.db import session_scope
    from kneetrack.vocab import TokenKind, UserRole

    with session_scope(app.state.sessionmaker) as db:
        user = accounts.create_user(db, accounts.club_named(db, "Live club"), "live-coach", "live coach pw",
                                    UserRole.COACH)
        return tokens.issue(db, app.state.settings, TokenKind.SESSION, user=user)[0]


def _wait_done(base: str, rec_id: int, headers: dict, timeout_s: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        body = httpx.get(f"{base}/api/recordings/{rec_id}", headers=headers).json()
        if body["status"] in ("done", "failed") or time.monotonic() > deadline:
            return body
        time.sleep(0.1)


def test_unknown_session_is_404_and_closed(service):
    from websockets.asyncio.client import connect

    assert httpx.post(f"{service.http}/api/sessions/999/live/phase", json={"phase": "still"},
                      headers=service.headers).status_code == 404
    assert httpx.get(f"{service.http}/api/sessions/999/live", headers=service.headers).status_code == 404

    async def main():
        async with connect(service.ws(f"/ws/sessions/999/ingest?token={service.token}")) as ws:
            msg = json.loads(await ws.recv())
            await ws.wait_closed()
            return msg, ws.close_code

    msg, code = asyncio.run(main())
    assert msg["code"] == "unknown_session" and code == 4404


def test_stopped_stream_is_a_recording_with_the_live_angles(service):
    base, h = service.http, service.headers
    a = httpx.post(f"{base}/api/athletes", json={"name": "Live Athlete", "side": "right"}, headers=h).json()
    s = httpx.post(f"{base}/api/sessions", json={"athlete_id": a["id"], "date": "2026-03-01", "side": "right"},
                   headers=h).json()
    sid = s["id"]
    rec, seg = continuous_session(rate_hz=200.0, motion_s=10.0)

    async def stream(part, **kw):
        return await Gateway(part, service.ws(f"/ws/sessions/{sid}/ingest"), rate=0, token=service.token, **kw).run()

    async def main():
        async with ViewerLog(service.ws(f"/ws/sessions/{sid}/live?token={service.token}")) as v:
            await stream(rec.slice_time(0.0, 10.5), once_connected=press(base, sid, "still", h))
            await wait_phase(base, sid, "still_done", headers=h)
            await stream(rec.slice_time(10.5, 31.5), once_connected=press(base, sid, "aa", h))
            await wait_phase(base, sid, "review", headers=h)
            await post_phase(base, sid, "accept", h)
            await post_phase(base, sid, "live", h)
            await stream(rec.slice_time(31.5, 100.0))
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - rec.t_s[-1]) < 1e-6)
            r = await post_phase(base, sid, "stop", h)
            return v.angles(), r.json()

    (t_live, a_live), stopped = asyncio.run(main())
    assert stopped["phase"] == "stopped" and stopped["recording_id"] is not None
    body = _wait_done(base, stopped["recording_id"], h)
    assert body["status"] == "done", body
    assert body["role"] == "trial" and body["motion"] == "live"
    csv = httpx.get(f"{base}/api/recordings/{stopped['recording_id']}/knee-angle", params={"format": "csv"},
                    headers=h).text
    off = np.loadtxt(io.StringIO(csv), delimiter=",", skiprows=1)
    m = off[:, 0] >= 31.5 - 1e-9
    np.testing.assert_allclose(off[m, 0], t_live, atol=1e-5)
    assert np.max(np.abs(off[m, 1] - a_live)) < 0.1
    sess = httpx.get(f"{base}/api/sessions/{sid}", headers=h).json()
    roles = sorted(r["role"] for r in sess["recordings"])
    assert roles == ["aa", "still", "trial"]


def test_the_service_sockets_need_credentials_and_a_refused_gateway_stops_at_once(service):
    from websockets.asyncio.client import connect
    from websockets.exceptions import InvalidStatus

    async def handshake(path: str) -> int:
        try:
            async with connect(service.ws(path)):
                return 101
        except InvalidStatus as exc:
            return exc.response.status_code

    assert asyncio.run(handshake("/ws/sessions/1/live")) == 401
    assert asyncio.run(handshake("/ws/sessions/1/ingest?token=wrong")) == 401
    rec, _ = continuous_session(rate_hz=100.0, motion_s=1.0)
    started = time.monotonic()
    with pytest.raises(ConnectionError, match="refused the credentials"):
        asyncio.run(Gateway(rec, service.ws("/ws/sessions/1/ingest"), rate=0, token="wrong").run())
    assert time.monotonic() - started < 5  # no 20 reconnects


def test_stream_to_a_session_that_does_not_exist_is_the_users_error(service, tmp_path, capsys):
    from kneetrack.cli import main
    from kneetrack.io.native_csv import write_native_csv

    path = tmp_path / "session.csv"
    write_native_csv(continuous_session(motion_s=2.0)[0], path)
    url = service.ws("/ws/sessions/999/ingest")
    assert main(["stream", str(path), "--url", url, f"--token={service.token}", "--rate", "0"]) == 1
    err = capsys.readouterr().err
    assert "session 999 does not exist" in err and "session number in the URL" in err
    assert "internal error" not in err and "bug" not in err
