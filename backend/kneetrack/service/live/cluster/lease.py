"""Ownership leases in Redis: which server process holds a live session.

Key ``<namespace>:live:<sid>:owner`` = the holder's process id, set with ``SET NX PX`` and
renewed by compare-and-pexpire, released by compare-and-delete (Lua scripts: a process never
extends or deletes a lease another process took after its own expired).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable

log = logging.getLogger(__name__)

_RENEW = """
if redis.call('get', KEYS[1]) == ARGV[1] then return redis.call('pexpire', KEYS[1], ARGV[2]) end
return 0
"""
_RELEASE = """
if redis.call('get', KEYS[1]) == ARGV[1] then return redis.call('del', KEYS[1]) end
return 0
"""


class Leases:
    """The leases one process holds, renewed every ``lease_s / 3`` by :meth:`run`.

    Args:
        redis: a ``redis.asyncio.Redis`` client (``decode_responses=True``).
        namespace: the deployment's key prefix (``Settings.broker_namespace``).
        owner_id: this process's random id.
        lease_s: how long a lease lasts without renewal (``Settings.live_lease_s``).
        on_lost: called (awaited) with a session id whose lease a renewal found lost.
    """

    def __init__(self, redis, namespace: str, owner_id: str, lease_s: float,
                 on_lost: Callable[[int], Awaitable[None]] | None = None):
        self.redis = redis
        self.namespace = namespace
        self.owner_id = owner_id
        self.lease_ms = int(round(lease_s * 1000))
        self.on_lost = on_lost
        self.held: set[int] = set()
        self._renew = redis.register_script(_RENEW)
        self._release = redis.register_script(_RELEASE)

    @property
    def renew_interval_s(self) -> float:
        return self.lease_ms / 3000.0

    def key(self, session_id: int) -> str:
        return f"{self.namespace}:live:{session_id}:owner"

    async def acquire(self, session_id: int) -> bool:
        """Take the session's lease if no process holds it (True also if this one already does)."""
        if session_id in self.held:
            return True
        if await self.redis.set(self.key(session_id), self.owner_id, nx=True, px=self.lease_ms):
            self.held.add(session_id)
            return True
        if await self.owner(session_id) == self.owner_id:  # ours, e.g. taken just before a restart of the set
            self.held.add(session_id)
            return await self.renew(session_id)
        return False

    async def renew(self, session_id: int) -> bool:
        """Extend the lease if this process still holds it; False (and forgotten) if it was lost."""
        ok = bool(await self._renew(keys=[self.key(session_id)], args=[self.owner_id, self.lease_ms]))
        if not ok:
            self.held.discard(session_id)
        return ok

    async def release(self, session_id: int) -> None:
        """Give the lease up (only if this process holds it)."""
        self.held.discard(session_id)
        await self._release(keys=[self.key(session_id)], args=[self.owner_id])

    async def owner(self, session_id: int) -> str | None:
        """The id of the process holding the session's lease (None: nobody)."""
        return await self.redis.get(self.key(session_id))

    async def renew_all(self) -> list[int]:
        """Renew every held lease at once -> the session ids whose lease was lost."""
        sids = sorted(self.held)
        if not sids:
            return []
        async with self.redis.pipeline(transaction=False) as pipe:
            for sid in sids:
                await self._renew(keys=[self.key(sid)], args=[self.owner_id, self.lease_ms], client=pipe)
            results = await pipe.execute(raise_on_error=False)
        lost = [sid for sid, ok in zip(sids, results) if ok != 1 and sid in self.held]
        for sid in lost:
            self.held.discard(sid)
        return lost

    async def run(self) -> None:
        """Renew the held leases every third of the lease until cancelled; a lost one is reported
        to ``on_lost``. A Redis outage counts as losing them once it outlasts the lease."""
        loop = asyncio.get_running_loop()
        last_ok = loop.time()
        while True:
            await asyncio.sleep(self.renew_interval_s)
            try:
                lost = await self.renew_all()
                last_ok = loop.time()
            except Exception as exc:  # Redis unreachable: the leases expire on their own
                log.warning("renewing live session leases failed: %s", exc)
                if loop.time() - last_ok < self.lease_ms / 1000.0:
                    continue
                lost, self.held = sorted(self.held), set()
            for sid in lost:
                log.warning("lost the lease of live session %s to another process", sid)
                if self.on_lost is not None:
                    try:
                        await self.on_lost(sid)
                    except Exception:
                        log.exception("dropping live session %s after its lease was lost", sid)
