"""An open ingest socket is closed (4401, with the reason) once the token that let it in is
revoked or expires, checked again in the database every few seconds; a valid one streams on."""

from __future__ import annotations

import datetime as dt
import time

import numpy as np
import pytest
from starlette.websockets import WebSocketDisconnect

from kneetrack.service.auth import access
from kneetrack.service.live import protocol as P
from kneetrack.service.live.ingest import CLOSE_TOKEN_ENDED

from .conftest import new_session

RECHECK_S = 0.1


@pytest.fixture(autouse=True)
def _quick_recheck(monkeypatch):
    monkeypatch.setattr(access, "SOCKET_RECHECK_S", RECHECK_S)


def _pkt(seq: int) -> bytes:
    t = seq * 0.004 + np.arange(4) * 0.001
    return P.encode_binary_samples(seq, t, np.tile([0, 0, 9.81, 0, 0, 0, 0, 0, 9.81, 0, 0, 0], (4, 1)).astype(float))


def _stream(ws, seconds: float) -> list[dict]:
    """Hello, then a packet every 20 ms for ``seconds``, each answered before the next."""
    ws.send_text(P.hello_message(1000.0))
    replies, seq, deadline = [ws.receive_json()], 0, time.monotonic() + seconds
    while time.monotonic() < deadline:
        ws.send_bytes(_pkt(seq))
        seq += 1
        replies.append(ws.receive_json())
        time.sleep(0.02)
    return replies


def _gateway_token(client, sid: int) -> dict:
    return client.post(f"/api/sessions/{sid}/gateway-tokens", json={"label": "treadmill"}).json()


def test_a_valid_gateway_token_streams_on(client, anon_client):
    sid = new_session(client)
    tok = _gateway_token(client, sid)
    with anon_client.websocket_connect(f"/ws/sessions/{sid}/ingest?token={tok['token']}") as ws:
        replies = _stream(ws, 8 * RECHECK_S)  # its token checked again about 8 times meanwhile
        ws.send_text('{"type": "bye"}')
        bye = ws.receive_json()
        while bye["type"] != "bye":
            bye = ws.receive_json()
    assert replies[0]["type"] == "welcome" and {r["type"] for r in replies[1:]} == {"ack"}
    assert len(replies) >= 5 and bye["last_seq"] == len(replies) - 2


def test_revoking_a_gateway_token_closes_the_socket_streaming_with_it(client, anon_client):
    sid = new_session(client)
    tok = _gateway_token(client, sid)
    with anon_client.websocket_connect(f"/ws/sessions/{sid}/ingest?token={tok['token']}") as ws:
        ws.send_text(P.hello_message(1000.0))
        assert ws.receive_json()["type"] == "welcome"
        assert client.delete(f"/api/gateway-tokens/{tok['id']}").status_code == 204
        t0 = time.monotonic()
        err = ws.receive_json()
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
    assert time.monotonic() - t0 < 10 * RECHECK_S + 1.0
    assert err["type"] == "error" and err["code"] == "token_ended" and err["fatal"]
    assert "revoked" in err["message"] and "new one" in err["message"]
    assert closed.value.code == CLOSE_TOKEN_ENDED == 4401 and "revoked" in closed.value.reason
    live = client.get(f"/api/sessions/{sid}/live").json()
    assert live["connected_gateway"] is False


def test_an_expiring_gateway_token_closes_the_socket(client, anon_client):
    from kneetrack.service.db import session_scope
    from kneetrack.service.models import Token, utcnow

    sid = new_session(client)
    tok = _gateway_token(client, sid)
    with anon_client.websocket_connect(f"/ws/sessions/{sid}/ingest?token={tok['token']}") as ws:
        ws.send_text(P.hello_message(1000.0))
        assert ws.receive_json()["type"] == "welcome"
        with session_scope(anon_client.app.state.sessionmaker) as db:
            db.get(Token, tok["id"]).expires_at = utcnow() - dt.timedelta(seconds=1)
        err = ws.receive_json()
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
    assert err["code"] == "token_ended" and "expired" in err["message"]
    assert closed.value.code == 4401


def test_a_coach_streaming_with_their_log_in_is_closed_when_they_log_out(client, anon_client):
    sid = new_session(client)
    bearer = client.headers["Authorization"].split(" ", 1)[1]
    with anon_client.websocket_connect(f"/ws/sessions/{sid}/ingest?token={bearer}") as ws:
        ws.send_text(P.hello_message(1000.0))
        assert ws.receive_json()["type"] == "welcome"
        assert client.post("/api/auth/logout").status_code in (200, 204)
        err = ws.receive_json()
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
    assert err["code"] == "token_ended" and "log in again" in err["message"]
    assert closed.value.code == 4401
