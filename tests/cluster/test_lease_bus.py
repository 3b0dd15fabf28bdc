"""The pieces of the live cluster on a real Redis: leases (acquire, renew, lose, release), the bus
(other processes' viewer messages, never one's own), requests that reach the owner, the handover."""

from __future__ import annotations

import asyncio

import pytest

from kneetrack.service.live.cluster import Cluster, OwnerUnreachable, RedisBus
from kneetrack.service.live.cluster.lease import Leases
from kneetrack.service.live.phases import PhaseConflict

from .conftest import aioredis


def test_lease_acquire_renew_release(namespace):
    async def main():
        ra, rb = aioredis(), aioredis()
        a, b = Leases(ra, namespace, "proc-a", 2.0), Leases(rb, namespace, "proc-b", 2.0)
        assert await a.acquire(7)
        assert not await b.acquire(7)  # held by a
        assert await b.owner(7) == "proc-a"
        assert await a.renew(7)
        assert not await b.renew(7) and 7 not in b.held  # b never had it: no renewal on its behalf
        await b.release(7)  # compare-and-delete: b cannot remove a's lease
        assert await a.owner(7) == "proc-a"
        ttl_ms = await ra.pttl(a.key(7))
        assert 1000 < ttl_ms <= 2000
        await a.release(7)
        assert await a.owner(7) is None
        assert await b.acquire(7)
        await ra.aclose()
        await rb.aclose()

    asyncio.run(main())


def test_a_lost_lease_is_reported_and_not_renewed(namespace):
    async def main():
        ra, rb = aioredis(), aioredis()
        lost: list[int] = []

        async def on_lost(sid):
            lost.append(sid)

        a = Leases(ra, namespace, "proc-a", 0.6, on_lost=on_lost)
        b = Leases(rb, namespace, "proc-b", 0.6)
        assert await a.acquire(1) and await a.acquire(2)
        renewer = asyncio.create_task(a.run())
        await asyncio.sleep(1.0)  # renewed meanwhile: still a's
        assert await b.owner(1) == "proc-a" and await b.owner(2) == "proc-a"
        await rb.set(a.key(2), "proc-b", px=5000)  # as if a's lease had expired and b had taken it
        await asyncio.sleep(0.5)
        assert lost == [2] and a.held == {1}
        assert await b.owner(2) == "proc-b"  # a's renewal did not touch b's lease
        renewer.cancel()
        await asyncio.sleep(0.8)  # no renewals: a's lease on 1 expires by itself
        assert await b.owner(1) is None
        await ra.aclose()
        await rb.aclose()

    asyncio.run(main())


def test_bus_delivers_other_processes_messages_of_watched_sessions(namespace):
    async def main():
        got_a, got_b = [], []
        ra, rb = aioredis(), aioredis()
        bus_a = RedisBus(ra, namespace, "proc-a", lambda sid, m: got_a.append((sid, m)))
        bus_b = RedisBus(rb, namespace, "proc-b", lambda sid, m: got_b.append((sid, m)))
        await bus_a.start(f"{namespace}:reply:a", lambda d: None)
        await bus_b.start(f"{namespace}:reply:b", lambda d: None)
        await bus_a.watch(1)
        await bus_b.watch(1)
        for i in range(100):
            bus_a.publish(1, f'{{"type":"angle","i":{i}}}')
        bus_a.publish(2, "not watched by b")
        for _ in range(100):
            if len(got_b) >= 100:
                break
            await asyncio.sleep(0.02)
        assert got_b == [(1, f'{{"type":"angle","i":{i}}}') for i in range(100)]  # all, in order
        assert got_a == []  # a's own messages are not handed back to a
        await bus_b.unwatch(1)
        bus_a.publish(1, "after unwatch")
        await asyncio.sleep(0.2)
        assert len(got_b) == 100
        await bus_a.close()
        await bus_b.close()
        await ra.aclose()
        await rb.aclose()

    asyncio.run(main())


