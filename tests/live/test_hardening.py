"""What a bad or hostile client must not be able to do to a live session (issue 23): poison its
sequence or time with one packet, abort a socket with a deeply nested frame, hold a gateway slot
without a hello, or make the hub keep a file open per session it has looked at."""

from __future__ import annotations

import asyncio
import json
import os
from pathlib import Path

import httpx
import numpy as np
import pytest

from kneetrack.service.live import protocol as P
from kneetrack.service.live.app import create_live_app
from kneetrack.service.live.gateway import Gateway
from kneetrack.service.live.store import StreamStore

from .conftest import get_state, running
from .test_ingest import _pkt, _raw_session, _rec


def _stored(data_dir: Path, sid: int) -> np.ndarray:
    return StreamStore(data_dir / "live" / f"session-{sid}").read_rows()


def _ack(seq: int):
    return lambda r: r["type"] == "ack" and r["seq"] == seq


def test_a_wild_seq_does_not_poison_the_session(live_server):
    url = live_server.ws("/ws/sessions/1/ingest")
    frames = [P.hello_message(1000.0), _pkt(0, 0.0), _pkt(1, 0.004),
              _pkt(10**12, 0.008),                  # a seq far ahead of anything the gateway could have sent
              _pkt(2**64 - 1, 0.008, binary=True),  # the largest binary seq
              json.dumps({"type": "samples", "seq": 10**30, "t": [0.008], "thigh_acc": [[0, 0, 9.81]],
                          "thigh_gyr": [[0, 0, 0]], "shank_acc": [[0, 0, 9.81]], "shank_gyr": [[0, 0, 0]]}),
              _pkt(2, 0.008), _pkt(3, 0.012)]       # honest packets: stored
    replies = asyncio.run(_raw_session(url, frames, until=_ack(3)))
    errors = [r for r in replies if r["type"] == "error"]
    assert [e["code"] for e in errors] == ["implausible_jump", "bad_seq", "bad_seq"]
    assert errors[0]["seq"] == 10**12 and not any(r.get("duplicate") for r in replies)
    assert not [r for r in replies if r["type"] == "gap"]
    st = asyncio.run(get_state(live_server.http, 1))
    assert st["last_seq"] == 3 and st["n_samples"] == 16 and st["n_gaps"] == 0
    assert len(_stored(live_server.data_dir, 1)) == 16


def test_a_wild_time_does_not_poison_the_session(live_server):
    url = live_server.ws("/ws/sessions/2/ingest")
    frames = [P.hello_message(1000.0), _pkt(0, 0.0),
              _pkt(1, 1e6),                  # 11 days after the last sample, 1 ms of wall time later
              _pkt(1, 1e300, binary=True),   # finite, but no device time
              _pkt(1, -1e12),
              _pkt(1, 0.004), _pkt(2, 0.008)]
    replies = asyncio.run(_raw_session(url, frames, until=_ack(2)))
    errors = [r for r in replies if r["type"] == "error"]
    assert [e["code"] for e in errors] == ["implausible_jump", "bad_time", "bad_time"]
    assert all(e["seq"] == 1 for e in errors)
    st = asyncio.run(get_state(live_server.http, 2))
    assert st["last_seq"] == 2 and st["n_samples"] == 12 and st["t_s"] == pytest.approx(0.011)
    assert st["rejected_packets"] == 1  # the jump (refused by its content, the other two never got that far)


def test_a_gateway_back_after_30_s_of_network_loss_is_a_gap_not_a_refusal(live_server):
    """A gateway that lost 30 s of packets (50 per second, 20 ms each) and goes on: seq and t jump together."""
    url = live_server.ws("/ws/sessions/3/ingest")
    frames = [P.hello_message(1000.0)] + [_pkt(k, k * 0.02, n=20) for k in range(10)]
    frames += [_pkt(k, k * 0.02, n=20) for k in range(1510, 1513)]
    replies = asyncio.run(_raw_session(url, frames, until=_ack(1512)))
    assert not [r for r in replies if r["type"] == "error"]
    gap = next(r for r in replies if r["type"] == "gap")
    assert (gap["first_missing_seq"], gap["last_missing_seq"]) == (10, 1509)
    assert asyncio.run(get_state(live_server.http, 3))["n_samples"] == 13 * 20


def test_a_gateway_paused_for_longer_than_the_jump_bound_resumes(live_server, monkeypatch):
    """Device time ran on while the gateway was away: allowed as far as the wall clock ran too."""
    from kneetrack.service.live import bounds

    url = live_server.ws("/ws/sessions/4/ingest")
    asyncio.run(_raw_session(url, [P.hello_message(1000.0), _pkt(0, 0.0)], until=_ack(0)))
    monkeypatch.setattr(bounds, "wall_time", lambda: bounds.time.time() + 600.0)  # ten minutes later
    replies = asyncio.run(_raw_session(url, [P.hello_message(1000.0), _pkt(1, 600.0)], until=_ack(1)))
    assert not [r for r in replies if r["type"] == "error"]


