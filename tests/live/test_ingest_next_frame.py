"""The ingest loop's frame wait (live/ingest.py ``Inbox.next_frame``): the cheaper replacement for
``asyncio.wait_for`` on the per-packet path keeps its semantics."""

from __future__ import annotations

import asyncio
import time

import pytest

from kneetrack.service.live.ingest import Inbox


def run(coro):
    return asyncio.run(coro)


def test_a_waiting_frame_comes_at_once_with_or_without_a_timeout():
    async def go():
        q = Inbox()
        for k in range(3):
            q.put_nowait({"k": k})
        return [await q.next_frame(t) for t in (None, 5.0, 1e-6)]

    assert [m["k"] for m in run(go())] == [0, 1, 2]


def test_a_frame_that_arrives_while_waiting_is_returned():
    async def go():
        q = Inbox()
        asyncio.get_running_loop().call_later(0.02, q.put_nowait, {"k": 7})
        return await q.next_frame(5.0)

    assert run(go()) == {"k": 7}


def test_no_frame_within_the_timeout_raises_timeout_and_loses_nothing():
    async def go():
        q = Inbox()
        t0 = time.monotonic()
        with pytest.raises(TimeoutError):
            await q.next_frame(0.05)
        waited = time.monotonic() - t0
        q.put_nowait({"k": 1})  # the cancelled wait took nothing
        return waited, await q.next_frame(None)

    waited, msg = run(go())
    assert 0.04 <= waited < 1.0 and msg == {"k": 1}


@pytest.mark.parametrize("timeout", [0.0, -1.0])
def test_a_timeout_already_reached_wins_over_a_waiting_frame(timeout):
    """As with wait_for: a due expiry/ack is handled before the next frame, however busy the inbox."""
    async def go():
        q = Inbox()
        q.put_nowait({"k": 1})
        with pytest.raises(TimeoutError):
            await q.next_frame(timeout)
        return q.qsize()

    assert run(go()) == 1


def test_frames_sooner_than_the_deadline_keep_one_timer_and_the_deadline_still_comes():
    """Packets every 5 ms while an ack is due in 50 ms: one timer for the deadline (not one per frame),
    every frame in order, then the timeout at the deadline."""
    async def go():
        q = Inbox()
        loop = asyncio.get_running_loop()
        armed = []
        call_at = loop.call_at
        loop.call_at = lambda *a, **kw: armed.append(a[1]) or call_at(*a, **kw)  # (this loop only)
        deadline = loop.time() + 0.05
        for k in range(5):
            loop.call_later(0.005 * (k + 1), q.put_nowait, {"k": k})
        got = [(await q.next_frame(deadline - loop.time()))["k"] for _ in range(5)]
        t0 = loop.time()
        with pytest.raises(TimeoutError):
            await q.next_frame(deadline - loop.time())
        return got, sum(cb == q._tick for cb in armed), loop.time() - t0, deadline - loop.time()

    got, n_armed, waited, left = run(go())
    assert got == [0, 1, 2, 3, 4] and n_armed == 1 and waited > 0.005 and left < 0.005


def test_a_tick_left_behind_by_a_moved_deadline_is_a_spurious_timeout_and_is_skipped_in_a_group():
    async def go():
        q = Inbox()
        with pytest.raises(TimeoutError):
            await q.next_frame(0.01)  # its tick came
        q._arm(0.0)  # a timer that fires while the inbox is empty: a tick waits in it
        await asyncio.sleep(0.01)
        q.put_nowait({"k": 1})
        q.put_nowait({"k": 2})
        with pytest.raises(TimeoutError):  # the stale tick: the caller only checks what is due
            await q.next_frame(None)
        first = await q.next_frame(None)
        q._arm(0.0)
        await asyncio.sleep(0.01)  # (a tick is put only into an empty inbox: here there is a frame)
        return first, q.waiting_frame(), q.waiting_frame()

    first, second, none = run(go())
    assert first == {"k": 1} and second == {"k": 2} and none is None


def test_the_group_of_waiting_frames_skips_ticks():
    from kneetrack.service.live.ingest import TICK

    q = Inbox()
    for item in (TICK, {"k": 1}, TICK, {"k": 2}):
        q.put_nowait(item)
    assert [q.waiting_frame(), q.waiting_frame(), q.waiting_frame()] == [{"k": 1}, {"k": 2}, None]
