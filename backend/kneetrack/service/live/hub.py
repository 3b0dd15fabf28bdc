"""The live hub: one :class:`LiveSession` per session id and the fan-out to viewers.

Each viewer owns a bounded queue and a relay task that sends from it (websockets'
broadcast pattern). Publishing never awaits: it drops a message string into every
viewer's queue; when a queue is full the *oldest* message is dropped for that viewer
only and the viewer is told how many it missed. Storage never goes through these queues.
"""

from __future__ import annotations

import asyncio
import gc
import logging
import shutil
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from kneetrack.service.live import protocol as P
from kneetrack.service.live import strides_pool
from kneetrack.service.live.cluster import Bus, Cluster, LocalBus, NotOwner
from kneetrack.service.live.estimator import preload as preload_estimator
from kneetrack.service.live.hooks import DEFAULT_HOOKS, Hooks
from kneetrack.service.live.ingest import CLOSE_MOVED, HELLO_TIMEOUT_S, MOVED_REASON
from kneetrack.service.live.session import LiveSession
from kneetrack.service.live.state import LiveState
from kneetrack.service.live.store import StreamStore
from kneetrack.vocab import Phase

log = logging.getLogger(__name__)

VIEWER_QUEUE_MESSAGES = 256  # ~5 s of 50 Hz angle messages
IDLE_SESSIONS_KEPT = 8  # idle sessions kept loaded (the most recently used) before they are closed
LOOP_SWITCH_INTERVAL_S = 0.001


class Viewer:
    """A bounded outbox for one browser."""

    def __init__(self, maxsize: int = VIEWER_QUEUE_MESSAGES):
        self.queue: asyncio.Queue[str] = asyncio.Queue(maxsize)
        self.dropped = 0
        self._dropped_reported = 0

    def put(self, message: str) -> None:
        """Never blocks: a full queue loses its oldest message."""
        if self.queue.full():
            try:
                self.queue.get_nowait()
            except asyncio.QueueEmpty:  # pragma: no cover - single-threaded, cannot happen
                pass
            self.dropped += 1
        self.queue.put_nowait(message)

    async def next_messages(self) -> list[str]:
        """Wait for the next message; returns it preceded by a lag warning if some were dropped."""
        msg = await self.queue.get()
        out = []
        if self.dropped > self._dropped_reported:
            n = self.dropped - self._dropped_reported
            self._dropped_reported = self.dropped
            out.append(P.error_message(
                "viewer_lagging", f"this screen could not keep up; {n} message(s) were skipped "
                "(the recording itself is complete).", n_dropped=n, n_dropped_total=self.dropped))
        out.append(msg)
        return out


