"""The gateway side: ``WS /ws/sessions/{id}/ingest``.

A receiver task reads frames into a small bounded queue (back-pressure to the
gateway, never dropping); the handler takes them in order, puts packets through
the :class:`~kneetrack.service.live.session.Sequencer`, appends them to the raw
store, acks, and only then hands them to the phase machine/estimator.
"""

from __future__ import annotations

import asyncio
import logging
import random
import time
from typing import Protocol

from starlette.websockets import WebSocket, WebSocketDisconnect

from kneetrack.service.live import protocol as P
from kneetrack.service.live.flood import CLOSE_POLICY, InvalidFrames
from kneetrack.service.live.session import LiveSession
from kneetrack.service.live.status_message import Status

log = logging.getLogger(__name__)

INBOX_FRAMES = 64
MAX_GROUP_FRAMES = 64  # frames handled as one group when the server is behind
ACK_INTERVAL_S = 0.05  # acks are cumulative: at most ~20 per second, and always within 50 ms
CLOSE_REPLACED = 4409
CLOSE_MOVED = 1012  # "service restart": the session moved to another server process, reconnect
MOVED_REASON = "this session moved to another server process; reconnect"
CLOSE_PROTOCOL = 4400
CLOSE_HELLO_TIMEOUT = 4408
HELLO_TIMEOUT_S = 10.0  # a socket is a gateway only after a valid hello, which must come this soon


CLOSE_TOKEN_ENDED = 4401  # the token was revoked or expired while streaming (as a refused handshake)


class _Closed(Exception):
    pass


class Recheck(Protocol):
    """The socket's credentials, checked again now and then (``auth.access.SocketRecheck``)."""

    interval_s: float

    async def problem(self) -> str | None: ...


async def _receiver(ws: WebSocket, inbox: asyncio.Queue) -> None:
    try:
        while True:
            msg = await ws.receive()
            await inbox.put(msg)
            if msg["type"] == "websocket.disconnect":
                return
    except (WebSocketDisconnect, RuntimeError):
        await inbox.put({"type": "websocket.disconnect"})


TIMER_SLACK_S = 0.001  # an armed wake-up this much after a new deadline is kept (uvloop's timers: 1 ms)
TICK = {"type": "kneetrack.tick"}  # an inbox's wake-up at a deadline (never a client's frame)


class Inbox(asyncio.Queue):
    """A connection's received frames, and the wait for the next one or a deadline (the next ack or
    expiry). Per packet this is the hot path. ``asyncio.wait_for`` wrapped each get in a new Task
    (Python < 3.12); ``asyncio.timeout``, used next, still made and cancelled two timer handles per
    packet, ~7 % of the loop's CPU at 20 sessions (py-spy). Here a deadline arms one timer, kept while
    frames come sooner (an ack is due every 50 ms, packets come every 20 ms); when it fires on an
    empty inbox it puts :data:`TICK`, which the wait turns into ``TimeoutError``. A tick that comes
    after its deadline moved (a spurious timeout) only makes the caller check what is due."""

    def __init__(self, maxsize: int = 0):
        super().__init__(maxsize)
        self._timer: asyncio.TimerHandle | None = None
        self._timer_at = 0.0

    def _tick(self) -> None:
        self._timer = None
        if self.empty():
            self.put_nowait(TICK)

    def _arm(self, timeout: float) -> None:
        loop = asyncio.get_running_loop()
        at = loop.time() + timeout
        if self._timer is not None:
            if self._timer_at <= at + TIMER_SLACK_S:  # one armed no later (within the loop's 1 ms resolution)
                return
            self._timer.cancel()
        self._timer, self._timer_at = loop.call_at(at, self._tick), at

    async def next_frame(self, timeout: float | None) -> dict:
        """The next frame, or TimeoutError after ``timeout`` s. As with ``wait_for``, a timeout
        already reached (<= 0) wins over a waiting frame: a due expiry or ack is not put off by a
        busy inbox."""
        if timeout is not None and timeout <= 0:
            raise TimeoutError
        if self.empty() and timeout is not None:
            self._arm(timeout)
        msg = self.get_nowait() if not self.empty() else await self.get()
        if msg is TICK:
            raise TimeoutError
        return msg

    def waiting_frame(self) -> dict | None:
        """A frame already waiting (ticks skipped), else None."""
        while not self.empty():
            msg = self.get_nowait()
            if msg is not TICK:
                return msg
        return None

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None


