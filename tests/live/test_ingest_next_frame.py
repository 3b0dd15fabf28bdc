"""The ingest loop's frame wait (live/ingest.py ``_next_frame``): the cheaper replacement for
``asyncio.wait_for`` on the per-packet path keeps its semantics."""

from __future__ import annotations

import asyncio
import time

import pytest

from kneetrack.service.live.ingest import _next_frame


def run(coro):
    return asyncio.run(coro)


def test_a_waiting_frame_comes_at_once_with_or_without_a_timeout():
    async def go():
        q: asyncio.Queue = asyncio.Queue()
        for k in range(3):
            q.put_nowait({"k": k})
        return [await _next_frame(q, t) for t in (None, 5.0, 1e-6)]

    assert [m["k"] for m in run(go())] == [0, 1, 2]


def test_a_frame_that_arrives_while_waiting_is_returned():
    async def go():
        q: asyncio.Queue = asyncio.Queue()
        asyncio.get_running_loop().call_later(0.02, q.put_nowait, {"k": 7})
        return await _next_frame(q, 5.0)

    assert run(go()) == {"k": 7}


def test_no_frame_within_the_timeout_raises_timeout_and_loses_nothing():
    async def go():
        q: asyncio.Queue = asyncio.Queue()
        t0 = time.monotonic()
        with pytest.raises(TimeoutError):
            await _next_frame(q, 0.05)
        waited = time.monotonic() - t0
        q.put_nowait({"k": 1})  # the cancelled wait took nothing
        return waited, await _next_frame(q, None)

    waited, msg = run(go())
    assert 0.04 <= waited < 1.0 and msg == {"k": 1}


@pytest.mark.parametrize("timeout", [0.0, -1.0])
def test_a_timeout_already_reached_wins_over_a_waiting_frame(timeout):
    """As with wait_for: a due expiry/ack is handled before the next frame, however busy the inbox."""
    async def go():
        q: asyncio.Queue = asyncio.Queue()
        q.put_nowait({"k": 1})
        with pytest.raises(TimeoutError):
            await _next_frame(q, timeout)
        return q.qsize()

    assert run(go()) == 1
