"""A socket flooding invalid frames is closed (1008, with the reason); a few bad frames only get an
error each (issue 23). Viewer and ingest sockets, before and after the gateway's hello."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from kneetrack.service.live import protocol as P
from kneetrack.service.live.flood import CLOSE_POLICY, FLOOD_CODE, INVALID_WINDOW_S, MAX_INVALID_FRAMES, InvalidFrames

from .conftest import get_state, post_phase
from .test_ingest import _pkt

# one of each kind a hostile or broken client sends: undecodable, not JSON, not an object, no type,
# an unknown type, a binary frame too short, one with the wrong magic, one with a wrong length
BAD_FRAMES = [b"\xff\xfe\x00", "{not json", "[1, 2, 3]", '{"seq": 1}', '{"type": "launch"}', b"KT",
              b"XXXX" + bytes(12), P.encode_binary_samples(5, np.array([0.5]), np.zeros((1, 12)))[:-4]]


def _bad(n: int) -> list:
    return [BAD_FRAMES[k % len(BAD_FRAMES)] for k in range(n)]


async def _talk(url: str, frames: list, *, until=None) -> tuple[list[dict], int | None, str]:
    """Send ``frames``, read replies until ``until(reply)`` or the close -> (replies, close code, reason)."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    async with connect(url) as ws:
        for f in frames:
            try:
                await ws.send(f)
            except ConnectionClosed:
                break
        out = []
        try:
            while True:
                out.append(json.loads(await asyncio.wait_for(ws.recv(), 10)))
                if until is not None and until(out[-1]):
                    return out, None, ""
        except ConnectionClosed:
            return out, ws.close_code, ws.close_reason


async def _state_once_detached(http: str, session_id: int, timeout_s: float = 5.0) -> dict:
    """The session's state once the closed gateway is detached (the server finishes that just after
    the client has seen the close frame), or the last state read after ``timeout_s``."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while True:
        st = await get_state(http, session_id)
        if not st["connected_gateway"] or loop.time() > deadline:
            return st
        await asyncio.sleep(0.05)


def _check_flood_closed(replies: list[dict], code: int | None, reason: str) -> None:
    errors = [r for r in replies if r["type"] == "error"]
    assert code == CLOSE_POLICY and "invalid frames" in reason and len(reason.encode()) < 123
    assert errors[-1]["code"] == FLOOD_CODE and errors[-1]["fatal"] is True and "fix" in errors[-1]["message"]
    assert len(errors) == MAX_INVALID_FRAMES + 1  # each invalid frame had its error, then the close
    assert not any(e["fatal"] for e in errors[:-1])


def test_ingest_socket_flooding_invalid_frames_is_closed_1008(live_server):
    url = live_server.ws("/ws/sessions/1/ingest")
    frames = [P.hello_message(1000.0), _pkt(0, 0.0)] + _bad(MAX_INVALID_FRAMES + 10)
    replies, code, reason = asyncio.run(_talk(url, frames))
    assert replies[0]["type"] == "welcome"
    _check_flood_closed(replies, code, reason)
    st = asyncio.run(_state_once_detached(live_server.http, 1))  # the session is not harmed: what was stored stays
    assert st["n_samples"] == 4 and st["last_seq"] == 0 and st["connected_gateway"] is False
    # an honest gateway goes on streaming into it afterwards
    replies, code, _ = asyncio.run(_talk(url, [P.hello_message(1000.0), _pkt(1, 0.004)],
                                         until=lambda r: r["type"] == "ack" and r["seq"] == 1))
    assert code is None and not [r for r in replies if r["type"] == "error"]


def test_ingest_socket_flooding_before_its_hello_is_closed_1008(live_server):
    replies, code, reason = asyncio.run(_talk(live_server.ws("/ws/sessions/2/ingest"),
                                              _bad(MAX_INVALID_FRAMES + 5)))
    _check_flood_closed(replies, code, reason)


def test_ingest_socket_with_a_few_bad_frames_goes_on(live_server):
    """One frame fewer than the limit: every one gets its error, and the stream goes on to its bye."""
    frames = ([P.hello_message(1000.0), _pkt(0, 0.0)] + _bad(MAX_INVALID_FRAMES - 2)
              + [_pkt(1, 0.0)]  # refused for its time: counted too (the 19th)
              + [_pkt(2, 0.004), json.dumps({"type": "bye"})])
    replies, code, _ = asyncio.run(_talk(live_server.ws("/ws/sessions/3/ingest"), frames,
                                         until=lambda r: r["type"] == "bye"))
    errors = [r for r in replies if r["type"] == "error"]
    assert len(errors) == MAX_INVALID_FRAMES - 1 and not any(e["fatal"] for e in errors)
    assert replies[-1] == {"type": "bye", "last_seq": 2, "n_samples": 8}


def test_viewer_socket_flooding_invalid_frames_is_closed_1008(live_server):
    replies, code, reason = asyncio.run(_talk(live_server.ws("/ws/sessions/4/live"),
                                              _bad(MAX_INVALID_FRAMES + 10)))
    assert replies[0]["type"] == "phase"
    _check_flood_closed(replies, code, reason)


def test_viewer_socket_with_a_few_bad_frames_and_pings_stays_open(live_server):
    """Pings are not errors; one bad frame fewer than the limit: the viewer still gets the session's news."""
    from websockets.asyncio.client import connect

    async def run() -> list[dict]:
        async with connect(live_server.ws("/ws/sessions/5/live")) as ws:
            for f in _bad(MAX_INVALID_FRAMES - 1) + ['{"type": "ping"}'] * 5:
                await ws.send(f)
            out = [json.loads(await asyncio.wait_for(ws.recv(), 10)) for _ in range(MAX_INVALID_FRAMES)]
            assert (await post_phase(live_server.http, 5, "redo")).status_code == 200
            while not (out[-1]["type"] == "phase" and out[-1]["phase"] == "idle"):
                out.append(json.loads(await asyncio.wait_for(ws.recv(), 10)))
            return out

    out = asyncio.run(run())
    errors = [m for m in out if m["type"] == "error"]
    assert len(errors) == MAX_INVALID_FRAMES - 1 and not any(e["fatal"] for e in errors)
    assert {e["code"] for e in errors} == {"bad_message", "unknown_type"}