class FakeHub:
    """What a Cluster needs from its hub: running a request for a session it holds."""

    def __init__(self, name: str):
        self.name = name
        self.cluster: Cluster | None = None
        self.ran: list[tuple[int, str]] = []
        self.dropped: list[int] = []

    async def run_here(self, sid: int, op: str, args: dict):
        self.ran.append((sid, op))
        if op == "handover":
            await self.cluster.release(sid)
            return None
        if args.get("phase") == "accept":
            raise PhaseConflict("nothing to accept yet")
        return {"by": self.name, "op": op, **args}

    async def drop(self, sid: int) -> None:
        self.dropped.append(sid)

    async def join(self, namespace: str, lease_s: float) -> Cluster:
        self.cluster = Cluster(aioredis(), namespace, lease_s, process_id=self.name)
        await self.cluster.start(lambda sid, m: None, self.run_here, self.drop)
        return self.cluster


def test_requests_reach_the_owner_and_the_gateway_takes_over(namespace):
    async def main():
        hub_a, hub_b = FakeHub("a"), FakeHub("b")
        a, b = await hub_a.join(namespace, 1.5), await hub_b.join(namespace, 1.5)
        assert await a.claim(5)
        answer = await b.at_owner(5, "phase", {"phase": "still"}, run_here=lambda: hub_b.run_here(5, "x", {}))
        assert answer == {"by": "a", "op": "phase", "phase": "still"}
        with pytest.raises(PhaseConflict, match="nothing to accept"):  # a 409 at the owner is a 409 here
            await b.at_owner(5, "phase", {"phase": "accept"}, run_here=lambda: hub_b.run_here(5, "x", {}))
        # nobody owns session 6: the asking process takes it and answers itself
        answer = await b.at_owner(6, "snapshot", {}, run_here=lambda: hub_b.run_here(6, "snapshot", {}))
        assert answer["by"] == "b" and b.owns(6)
        # the gateway comes to b: a hands session 5 over (lets its lease go), b holds it
        t0 = asyncio.get_running_loop().time()
        await b.take_over(5)
        took_s = asyncio.get_running_loop().time() - t0
        assert b.owns(5) and not a.owns(5) and (5, "handover") in hub_a.ran
        assert took_s < 1.0, took_s  # a live owner answers: no waiting for the lease to expire
        await a.close()
        await b.close()

    asyncio.run(main())


def test_a_dead_owners_session_is_taken_after_its_lease(namespace):
    async def main():
        hub_b = FakeHub("b")
        b = await hub_b.join(namespace, 1.0)
        dead = aioredis()
        await dead.set(f"{namespace}:live:9:owner", "dead-process", px=1000)  # nobody listens for it
        t0 = asyncio.get_running_loop().time()
        await b.take_over(9)
        waited_s = asyncio.get_running_loop().time() - t0
        assert b.owns(9)
        assert 0.5 < waited_s < 2.0, waited_s  # the rest of the dead owner's lease, not more
        # a request for a session whose owner holds its lease but never answers ends in a clear error
        await dead.set(f"{namespace}:live:10:owner", "stuck-process", px=60_000)
        with pytest.raises(OwnerUnreachable, match="try again"):
            await b.at_owner(10, "snapshot", {}, run_here=lambda: hub_b.run_here(10, "snapshot", {}))
        await dead.aclose()
        await b.close()

    asyncio.run(main())


def test_a_session_nobody_else_listens_to_goes_quiet_until_wanted(namespace):
    async def main():
        got = []
        ra, rb = aioredis(), aioredis()
        bus_a = RedisBus(ra, namespace, "proc-a", lambda sid, m: None)
        bus_b = RedisBus(rb, namespace, "proc-b", lambda sid, m: got.append(m))
        await bus_a.start(f"{namespace}:reply:a", lambda d: None)
        await bus_b.start(f"{namespace}:reply:b", lambda d: None)
        bus_a.publish(4, "heard by nobody")
        await asyncio.sleep(0.2)
        for i in range(50):
            bus_a.publish(4, f"quiet {i}")  # not even sent to Redis
        assert bus_a.n_published == 1
        await bus_b.watch(4)
        bus_a.wanted(4)  # b asked a for the opening snapshot
        bus_a.publish(4, "after wanted")
        for _ in range(100):
            if got:
                break
            await asyncio.sleep(0.02)
        assert got == ["after wanted"] and bus_a.n_published == 2
        for bus in (bus_a, bus_b):
            await bus.close()
        await ra.aclose()
        await rb.aclose()

    asyncio.run(main())