@pytest.mark.parametrize("path", ["ingest", "live"])
def test_a_deeply_nested_frame_is_answered_and_the_socket_kept(live_server, path):
    url = live_server.ws(f"/ws/sessions/5/{path}")
    deep = '{"type": "hello", "x": ' + "[" * 100_000 + "]" * 100_000 + "}"
    frames = ["[" * 200_000, deep]
    if path == "ingest":
        nested = [[[]] * 2] * 3
        frames += [json.dumps({"type": "hello", "sample_rate_hz": 100, "units": {"acc": nested}}),
                   json.dumps({"type": "hello", "sample_rate_hz": 100, "devices": {"thigh": nested}}),
                   json.dumps({"type": "hello", "sample_rate_hz": 100, "gateway": nested}),
                   json.dumps({"type": "hello", "sample_rate_hz": 100, "sample_timing": nested}),
                   P.hello_message(100.0)]
        replies = asyncio.run(_raw_session(url, frames, n_replies=7))
        assert [r.get("code", r["type"]) for r in replies] == ["bad_message"] * 2 + ["bad_units"] + \
            ["bad_message"] * 2 + ["bad_timing", "welcome"]
    else:
        frames.append(json.dumps({"type": "ping"}))
        replies = asyncio.run(_raw_session(url, frames + [json.dumps({"type": "x"})],
                                           until=lambda r: r.get("code") == "unknown_type"))
        assert [r.get("code") for r in replies if r["type"] == "error"] == ["bad_message"] * 2 + ["unknown_type"]
    first = next(r for r in replies if r["type"] == "error")
    assert "nested too deeply" in first["message"]


@pytest.fixture
def quick_hello_server(tmp_path):
    app = create_live_app(tmp_path / "data")
    with running(app) as srv:
        app.state.live_hub.hello_timeout_s = 0.5
        srv.app, srv.data_dir = app, tmp_path / "data"
        yield srv


def test_a_socket_without_hello_is_not_a_gateway_and_is_closed(quick_hello_server):
    from websockets.asyncio.client import connect

    srv = quick_hello_server
    url = srv.ws("/ws/sessions/6/ingest")

    async def main():
        async with connect(url) as real:
            await real.send(P.hello_message(1000.0))
            assert json.loads(await real.recv())["type"] == "welcome"
            async with connect(url) as idle:
                await idle.send(_pkt(0, 0.0))  # samples before a hello: refused, still no gateway
                assert json.loads(await idle.recv())["code"] == "no_hello"
                st = await get_state(srv.http, 6)
                await real.send(_pkt(0, 0.0))  # the real gateway was not replaced
                ack = json.loads(await asyncio.wait_for(real.recv(), 5))
                msg = json.loads(await asyncio.wait_for(idle.recv(), 5))
                await idle.wait_closed()
                return st, ack, msg, idle.close_code, idle.close_reason

    st, ack, msg, code, reason = asyncio.run(main())
    assert st["connected_gateway"] is True and ack == {"type": "ack", "seq": 0, "n_samples": 4}
    assert msg["code"] == "hello_timeout" and msg["fatal"]
    assert code == 4408 and "hello" in reason

    async def silent():
        async with connect(url) as ws:
            st = await get_state(srv.http, 6)
            msg = json.loads(await asyncio.wait_for(ws.recv(), 5))
            await ws.wait_closed()
            return st, msg, ws.close_code

    st, msg, code = asyncio.run(silent())
    assert st["connected_gateway"] is False and msg["code"] == "hello_timeout" and code == 4408


def _open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc")
def test_looking_at_many_sessions_keeps_no_file_open(quick_hello_server):
    from websockets.asyncio.client import connect

    srv = quick_hello_server
    hub = srv.app.state.live_hub
    rec = _rec(200)
    for sid in range(1, 6):  # sessions with a stream on disk
        asyncio.run(Gateway(rec, srv.ws(f"/ws/sessions/{sid}/ingest"), rate=0).run())

    async def look(sid: int, client: httpx.AsyncClient):
        assert (await client.get(f"/api/sessions/{sid}/live")).status_code == 200
        if sid % 3 == 0:
            async with connect(srv.ws(f"/ws/sessions/{sid}/live")) as ws:
                assert json.loads(await ws.recv())["type"] == "phase"

    async def main():
        async with httpx.AsyncClient(base_url=srv.http, timeout=30) as client:
            await look(1, client)
            before = _open_fds()
            for sid in range(1, 301):
                await look(sid, client)
            await asyncio.sleep(0.2)
            return before, _open_fds()

    before, after = asyncio.run(main())
    assert after - before <= 10, (before, after)
    assert len(hub._sessions) <= 20  # idle sessions are evicted (and reloaded on demand)
    st = asyncio.run(get_state(srv.http, 2))
    assert st["n_samples"] == 200 and st["last_seq"] == 9