class LiveHub:
    """Registry of live sessions; created once per app (``app.state.live_hub``).

    Args:
        settings: the service settings (``data_dir`` is used) or None with ``data_dir`` given.
        data_dir: where live streams go (``<data_dir>/live/session-<id>/``).
        hooks: service callbacks (session lookup, storing a recording); see :class:`Hooks`.
        cluster: several server processes share the sessions (``Settings.broker_url`` set; call
            :meth:`start`): this one holds a session only while it holds its lease, and requests for
            one it does not hold go to the process that does. None: every session is in this process.
    """

    def __init__(self, settings: Any = None, *, data_dir: str | Path | None = None, hooks: Hooks | None = None,
                 viewer_queue_messages: int = VIEWER_QUEUE_MESSAGES, idle_sessions_kept: int = IDLE_SESSIONS_KEPT,
                 hello_timeout_s: float = HELLO_TIMEOUT_S, cluster: Cluster | None = None):
        base = Path(data_dir if data_dir is not None else getattr(settings, "data_dir", "./kneetrack-data"))
        self.root = base / "live"
        self.root.mkdir(parents=True, exist_ok=True)
        self.hooks = hooks or DEFAULT_HOOKS
        self.viewer_queue_messages = viewer_queue_messages
        self.idle_sessions_kept = idle_sessions_kept
        self.hello_timeout_s = hello_timeout_s  # for the ingest sockets
        self._sessions: dict[int, LiveSession] = {}  # loaded sessions, least recently used first
        self._users: dict[int, int] = {}  # how many requests and sockets are using each loaded session
        self._viewers: dict[int, set[Viewer]] = {}
        self._open_lock = asyncio.Lock()
        self.cluster = cluster
        self.bus: Bus = LocalBus()
        # Worker threads (calibration, strides, the service's processing jobs) hold the GIL for up to
        # the switch interval (5 ms by default) before the event loop gets it back: 1 ms keeps the
        # live path's latency low at a negligible cost in throughput.
        if sys.getswitchinterval() > LOOP_SWITCH_INTERVAL_S:
            sys.setswitchinterval(LOOP_SWITCH_INTERVAL_S)
        # The live estimator's compiled kernels (numba) load now, not on the loop at a first live start.
        preload_estimator()
        # The stride segmentation's helper process starts now (its imports take ~0.5 s).
        strides_pool.use_process = bool(getattr(settings, "live_strides_process", True))
        strides_pool.warm()
        # A full garbage collection of a process holding FastAPI, SQLAlchemy and numpy stalls the
        # loop for 50-130 ms (measured): freeze what exists at startup out of the collector's view.
        gc.freeze()

    async def start(self) -> None:
        """Join the other server processes (with a cluster; nothing to do without)."""
        if self.cluster is not None:
            await self.cluster.start(self._deliver_remote, self._run_here, self._drop)
            self.bus = self.cluster.bus

    async def session_exists(self, session_id: int, *, wait_s: float = 1.0) -> bool:
        """True if the service knows the session. A session created a moment ago may not be
        committed yet when its creator connects at once: ask again for up to ``wait_s``."""
        if session_id in self._sessions:
            return True
        deadline = asyncio.get_running_loop().time() + wait_s
        while True:
            if (await asyncio.to_thread(self.hooks.session_info, session_id)) is not None:
                return True
            if asyncio.get_running_loop().time() >= deadline:
                return False
            await asyncio.sleep(0.1)

    @asynccontextmanager
    async def use(self, session_id: int) -> AsyncIterator[LiveSession]:
        """The live state of a session while the block runs: loaded from disk if it is not (after a
        restart, or after it was evicted idle), never evicted while in use."""
        sess = await self._acquire(session_id)
        try:
            await sess.resume_after_restart()
            yield sess
        finally:
            if session_id in self._users:  # (gone if the session moved to another process meanwhile)
                self._users[session_id] -= 1
            await self._evict_idle()

    async def _acquire(self, session_id: int) -> LiveSession:
        if self.cluster is not None and not await self.cluster.claim(session_id):
            raise NotOwner(f"live session {session_id} is held by another server process")
        sess = self._sessions.pop(session_id, None)
        if sess is None:
            async with self._open_lock:  # evictions close under this lock: never two copies of a session
                sess = self._sessions.pop(session_id, None)
                if sess is None:
                    directory = self.root / f"session-{session_id}"
                    sess = await asyncio.to_thread(
                        LiveSession, session_id, directory, lambda m, sid=session_id: self.publish(sid, m), self.hooks)
                    info = await asyncio.to_thread(self.hooks.session_info, session_id) or {}
                    sess.db_side = info.get("side")
        self._sessions[session_id] = sess  # (re)inserted: the most recently used
        self._users[session_id] = self._users.get(session_id, 0) + 1
        return sess

    async def _evict_idle(self) -> None:
        """Close the least recently used idle sessions beyond ``idle_sessions_kept`` (state saved,
        stream file closed); the next use reloads them from their directory."""
        idle = [sid for sid, sess in self._sessions.items() if not self._users.get(sid) and sess.evictable()]
        for sid in idle[:max(0, len(idle) - self.idle_sessions_kept)]:
            async with self._open_lock:
                sess = self._sessions.get(sid)
                if sess is None or self._users.get(sid) or not sess.evictable():
                    continue
                del self._sessions[sid]
                self._users.pop(sid, None)
                try:
                    await sess.close()
                except Exception:  # the others must still go
                    log.exception("closing idle live session %s", sid)
                if self.cluster is not None:
                    await self.cluster.release(sid)

    async def resume_all(self) -> None:
        """Reopen the sessions that were live when the server stopped, so that their estimator is
        rebuilt before the gateway is back (call from the app's lifespan); the others load on use."""
        for d in sorted(self.root.glob("session-*")):
            try:
                if LiveState.from_dict(StreamStore.read_state(d)).phase != Phase.LIVE:
                    continue
                async with self.use(int(d.name.split("-", 1)[1])):
                    pass
            except NotOwner:  # another server process has it
                continue
            except (ValueError, OSError):
                log.exception("could not reopen live session %s", d)

    # ------------------------------------------------------------------ fan-out
    def add_viewer(self, session_id: int) -> Viewer:
        viewer = Viewer(self.viewer_queue_messages)
        self._viewers.setdefault(session_id, set()).add(viewer)
        return viewer

    def remove_viewer(self, session_id: int, viewer: Viewer) -> None:
        self._viewers.get(session_id, set()).discard(viewer)

    def n_viewers(self, session_id: int) -> int:
        return len(self._viewers.get(session_id, ()))

    def publish(self, session_id: int, message: str) -> None:
        for viewer in tuple(self._viewers.get(session_id, ())):
            viewer.put(message)
        self.bus.publish(session_id, message)  # the other processes' viewers (nothing without a cluster)

    def _deliver_remote(self, session_id: int, message: str) -> None:
        """Another process's message of the session, to this process's viewers."""
        for viewer in tuple(self._viewers.get(session_id, ())):
            viewer.put(message)

    # ------------------------------------------------------------------ requests (at the session's owner)
    async def live_snapshot(self, session_id: int) -> dict:
        """The session's live state (``GET .../live``), from whichever process holds it."""
        return await self._at_owner(session_id, "snapshot", {})

    async def request_phase(self, session_id: int, phase: str) -> dict:
        """A coach's phase request, run by the session's owner -> the new snapshot (or PhaseConflict)."""
        return await self._at_owner(session_id, "phase", {"phase": phase})

    async def open_viewer(self, session_id: int) -> Viewer:
        """A new viewer of the session, its outbox opened with the phase (and calibration) message (what
        is published while the owner is asked for them comes after)."""
        if self.cluster is None:
            async with self.use(session_id) as sess:  # no message can come between these lines
                viewer = self.add_viewer(session_id)
                for msg in self._opening(sess):
                    viewer.put(msg)
            return viewer
        viewer = self.add_viewer(session_id)
        try:
            if self.n_viewers(session_id) == 1:
                await self.bus.watch(session_id)
            opening = await self._at_owner(session_id, "opening", {})
            early = []  # published while the opening was fetched: they go after it
            while not viewer.queue.empty():
                early.append(viewer.queue.get_nowait())
            for msg in [*opening, *early]:
                viewer.put(msg)
        except BaseException:
            await self.close_viewer(session_id, viewer)
            raise
        return viewer

    async def close_viewer(self, session_id: int, viewer: Viewer) -> None:
        self.remove_viewer(session_id, viewer)
        if self.cluster is not None and not self.n_viewers(session_id):
            await self.bus.unwatch(session_id)

    @asynccontextmanager
    async def gateway_session(self, session_id: int) -> AsyncIterator[LiveSession]:
        """:meth:`use` for a gateway: with a cluster, the session is first taken over from the process
        holding it (which disconnects its gateway and lets it go) or from a dead one (its lease expires)."""
        if self.cluster is not None:
            await self.cluster.take_over(session_id)
        async with self.use(session_id) as sess:
            yield sess

    async def discard(self, session_id: int) -> None:
        """The session was deleted: its gateway is disconnected, its viewers are told (a fatal
        ``session_deleted`` error), its stream is closed and its directory removed from disk."""
        if self.cluster is None:
            await self._discard_here(session_id)
        else:
            await self._at_owner(session_id, "discard", {})

    async def _at_owner(self, session_id: int, op: str, args: dict):
        if self.cluster is None:
            return await self._run_here(session_id, op, args)
        return await self.cluster.at_owner(session_id, op, args, lambda: self._run_here(session_id, op, args))

    async def _run_here(self, session_id: int, op: str, args: dict):
        """Run a request for a session this process holds (or, without a cluster, any session)."""
        if op == "discard":
            return await self._discard_here(session_id)
        if op == "handover":
            return await self._hand_over(session_id)
        async with self.use(session_id) as sess:
            if op == "snapshot":
                return P.json_safe({**sess.snapshot(), "n_viewers": self.n_viewers(session_id)})
            if op == "phase":
                return P.json_safe(await sess.request_phase(args["phase"]))
            if op == "opening":
                self.bus.wanted(session_id)  # (a viewer elsewhere: from now on its messages are published)
                return self._opening(sess)
        raise ValueError(f"unknown live request {op!r}")

    @staticmethod
    def _opening(sess: LiveSession) -> list[str]:
        calibration = sess.calibration_message()
        status = sess.last_status  # the gateway's last word on its sensors
        return ([sess.phase_message()] + [m for m in (calibration, status) if m is not None]
                + sess.history_messages())

    async def _discard_here(self, session_id: int) -> None:
        async with self._open_lock:
            sess = self._sessions.pop(session_id, None)
            self._users.pop(session_id, None)
        deleted = P.error_message("session_deleted", f"session {session_id} was deleted.", fatal=True)
        for viewer in self._viewers.pop(session_id, set()):
            viewer.put(deleted)
        self.bus.publish(session_id, deleted)
        if sess is not None:
            await sess.disconnect_gateway()
            await sess.close()
        await asyncio.to_thread(shutil.rmtree, self.root / f"session-{session_id}", True)
        if self.cluster is not None:
            await self.cluster.release(session_id)

    async def _hand_over(self, session_id: int) -> None:
        """A gateway connected to another process: let the session go to it (gateway disconnected,
        state saved, files closed, lease released)."""
        async with self._open_lock:
            sess = self._sessions.pop(session_id, None)
            self._users.pop(session_id, None)
        if sess is not None:
            await sess.hand_over()
        await self.cluster.release(session_id)

    async def _drop(self, session_id: int) -> None:
        """The session's lease was lost (another process has it): drop it at once, writing nothing."""
        async with self._open_lock:
            sess = self._sessions.pop(session_id, None)
            self._users.pop(session_id, None)
        if sess is not None:
            await sess.abandon()
            await sess.disconnect_gateway((CLOSE_MOVED, MOVED_REASON))

    async def close(self) -> None:
        for sess in list(self._sessions.values()):
            try:
                await sess.close()
            except Exception:  # closing must go on for the other sessions
                log.exception("closing live session %s", sess.session_id)
        self._sessions.clear()
        if self.cluster is not None:
            await self.cluster.close()