def test_the_count_is_of_the_last_window_only():
    now = [0.0]
    frames = InvalidFrames(clock=lambda: now[0])
    for _ in range(MAX_INVALID_FRAMES - 1):
        assert frames.add() is None
        now[0] += 0.01
    now[0] += INVALID_WINDOW_S  # those are older than the window now
    for _ in range(MAX_INVALID_FRAMES - 1):
        assert frames.add() is None
    reason = frames.add()
    assert reason is not None and reason.startswith(f"{MAX_INVALID_FRAMES} invalid frames within")


@pytest.mark.parametrize("limit", [1, 3])
def test_the_limit_is_the_frame_that_closes(limit):
    frames = InvalidFrames(limit=limit, clock=lambda: 0.0)
    assert [frames.add() is not None for _ in range(limit)] == [False] * (limit - 1) + [True]


def test_packets_in_flight_when_the_session_moved_close_1012_not_1008(live_server):
    """A process that lost the session's lease (another one owns it now) refuses what it still gets.
    Those refusals are not the gateway's fault: with a backlog in flight (a replay, a catch-up after a
    reconnect) they must not add up to the 1008 flood close, after which a gateway would not reconnect;
    the first one closes with 1012 ``moved``, which tells the gateway to reconnect and resume."""
    from kneetrack.service.live.ingest import CLOSE_MOVED

    hub = live_server.server.config.app.state.live_hub
    url = live_server.ws("/ws/sessions/7/ingest")

    async def main():
        from websockets.asyncio.client import connect
        from websockets.exceptions import ConnectionClosed

        async with connect(url) as ws:
            await ws.send(P.hello_message(1000.0))
            assert json.loads(await ws.recv())["type"] == "welcome"
            await ws.send(_pkt(0, 0.0))
            while json.loads(await ws.recv())["type"] != "ack":
                pass
            hub._sessions[7].abandoned = True  # the lease is lost; the hub's 1012 close has not come yet
            for k in range(1, MAX_INVALID_FRAMES + 10):
                try:
                    await ws.send(_pkt(k, 0.004 * k))
                except ConnectionClosed:
                    break
            replies = []
            try:
                while True:
                    replies.append(json.loads(await asyncio.wait_for(ws.recv(), 10)))
            except ConnectionClosed:
                return replies, ws.close_code

    replies, code = asyncio.run(main())
    errors = [r for r in replies if r["type"] == "error"]
    assert code == CLOSE_MOVED and errors[-1]["code"] == "moved" and errors[-1]["fatal"] is True
    assert not any(e["code"] == FLOOD_CODE for e in errors) and len(errors) < MAX_INVALID_FRAMES
