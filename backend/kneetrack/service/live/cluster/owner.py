"""Live sessions across several server processes: who owns a session, and requests that reach it.

A :class:`Cluster` is one process's member of the deployment (created only when
``Settings.broker_url`` is set). It holds the process's leases (:mod:`.lease`), its bus
(:mod:`.bus`), and the control channel ``<namespace>:live:<sid>:ctl`` the owner of a session
listens on. A request for a session this process does not own is published there with this
process's reply channel; the owner runs it (:meth:`LiveHub.run_here`) and publishes the answer back.
Nobody owning the session: the asking process takes the lease and runs it itself.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
import uuid
from collections.abc import Awaitable, Callable
from typing import Any

from kneetrack.service.errors import ServiceError
from kneetrack.service.live.cluster.bus import Deliver, RedisBus
from kneetrack.service.live.cluster.lease import Leases
from kneetrack.service.live.phases import PhaseConflict

log = logging.getLogger(__name__)

MARGIN_S = 1.0  # beyond the lease: how long a request waits for a dead owner's lease to expire
REPLY_TIMEOUT_S = 60.0  # an owner that holds its lease but does not answer (a long Stop, a stuck loop)
RETRY_S = 0.05


class OwnerUnreachable(ServiceError):
    """No process could serve the session in time (its owner neither answered nor let its lease go)."""

    status_code = 503


class NotOwner(RuntimeError):
    """This process was asked to hold a session whose lease another process has."""


class Cluster:
    """One server process's part in a deployment of several (see the module doc).

    Args:
        redis: a ``redis.asyncio.Redis`` (``decode_responses=True``).
        namespace: ``Settings.broker_namespace``.
        lease_s: ``Settings.live_lease_s``.
    """

    def __init__(self, redis, namespace: str, lease_s: float, *, process_id: str | None = None):
        self.redis = redis
        self.namespace = namespace
        self.lease_s = lease_s
        self.process_id = process_id or uuid.uuid4().hex[:12]
        self.leases = Leases(redis, namespace, self.process_id, lease_s, on_lost=self._lost)
        self.bus: RedisBus | None = None
        self._ids = itertools.count(1)
        self._waiting: dict[int, asyncio.Future] = {}
        self._tasks: set[asyncio.Task] = set()
        self._renewer: asyncio.Task | None = None
        self._run_here: Callable[[int, str, dict], Awaitable[Any]] | None = None
        self._on_lost: Callable[[int], Awaitable[None]] | None = None

    @classmethod
    def from_settings(cls, settings) -> Cluster:
        import redis.asyncio as aioredis

        client = aioredis.Redis.from_url(settings.broker_url, decode_responses=True,
                                         socket_connect_timeout=5, health_check_interval=30)
        return cls(client, settings.broker_namespace, settings.live_lease_s)

    async def start(self, deliver: Deliver, run_here: Callable[[int, str, dict], Awaitable[Any]],
                    on_lost: Callable[[int], Awaitable[None]]) -> None:
        """Connect: ``deliver`` hands other processes' viewer messages to local viewers, ``run_here``
        runs a request for a session this process owns, ``on_lost`` drops a session whose lease went."""
        self._run_here, self._on_lost = run_here, on_lost
        try:
            await self.redis.ping()
        except Exception as exc:
            raise RuntimeError(f"cannot reach the broker (KNEETRACK_BROKER_URL) for live sessions: {exc}. "
                               "Start Redis, or unset KNEETRACK_BROKER_URL to run as one process.") from None
        self.bus = RedisBus(self.redis, self.namespace, self.process_id, deliver)
        await self.bus.start(self._reply_channel(self.process_id), self._on_reply)
        self._renewer = asyncio.create_task(self.leases.run())

    async def close(self) -> None:
        if self._renewer is not None:
            self._renewer.cancel()
        for task in list(self._tasks):
            task.cancel()
        for sid in sorted(self.leases.held):
            try:
                await self.release(sid)
            except Exception:  # Redis gone: the leases expire by themselves
                break
        if self.bus is not None:
            await self.bus.close()
        await self.redis.aclose()

    # ------------------------------------------------------------------ ownership
    def owns(self, session_id: int) -> bool:
        return session_id in self.leases.held

    async def claim(self, session_id: int) -> bool:
        """Take the session's lease if it is free (and listen for its requests)."""
        if self.owns(session_id):
            return True
        if not await self.leases.acquire(session_id):
            return False
        await self.bus.subscribe(self._ctl_channel(session_id), lambda data, sid=session_id: self._on_ctl(sid, data))
        return True

    async def release(self, session_id: int) -> None:
        await self.leases.release(session_id)
        await self.bus.unsubscribe(self._ctl_channel(session_id))

    async def _lost(self, session_id: int) -> None:
        # the session is dropped first: if Redis fails the unsubscribe (it does when the process stalled
        # long enough to lose the lease), this process must still stop writing the session
        try:
            if self._on_lost is not None:
                await self._on_lost(session_id)
        finally:
            await self.bus.unsubscribe(self._ctl_channel(session_id))

    async def take_over(self, session_id: int) -> None:
        """Own the session (for a gateway that connected here): the owner is asked to hand it over;
        a dead owner's lease is waited out (``lease_s`` + a margin). Raises :class:`OwnerUnreachable`."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.lease_s + MARGIN_S
        asked: str | None = None
        while not await self.claim(session_id):
            owner = await self.leases.owner(session_id)
            if owner is not None and owner != asked:  # ask each owner once; it answers when it has let go
                asked = owner
                self._spawn(self._ask(session_id, owner, "handover", {}, timeout_s=self.lease_s + MARGIN_S))
            if loop.time() > deadline:
                raise OwnerUnreachable(f"live session {session_id} is held by another server process that "
                                       "did not let it go; try again in a few seconds.")
            await asyncio.sleep(RETRY_S)

    # ------------------------------------------------------------------ requests
    async def at_owner(self, session_id: int, op: str, args: dict, run_here: Callable[[], Awaitable[Any]]) -> Any:
        """``op`` run by the session's owner -> its answer; ``run_here`` when this process owns it or
        nobody does (then this process takes the lease). A :class:`PhaseConflict` comes back as one."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.lease_s + MARGIN_S
        while True:
            if await self.claim(session_id):
                try:
                    return await run_here()
                except NotOwner:  # lost between the claim and the use: ask again
                    pass
            else:
                owner = await self.leases.owner(session_id)
                if owner is not None and owner != self.process_id:
                    reply = await self._ask(session_id, owner, op, args, timeout_s=REPLY_TIMEOUT_S)
                    if reply is not None:
                        return _unwrap(reply)
            if loop.time() > deadline:
                raise OwnerUnreachable(f"the server process holding live session {session_id} does not answer; "
                                       "try again in a few seconds.")
            await asyncio.sleep(RETRY_S)

    async def _ask(self, session_id: int, owner: str, op: str, args: dict, *, timeout_s: float) -> dict | None:
        """Publish a request to the session's owner -> its reply (None: nobody listened, the owner let
        the session go, or the lease changed hands while waiting)."""
        req_id = next(self._ids)
        fut = asyncio.get_running_loop().create_future()
        self._waiting[req_id] = fut
        try:
            text = json.dumps({"id": req_id, "op": op, "args": args, "reply": self._reply_channel(self.process_id)})
            if not await self.bus.send(self._ctl_channel(session_id), text):
                return None  # not subscribed (yet, or any more)
            loop = asyncio.get_running_loop()
            end = loop.time() + timeout_s
            while loop.time() < end:
                try:
                    reply = await asyncio.wait_for(asyncio.shield(fut), min(self.leases.renew_interval_s,
                                                                            end - loop.time()))
                except (asyncio.TimeoutError, TimeoutError):
                    if await self.leases.owner(session_id) != owner:  # died or let go meanwhile
                        return None
                    continue
                return None if reply.get("not_owner") else reply
            return None
        finally:
            self._waiting.pop(req_id, None)

    def _on_reply(self, data: str) -> None:
        reply = json.loads(data)
        fut = self._waiting.get(reply.get("id"))
        if fut is not None and not fut.done():
            fut.set_result(reply)

    def _on_ctl(self, session_id: int, data: str) -> None:
        self._spawn(self._serve(session_id, json.loads(data)))

    async def _serve(self, session_id: int, req: dict) -> None:
        out: dict[str, Any] = {"id": req.get("id")}
        try:
            if not self.owns(session_id):
                raise NotOwner()
            out["ok"] = await self._run_here(session_id, req["op"], req.get("args") or {})
        except NotOwner:
            out["not_owner"] = True
        except PhaseConflict as exc:
            out["conflict"] = str(exc)
        except Exception as exc:
            log.exception("live request %s for session %s failed", req.get("op"), session_id)
            out["error"] = f"{type(exc).__name__}: {exc}"
        try:
            await self.bus.send(req["reply"], json.dumps(out))
        except Exception as exc:  # the asker retries or times out
            log.warning("answering a live request for session %s failed: %s", session_id, exc)

    def _spawn(self, coro) -> None:
        task = asyncio.create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    def _ctl_channel(self, session_id: int) -> str:
        return f"{self.namespace}:live:{session_id}:ctl"

    def _reply_channel(self, process_id: str) -> str:
        return f"{self.namespace}:live:reply:{process_id}"


def _unwrap(reply: dict) -> Any:
    if "conflict" in reply:
        raise PhaseConflict(reply["conflict"])
    if "error" in reply:
        raise RuntimeError(f"the server process holding the session failed: {reply['error']}")
    return reply.get("ok")