class IngestConnection:
    """One gateway connection to one live session."""

    def __init__(self, ws: WebSocket, sess: LiveSession, *, hello_timeout_s: float = HELLO_TIMEOUT_S,
                 recheck: Recheck | None = None):
        self.ws = ws
        self.sess = sess
        self.hello_timeout_s = hello_timeout_s
        self.recheck = recheck
        self.invalid = InvalidFrames()  # too many invalid frames too fast: closed (1008)
        self.hello: P.Hello | None = None
        self._last_ack = 0.0
        self._ack_due: float | None = None  # an ack owed since then

    async def send(self, text: str) -> None:
        try:
            await self.ws.send_text(text)
        except (WebSocketDisconnect, RuntimeError, OSError):
            raise _Closed() from None

    async def refuse(self, error: str) -> None:
        """Answer an invalid frame with its ``error``; the one too many closes the socket (1008)."""
        await self.send(error)
        reason = self.invalid.add()
        if reason is not None:
            await self.send(InvalidFrames.fatal_message(reason))
            await self._close(CLOSE_POLICY, reason)
            raise _Closed()

    async def run(self) -> None:
        inbox = Inbox(INBOX_FRAMES)
        receiver = asyncio.create_task(_receiver(self.ws, inbox))
        serve = asyncio.create_task(self._serve(inbox))
        tasks = [serve] + ([asyncio.create_task(self._watch_token())] if self.recheck is not None else [])
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in (*tasks, receiver):
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            inbox.close()
            await self.sess.detach_gateway(self)
        if not serve.cancelled() and serve.exception() is not None:
            raise serve.exception()

    async def _serve(self, inbox: Inbox) -> None:
        try:
            hello = await self._first_hello(inbox)
            if hello is not None:  # the socket is the session's gateway from its valid hello on
                await self.sess.attach_gateway(self)
                await self._accept(hello)
                await self._loop(inbox)
        except _Closed:
            pass

    async def _watch_token(self) -> None:
        """Returns (ending the connection) once the token that let the socket in is revoked or expired."""
        # The first check at a random point of the interval: sockets opened together (a row of
        # treadmills, a server restart) would otherwise all re-check at once, every interval (a
        # burst of database reads through the thread pool that delayed every session's angles).
        wait_s = random.uniform(0.0, self.recheck.interval_s)
        while True:
            await asyncio.sleep(wait_s)
            wait_s = self.recheck.interval_s
            try:
                problem = await self.recheck.problem()
            except Exception:  # the database hiccuped: the stream goes on, checked again next time
                log.exception("re-checking the ingest token of session %s failed", self.sess.session_id)
                continue
            if problem is not None:
                try:
                    await self.send(P.error_message("token_ended", problem[0].upper() + problem[1:] + ".", fatal=True))
                except _Closed:
                    pass
                await self._close(CLOSE_TOKEN_ENDED, problem[:120])
                return

    async def _first_hello(self, inbox: Inbox) -> P.Hello | None:
        """Answer frames until a valid hello (-> it) or a disconnect (-> None); close the socket
        (4408) when none comes within ``hello_timeout_s``. Touches nothing of the session."""
        deadline = time.monotonic() + self.hello_timeout_s
        while True:
            try:
                msg = await asyncio.wait_for(inbox.get(), max(0.0, deadline - time.monotonic()))
            except (asyncio.TimeoutError, TimeoutError):
                reason = f"no valid hello within {self.hello_timeout_s:g} s of connecting"
                await self.send(P.error_message("hello_timeout", reason + "; send a 'hello' first.", fatal=True))
                await self._close(CLOSE_HELLO_TIMEOUT, reason)
                raise _Closed() from None
            if msg["type"] == "websocket.disconnect":
                return None
            try:
                item = (P.parse_binary_samples(msg["bytes"], None) if msg.get("bytes") is not None
                        else P.parse_ingest_text(msg.get("text") or "", None))
            except P.ProtocolError as exc:
                await self.refuse(P.error_message(exc.code, str(exc), seq=exc.seq))
                continue
            if isinstance(item, P.Hello):
                await self._check_hello(item)
                return item
            await self.send(P.dumps({"type": "bye", "last_seq": self.sess.acked,  # (samples need a hello)
                                     "n_samples": self.sess.store.n_samples}))
            await self._close(1000, "")
            return None

    async def _close(self, code: int, reason: str) -> None:
        try:
            await self.ws.close(code=code, reason=reason)
        except (WebSocketDisconnect, RuntimeError, OSError):  # already gone
            pass

    async def replaced(self) -> None:
        """Another connection took over the session (a reconnecting gateway replaces a half-dead one)."""
        await self.close(CLOSE_REPLACED, "another gateway connection took over this session")

    async def close(self, code: int, reason: str) -> None:
        try:
            await self.ws.send_text(P.error_message("moved" if code == CLOSE_MOVED else "replaced", reason, fatal=True))
            await self.ws.close(code=code, reason=reason[:120])
        except Exception:  # already gone
            pass

    async def _loop(self, inbox: Inbox) -> None:
        """Frames waiting in the inbox are taken together: a server that falls behind processes
        bigger groups (one estimator step, one angle message, one ack), so it catches up."""
        sess = self.sess
        while sess.is_gateway(self):
            timeout = self._timeout(time.monotonic())
            try:
                msg = await inbox.next_frame(timeout)
            except (asyncio.TimeoutError, TimeoutError):
                await self._expire(force=False)
                await self._send_ack_if_due()
                continue
            msgs = [msg]
            while len(msgs) < MAX_GROUP_FRAMES and (more := inbox.waiting_frame()) is not None:
                msgs.append(more)
            batches: list[P.SampleBatch] = []
            for msg in msgs:
                if msg["type"] == "websocket.disconnect":
                    await self._samples(batches)
                    return
                try:
                    if msg.get("bytes") is not None:
                        item = P.parse_binary_samples(msg["bytes"], self.hello)
                    else:
                        item = P.parse_ingest_text(msg.get("text") or "", self.hello)
                except P.ProtocolError as exc:
                    await self._samples(batches)
                    batches = []
                    await self.refuse(P.error_message(exc.code, str(exc), seq=exc.seq))
                    continue
                if isinstance(item, P.SampleBatch):
                    batches.append(item)
                    continue
                if isinstance(item, Status):  # the sensors' battery, signal, rate: to the viewers
                    sess.set_status(item)
                    continue
                await self._samples(batches)
                batches = []
                if not sess.is_gateway(self):
                    return
                if isinstance(item, P.Hello):
                    await self._hello(item)
                else:  # Bye: everything held is final
                    await self._expire(force=True)
                    await self._send_ack_if_due(force=True)
                    await self.send(P.dumps({"type": "bye", "last_seq": sess.acked,
                                             "n_samples": sess.store.n_samples}))
                    await self.ws.close(code=1000)
                    return
            if not sess.is_gateway(self):
                return
            await self._samples(batches)

    def _timeout(self, now: float) -> float | None:
        waits = [w for w in (self.sess.time_to_expiry(now),
                             None if self._ack_due is None else max(0.0, self._ack_due - now)) if w is not None]
        return min(waits) if waits else None

    async def _send_ack_if_due(self, *, force: bool = False) -> None:
        if self._ack_due is not None and (force or time.monotonic() >= self._ack_due):
            await self._send_ack()

    async def _send_ack(self, *, duplicate: bool = False) -> None:
        self._ack_due = None
        self._last_ack = time.monotonic()
        await self.send(self._ack(duplicate=duplicate))

    async def _check_hello(self, hello: P.Hello) -> None:
        try:
            self.sess.check_hello(hello)
        except P.ProtocolError as exc:
            await self.send(P.error_message(exc.code, str(exc), fatal=True))
            await self.ws.close(code=CLOSE_PROTOCOL)
            raise _Closed() from None

    async def _hello(self, hello: P.Hello) -> None:
        await self._check_hello(hello)
        await self._accept(hello)

    async def _accept(self, hello: P.Hello) -> None:
        self.hello = hello
        sess = self.sess
        await sess.accept_hello(hello)
        acked = sess.acked
        await self.send(P.dumps({"type": "welcome", "session_id": sess.session_id, "last_seq": acked,
                                 "resume_from_seq": None if acked is None else acked + 1,
                                 "n_samples": sess.store.n_samples, "t_s": sess.store.last_t_s, "phase": sess.phase}))

    async def _samples(self, batches: list[P.SampleBatch]) -> None:
        if not batches:
            return
        async with self.sess.packets():
            ready, gaps, duplicate, refused = [], [], False, []
            now = time.monotonic()
            for batch in batches:
                try:
                    r, g, d = self.sess.offer(batch, now)
                except P.ProtocolError as exc:  # claims too much: refused, nothing moved
                    refused.append(P.error_message(exc.code, str(exc), seq=exc.seq))
                    continue
                if g:  # a gap is recorded between the packets it separates
                    await self._deliver(ready, [], ack=False)
                    ready = []
                    gaps += g
                    await self._deliver([], g, ack=False)
                ready += r
                duplicate = duplicate or d
            await self._deliver(ready, [], ack=True, duplicate=duplicate, had_gap=bool(gaps))
            for msg in refused:
                await self.refuse(msg)

    async def _expire(self, *, force: bool) -> None:
        async with self.sess.packets():
            ready, gaps = self.sess.expire(time.monotonic(), force=force)
            await self._deliver(ready, gaps, ack=bool(ready or gaps))

    async def _deliver(self, ready: list[P.SampleBatch], gaps: list[tuple], *, ack: bool,
                       duplicate: bool = False, had_gap: bool = False) -> None:
        """Store (gaps first), process, then ack: storage always happens before processing."""
        stored, refused = self._store(ready, gaps)
        if stored:  # before any await: a closing socket cannot leave a stored packet unprocessed
            try:
                self.sess.process_many(stored)
            except Exception as exc:  # a processing bug must not stop storage
                log.exception("live processing failed for session %s", self.sess.session_id)
                self.sess.publish(P.error_message("processing_failed", f"live processing failed ({exc}); "
                                                  "samples are still being stored."))
        if self.sess.abandoned:  # the lease was lost meanwhile (the hub closes us with 1012 soon): not the
            # gateway's fault, so its packets in flight must not count as invalid frames (1008, no reconnect)
            await self.close(CLOSE_MOVED, MOVED_REASON)
            raise _Closed()
        for g in gaps:
            await self.send(P.dumps({"type": "gap", "first_missing_seq": g[0], "last_missing_seq": g[1]}))
        for msg in refused:
            await self.refuse(msg)
        if not ack:
            return
        now = time.monotonic()
        if duplicate or gaps or had_gap or refused or now - self._last_ack >= ACK_INTERVAL_S:
            await self._send_ack(duplicate=duplicate)
        elif self._ack_due is None:
            self._ack_due = self._last_ack + ACK_INTERVAL_S

    def _store(self, ready: list[P.SampleBatch], gaps: list[tuple]) -> tuple[list[P.SampleBatch], list[str]]:
        """Gaps are recorded before the packets that follow them. -> (stored batches, refusals)."""
        sess = self.sess
        for first, last in gaps:
            sess.record_gap(first, last)
        stored, refused = [], []
        for b in ready:
            err = sess.store_batch(b)
            if err is None:
                stored.append(b)
            else:
                refused.append(err)
        return stored, refused

    def _ack(self, *, duplicate: bool = False) -> str:
        msg = {"type": "ack", "seq": self.sess.acked, "n_samples": self.sess.store.n_samples}
        if duplicate:
            msg["duplicate"] = True
        return P.dumps(msg)


async def handle_ingest(ws: WebSocket, sess: LiveSession, *, hello_timeout_s: float = HELLO_TIMEOUT_S,
                        recheck: Recheck | None = None) -> None:
    """Serve one gateway connection (the socket is already accepted); with ``recheck``, it is closed
    (4401) when its token is revoked or expires."""
    await IngestConnection(ws, sess, hello_timeout_s=hello_timeout_s, recheck=recheck).run()
