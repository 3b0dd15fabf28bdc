"""The bus between server processes: viewer messages of a session to the processes that have
viewers for it, and any other channel (the owner's control requests and their replies).

One interface, two implementations: :class:`LocalBus` (one process: nothing leaves it, the hub's
direct delivery to its own viewers is all there is) and :class:`RedisBus` (Redis pub/sub: one
subscriber connection per process, publishing pipelined by one task so the live path never waits).
A viewer message on ``<namespace>:live:<sid>:out`` is ``<origin process id>\\n<message>``; a process
skips its own. A session nobody else listens to (``PUBLISH`` reached no one) goes quiet: its messages
stay in the process until another process asks for its opening snapshot (:meth:`Bus.wanted`), or
``QUIET_S`` later.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import Protocol

log = logging.getLogger(__name__)

QUIET_S = 2.0  # a session whose messages reached no other process: not published for this long
OUTBOX_MESSAGES = 20_000  # published messages waiting for the publisher task (beyond: dropped, logged)
Deliver = Callable[[int, str], None]  # (session id, message) -> the process's local viewers


class Bus(Protocol):
    origin: str

    def publish(self, session_id: int, message: str) -> None:
        """A viewer message of the session, for the other processes' viewers (never blocks)."""

    async def watch(self, session_id: int) -> None:
        """Deliver the other processes' messages of the session to this one's viewers from now on."""

    async def unwatch(self, session_id: int) -> None:
        """Stop :meth:`watch`."""

    def wanted(self, session_id: int) -> None:
        """Another process has a viewer of the session now: publish its messages."""

    async def close(self) -> None: ...


class LocalBus:
    """One process: its viewers get every message directly from the hub."""

    origin = "local"

    def publish(self, session_id: int, message: str) -> None:
        pass

    async def watch(self, session_id: int) -> None:
        pass

    async def unwatch(self, session_id: int) -> None:
        pass

    def wanted(self, session_id: int) -> None:
        pass

    async def close(self) -> None:
        pass


class RedisBus:
    """Redis pub/sub. ``deliver`` is called for other processes' viewer messages of watched sessions;
    :meth:`subscribe` takes any other channel with its own handler (the control requests)."""

    def __init__(self, redis, namespace: str, origin: str, deliver: Deliver):
        self.redis = redis
        self.namespace = namespace
        self.origin = origin
        self.deliver = deliver
        self._pubsub = redis.pubsub(ignore_subscribe_messages=True)
        self._handlers: dict[str, Callable[[str], None]] = {}
        self._outbox: asyncio.Queue[tuple[int, str]] = asyncio.Queue(OUTBOX_MESSAGES)
        self._quiet_until: dict[int, float] = {}  # session id -> loop time: nobody else listens
        self._wanted_at: dict[int, float] = {}  # session id -> loop time of the last wanted()
        self._tasks: list[asyncio.Task] = []
        self._prefix = origin + "\n"
        self.n_published = self.n_delivered = self.n_dropped = 0

    def out_channel(self, session_id: int) -> str:
        return f"{self.namespace}:live:{session_id}:out"

    async def start(self, reply_channel: str, on_reply: Callable[[str], None]) -> None:
        """Subscribe to this process's own channel (replies) and start the listener and publisher."""
        await self.subscribe(reply_channel, on_reply)
        self._tasks = [asyncio.create_task(self._listen()), asyncio.create_task(self._publisher())]

    # ------------------------------------------------------------------ channels
    async def subscribe(self, channel: str, handler: Callable[[str], None]) -> None:
        first = channel not in self._handlers
        self._handlers[channel] = handler
        if first:
            await self._pubsub.subscribe(channel)

    async def unsubscribe(self, channel: str) -> None:
        if self._handlers.pop(channel, None) is not None:
            await self._pubsub.unsubscribe(channel)

    async def send(self, channel: str, text: str) -> int:
        """Publish now -> how many processes received it."""
        return await self.redis.publish(channel, text)

    # ------------------------------------------------------------------ viewer messages
    def publish(self, session_id: int, message: str) -> None:
        quiet = self._quiet_until.get(session_id)
        if quiet is not None:
            if quiet > asyncio.get_running_loop().time():
                return
            del self._quiet_until[session_id]
        try:
            self._outbox.put_nowait((session_id, self._prefix + message))
        except asyncio.QueueFull:
            self.n_dropped += 1
            if self.n_dropped in (1, 100) or self.n_dropped % 10_000 == 0:
                log.warning("the live bus is behind: %d viewer message(s) not published", self.n_dropped)

    def wanted(self, session_id: int) -> None:
        self._quiet_until.pop(session_id, None)
        self._wanted_at[session_id] = asyncio.get_running_loop().time()

    async def watch(self, session_id: int) -> None:
        await self.subscribe(self.out_channel(session_id), lambda data, sid=session_id: self._on_out(sid, data))

    async def unwatch(self, session_id: int) -> None:
        await self.unsubscribe(self.out_channel(session_id))

    def _on_out(self, session_id: int, data: str) -> None:
        origin, _, message = data.partition("\n")
        if origin != self.origin:
            self.n_delivered += 1
            self.deliver(session_id, message)

    # ------------------------------------------------------------------ tasks
    async def _publisher(self) -> None:
        while True:
            batch = [await self._outbox.get()]
            while not self._outbox.empty() and len(batch) < 500:
                batch.append(self._outbox.get_nowait())
            sent_at = asyncio.get_running_loop().time()
            try:
                async with self.redis.pipeline(transaction=False) as pipe:
                    for sid, data in batch:
                        pipe.publish(self.out_channel(sid), data)
                    receivers = await pipe.execute()
                self.n_published += len(batch)
                heard = {sid for (sid, _), n in zip(batch, receivers) if n}
                until = asyncio.get_running_loop().time() + QUIET_S
                for sid in {sid for sid, _ in batch} - heard:
                    if self._wanted_at.get(sid, -1.0) < sent_at:  # (not wanted while this batch was out)
                        self._quiet_until.setdefault(sid, until)
            except Exception as exc:  # Redis away: these are lost for remote viewers, storage is not affected
                log.warning("publishing %d live message(s) failed: %s", len(batch), exc)
                await asyncio.sleep(0.5)

    async def _listen(self) -> None:
        while True:
            try:
                msg = await self._pubsub.get_message(timeout=1.0)
            except asyncio.CancelledError:
                raise
            except Exception as exc:
                log.warning("the live bus's subscriber failed: %s; retrying", exc)
                await asyncio.sleep(0.5)
                continue
            if msg is None or msg.get("type") != "message":
                continue
            handler = self._handlers.get(msg["channel"])
            if handler is not None:
                try:
                    handler(msg["data"])
                except Exception:
                    log.exception("handling a message on %s", msg["channel"])

    async def close(self) -> None:
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        try:
            await self._pubsub.aclose()
        except Exception:  # already gone
            pass
