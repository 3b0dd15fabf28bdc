"""Two live hubs (as two server processes would hold them) on one data folder and one Redis
namespace: requests and viewers reach the owner, a gateway's handover, a lost lease."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from kneetrack.service.live import protocol as P
from kneetrack.service.live.cluster import Cluster
from kneetrack.service.live.hub import LiveHub
from kneetrack.service.live.ingest import CLOSE_MOVED, CLOSE_REPLACED
from kneetrack.service.live.phases import PhaseConflict

from .conftest import aioredis

LEASE_S = 0.9


class FakeGateway:
    """A gateway connection as the session sees it: told when it must go."""

    def __init__(self):
        self.closed_with: tuple[int, str] | None = None

    async def replaced(self) -> None:
        self.closed_with = (CLOSE_REPLACED, "replaced")

    async def close(self, code: int, reason: str) -> None:
        self.closed_with = (code, reason)


async def _hubs(tmp_path, namespace):
    hubs = []
    for name in ("a", "b"):
        hub = LiveHub(data_dir=tmp_path, cluster=Cluster(aioredis(), namespace, LEASE_S, process_id=name))
        await hub.start()
        hubs.append(hub)
    return hubs


async def _wait(pred, timeout_s: float = 5.0):
    deadline = asyncio.get_running_loop().time() + timeout_s
    while not pred():
        assert asyncio.get_running_loop().time() < deadline, "timed out"
        await asyncio.sleep(0.02)


def test_requests_and_viewers_reach_the_owner(tmp_path, namespace):
    async def main():
        a, b = await _hubs(tmp_path, namespace)
        assert (await a.live_snapshot(1))["phase"] == "idle" and a.cluster.owns(1)
        async with a.use(1) as sess:  # the sensors are connected to a (Still needs them)
            await sess.attach_gateway(FakeGateway())
        viewer = await b.open_viewer(1)  # on b, the session held by a
        assert json.loads(viewer.queue.get_nowait())["type"] == "phase"
        snap = await b.request_phase(1, "still")
        assert snap["phase"] == "still" and not b.cluster.owns(1)
        with pytest.raises(PhaseConflict):
            await b.request_phase(1, "accept")  # nothing to accept: a's 409, raised on b
        msg = json.loads(await asyncio.wait_for(viewer.queue.get(), 5))
        if msg.get("phase") == "idle":  # (the sensors' connection, published by a before the request)
            msg = json.loads(await asyncio.wait_for(viewer.queue.get(), 5))
        assert msg["type"] == "phase" and msg["phase"] == "still"  # published by a, delivered by b
        assert a.n_viewers(1) == 0 and b.n_viewers(1) == 1
        await b.close_viewer(1, viewer)
        await a.close()
        await b.close()

    asyncio.run(main())


def test_a_gateway_at_another_process_takes_the_session_over(tmp_path, namespace):
    async def main():
        a, b = await _hubs(tmp_path, namespace)
        async with a.use(2) as sess:
            gateway = FakeGateway()
            await sess.attach_gateway(gateway)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        async with b.gateway_session(2) as sess_b:
            took_s = loop.time() - t0
            assert b.cluster.owns(2) and not a.cluster.owns(2) and 2 not in a._sessions
            assert gateway.closed_with[0] == CLOSE_REPLACED  # a's gateway socket was closed
            assert sess_b.phase == "idle"
        assert took_s < LEASE_S  # a live owner lets go at once: no lease to wait out
        await a.close()
        await b.close()

    asyncio.run(main())


def test_a_lost_lease_drops_the_session_without_writing(tmp_path, namespace):
    async def main():
        a, b = await _hubs(tmp_path, namespace)
        async with a.use(3) as sess:
            gateway = FakeGateway()
            await sess.attach_gateway(gateway)
        await a.request_phase(3, "still")
        redis = aioredis()
        await redis.set(a.cluster.leases.key(3), "intruder", px=60_000)  # as if a had stalled past its lease
        await _wait(lambda: 3 not in a._sessions)
        assert sess.abandoned and gateway.closed_with[0] == CLOSE_MOVED  # told to reconnect elsewhere
        state_before = (tmp_path / "live" / "session-3" / "state.json").read_text()
        sess.set_phase(sess.phase, "written by a process that lost its lease")
        refused = sess.store_batch(P.SampleBatch(0, np.array([0.0, 0.01]), np.zeros((2, 12))))
        assert json.loads(refused)["code"] == "moved" and not (tmp_path / "live" / "session-3" / "stream.bin").exists()
        await asyncio.sleep(0.2)
        assert (tmp_path / "live" / "session-3" / "state.json").read_text() == state_before
        await redis.delete(a.cluster.leases.key(3))
        assert (await b.live_snapshot(3))["phase"] == "idle"  # (reloaded by b; still was interrupted)
        assert b.cluster.owns(3)
        await redis.aclose()
        await a.close()
        await b.close()

    asyncio.run(main())


def test_a_viewer_gets_its_opening_before_what_is_published_meanwhile(tmp_path, namespace):
    async def main():
        a, b = await _hubs(tmp_path, namespace)
        assert (await a.live_snapshot(4))["phase"] == "idle" and a.cluster.owns(4)
        ask_owner = b._at_owner

        async def slow_owner(session_id, op, args):  # a message of the session goes out while b asks a
            a.publish(session_id, P.dumps({"type": "angle", "t": [1.0], "knee_flexion_deg": [10.0]}))
            await asyncio.sleep(0.3)  # (delivered to b's new viewer meanwhile)
            return await ask_owner(session_id, op, args)

        b._at_owner = slow_owner
        viewer = await b.open_viewer(4)
        kinds = [json.loads(viewer.queue.get_nowait())["type"] for _ in range(viewer.queue.qsize())]
        assert kinds[0] == "phase" and kinds[-1] == "angle"
        await b.close_viewer(4, viewer)
        await a.close()
        await b.close()

    asyncio.run(main())


def test_a_session_that_moved_closes_its_gateway_with_1012_and_says_so():
    from kneetrack.service.live.ingest import IngestConnection

    class FakeSocket:
        def __init__(self):
            self.sent, self.closed_with = [], None

        async def send_text(self, text):
            self.sent.append(json.loads(text))

        async def close(self, code, reason):
            self.closed_with = (code, reason)

    moved, replaced = FakeSocket(), FakeSocket()
    asyncio.run(IngestConnection(moved, None).close(CLOSE_MOVED, "this session moved to another server process"))
    asyncio.run(IngestConnection(replaced, None).replaced())
    assert moved.closed_with[0] == 1012 and moved.sent[0]["code"] == "moved" and moved.sent[0]["fatal"]
    assert replaced.closed_with[0] == 4409 and replaced.sent[0]["code"] == "replaced"


def test_a_lost_lease_drops_the_session_even_when_redis_fails_the_unsubscribe(tmp_path, namespace):
    """A process that stalled long enough to lose its lease often finds its Redis connection broken
    too: the session must still be dropped (nothing more written by this process)."""
    async def main():
        a, b = await _hubs(tmp_path, namespace)
        async with a.use(8) as sess:
            gateway = FakeGateway()
            await sess.attach_gateway(gateway)
        unsubscribe = a.cluster.bus.unsubscribe

        async def broken(channel):
            if channel == a.cluster._ctl_channel(8):
                raise ConnectionError("Connection closed by the server before write")
            await unsubscribe(channel)

        a.cluster.bus.unsubscribe = broken
        redis = aioredis()
        await redis.set(a.cluster.leases.key(8), "intruder", px=60_000)
        await _wait(lambda: 8 not in a._sessions)
        assert sess.abandoned and gateway.closed_with[0] == CLOSE_MOVED
        a.cluster.bus.unsubscribe = unsubscribe
        await redis.delete(a.cluster.leases.key(8))
        await redis.aclose()
        await a.close()
        await b.close()

    asyncio.run(main())
