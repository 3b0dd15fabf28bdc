"""One live session: the phase machine over the rooms that do the work. A packet is stored
(by ingest, through :meth:`LiveSession.store_batch`) before anything else happens to it; then
:meth:`LiveSession.process_many` hands it to the room of the current phase. Runs on the event
loop; every heavy step goes to a thread. Which module does what: docs/live.md.

Phases (``LiveSession.phase``): ``idle``, ``still`` (collecting 10 s), ``still_done``,
``aa`` (collecting 20 s), ``calibrating``, ``review`` (result shown, accept/redo),
``ready`` (calibration accepted), ``live`` (angles streamed), ``stopping``, ``stopped``;
or, without still/AA, ``motion_calibrating`` (the calibration found from the first seconds
of motion, then straight to ``live`` with the angles from the request on).
Durations are measured in device time, so a replay faster than real time works.
Which request is allowed in which phase: :data:`kneetrack.service.live.phases.RULES`.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from kneetrack.io.timing import AT_TIME_STAMPS
from kneetrack.service.live import phases
from kneetrack.service.live import protocol as P
from kneetrack.service.live.bounds import check_jump
from kneetrack.service.live.hooks import DEFAULT_HOOKS, Hooks
from kneetrack.service.live.phase_requests import PhaseRequests
from kneetrack.service.live.recorder import Recorder
from kneetrack.service.live.rooms import Rooms
from kneetrack.service.live.rows import T, at_time_stamps
from kneetrack.service.live.sequencer import Sequencer
from kneetrack.service.live.state import LiveState
from kneetrack.service.live.store import StreamStore
from kneetrack.service.messages import coach_message
from kneetrack.vocab import Phase

log = logging.getLogger(__name__)
TICK_S = 0.5  # while samples arrive, the phase message (counts, stream time) goes out this often


class GatewayConnection(Protocol):
    """What the session needs from a gateway's connection: being told another one took over."""

    async def replaced(self) -> None: ...

    async def close(self, code: int, reason: str) -> None: ...


class LiveSession(Rooms, PhaseRequests):
    """State of one session's live stream. ``publish`` fans a text message out to its viewers.

    The work is done by its rooms (``_still_aa``, ``_motion``, ``_estimator``, ``_pacer``,
    ``_recorder``), which call back only its public methods and ``state``."""

    def __init__(self, session_id: int, directory: Path, publish: Callable[[str], None],
                 hooks: Hooks = DEFAULT_HOOKS):
        self.session_id = session_id
        self.publish = publish
        self.hooks = hooks
        self.store = StreamStore(directory)
        self.state = LiveState.load(self.store)
        last_seq = self.store.last_seq if self.store.last_seq is not None else self.state.last_seq
        self._sequencer = Sequencer(last_seq, last_t_s=self.store.last_t_s)
        self._db_side: str | None = None  # the session's side in the service database, if known
        self.gateway_connected = False
        self._gateway: GatewayConnection | None = None  # the connection whose packets count
        self.last_status: str | None = None  # the gateway's last `status` message (viewers joining get it)
        self._lock = asyncio.Lock()  # serialises packet handling between a gateway and its replacement
        self._tasks: set[asyncio.Task] = set()
        self._build_rooms(self.bilateral)
        self._recorder = Recorder(self)
        self._live_t0_s: float | None = None  # device time of the first live angle
        self._last_tick_s = 0.0  # monotonic time of the last phase message sent while streaming
        if self.state.phase in phases.INTERRUPTED_BY_RESTART:
            # a restart in the middle of collecting: the coach must start that step again
            self.state.phase = Phase.IDLE
            self.state.message = "The server restarted during calibration; start the calibration again."
        self._resume_live = self.state.phase == Phase.LIVE
        self.abandoned = False  # another server process owns the session now: nothing is written any more

    # ------------------------------------------------------------------ state
    @property
    def phase(self) -> Phase:
        return self.state.phase

    @property
    def side(self) -> str:
        return (self.state.meta or {}).get("side", "right")

    @property
    def sample_rate_hz(self) -> float | None:
        return (self.state.meta or {}).get("sample_rate_hz")

    @property
    def sample_timing(self) -> str:
        return (self.state.meta or {}).get("sample_timing", AT_TIME_STAMPS)

    @property
    def acked(self) -> int | None:
        """The highest seq up to which everything is stored or declared missing."""
        return self._sequencer.acked

    def at_time_stamps(self, rows: np.ndarray) -> np.ndarray:
        """Stored rows with a gateway's interval means moved to their time stamps."""
        return at_time_stamps(rows, self.sample_timing, self.sample_rate_hz)

    def rows_between(self, t0_s: float, t1_s: float) -> np.ndarray:
        """The stored rows with ``t0_s <= t <= t1_s`` (blocking: call from a worker thread)."""
        rows = self.store.read_rows()
        return rows[(rows[:, T] >= t0_s) & (rows[:, T] <= t1_s)]

    def snapshot(self) -> dict:
        st = self.state
        return {
            "session_id": self.session_id,
            "phase": st.phase,
            "message": st.message,
            "connected_gateway": self.gateway_connected,
            "n_samples": self.store.n_samples,
            "last_seq": self._sequencer.acked,
            "t_s": self.store.last_t_s,
            "sample_rate_hz": self.sample_rate_hz,
            "sample_timing": self.sample_timing,
            "calibration": None if st.calibration is None else {
                "status": st.calibration_status, "quality": st.calibration.get("quality")},
            "recording_id": st.recording_ids[-1] if st.recording_ids else None,
            "recording_ids": list(st.recording_ids),
            "gaps": st.gaps[-20:],
            "n_gaps": len(st.gaps),
            "rejected_packets": st.rejected,
            "live_t0_s": self._live_t0_s,
            "n_strides": self._strides.count,
            "side": "both" if self.bilateral else self.side if self.state.meta else (self.db_side or self.side),
            "aa_leg": getattr(self._still_aa, "aa_leg", None) if self.bilateral else None,  # both knees: the AA's leg, now or next
        }

    def set_status(self, status) -> None:
        """The gateway's word on its sensors (a checked ``status_message.Status``): kept for viewers
        that come later, and sent to the viewers now."""
        self.last_status = status.message()
        self.publish(self.last_status)

    def phase_message(self) -> str:
        return P.dumps(P.json_safe({"type": "phase", **self.snapshot()}))

    def history_messages(self) -> list[str]:
        """The last seconds of angles and the strides so far, for a viewer opening the page now."""
        angles = self._pacer.recent.message()
        return ([angles] if angles is not None else []) + list(self._strides.recent.messages)

    def calibration_message(self) -> str | None:
        """The ``calibration`` result message of the current calibration (None without one)."""
        if self.state.calibration is None:
            return None
        return P.dumps(P.json_safe({"type": "calibration", "stage": "result",
                                    "status": self.state.calibration_status,
                                    "quality": self.state.calibration.get("quality")}))

    def save(self) -> None:
        """Persist the state (written in order by the store's background writer)."""
        if self.abandoned:
            return
        self.state.last_seq = self._sequencer.acked
        self.state.save(self.store)

    def set_phase(self, phase: Phase, message: str = "") -> None:
        self.state.phase, self.state.message = phase, coach_message(message)
        self.save()
        self.publish(self.phase_message())

    def error(self, code: str, message: str, **extra: Any) -> None:
        """An ``error`` message to the viewers."""
        self.publish(P.error_message(code, coach_message(message), **extra))

    def spawn(self, coro: Awaitable) -> asyncio.Task:
        """Run ``coro`` as a task the session cancels when it closes."""
        task = asyncio.get_running_loop().create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    # ------------------------------------------------------------------ gateway
    async def attach_gateway(self, conn: GatewayConnection) -> None:
        """``conn``'s packets count from now on; a connection it replaces is told (and its packets
        stop counting); viewers learn that a gateway is connected."""
        previous, self._gateway = self._gateway, conn
        if previous is not None:  # a reconnecting gateway replaces a half-dead connection
            await previous.replaced()
        self._set_gateway_connected(True)

    def is_gateway(self, conn: GatewayConnection) -> bool:
        """True while ``conn`` is the session's gateway (no other connection took over)."""
        return self._gateway is conn

    async def detach_gateway(self, conn: GatewayConnection) -> None:
        """``conn`` has gone: packets it sent out of order are dropped (unacked; the gateway resends
        them on resume). Nothing happens if another connection took over meanwhile."""
        async with self._lock:
            if self._gateway is not conn:
                return
            self._gateway = None
            self._sequencer.reset_pending()
            await asyncio.to_thread(self.store.release)  # only a session being written keeps its file open
        if self._gateway is None:  # (none took over meanwhile)
            self._set_gateway_connected(False)

    def evictable(self) -> bool:
        """True when closing the session loses nothing a reload from its directory would not give back:
        no gateway, a resting phase (:data:`phases.RESTING`), no task or packet handling running."""
        return (self._gateway is None and self.phase in phases.RESTING and not self._tasks
                and not self._lock.locked())

    async def disconnect_gateway(self, close: tuple[int, str] | None = None) -> None:
        """Close the gateway's connection, if one is open (the session is being deleted, or moves to
        another server process: ``close`` = (code, reason)); packets it holds out of order are dropped
        and nothing it sends afterwards counts."""
        gateway = self._gateway
        if gateway is not None:
            await self.detach_gateway(gateway)
            await (gateway.replaced() if close is None else gateway.close(*close))

    async def hand_over(self) -> None:
        """Another server process takes the session: the gateway is disconnected, the state saved and
        the files closed; from then on nothing is written."""
        await self.disconnect_gateway()
        self.save()
        self.abandoned = True
        await self.close()

    async def abandon(self) -> None:
        """Another server process holds the session now: stop at once without writing anything
        (no state, no stream), so that the two never write the same files."""
        self.abandoned = True
        self._estimator.stop()
        for task in list(self._tasks):
            task.cancel()
        await asyncio.to_thread(self.store.release)

    def _set_gateway_connected(self, connected: bool) -> None:
        if connected != self.gateway_connected:
            self.gateway_connected = connected
            self.publish(self.phase_message())

    def check_hello(self, hello: P.Hello) -> None:
        """A gateway (re)connecting must describe the same stream as before (and the session's leg)."""
        hello.check_continues(self.state.meta, db_side=self.db_side, has_samples=self.store.n_samples > 0)

    async def accept_hello(self, hello: P.Hello) -> None:
        """A checked hello: it describes the stream if none is stored; packets held out of order
        are dropped (the gateway resends from ``acked + 1``)."""
        async with self._lock:
            if self.state.meta is None or self.store.n_samples == 0:
                self.state.meta = hello.to_meta()
                self.state.meta["side"] = hello.side or self.db_side or "right"
                if self.bilateral != self._rooms_bilateral:
                    self._build_rooms(self.bilateral)
                self.save()
            self._sequencer.reset_pending()

    # ------------------------------------------------------------------ packets, in seq order
    @asynccontextmanager
    async def packets(self) -> AsyncIterator[None]:
        """Hold while offering packets and handling what comes out (one connection at a time)."""
        async with self._lock:
            yield

    def offer(self, batch: P.SampleBatch, now: float) -> tuple[list[P.SampleBatch], list[tuple], bool]:
        """A packet into the sequencer -> (packets ready in order, gaps declared, duplicate?). One too far
        ahead (:func:`bounds.check_jump`) raises ``ProtocolError``, already sent to viewers, and moves nothing."""
        try:
            check_jump(batch, acked=self._sequencer.acked, last_t_s=self._sequencer.last_t_s,
                       last_write_wall=self.store.last_write_wall, rate_hz=self.sample_rate_hz)
        except P.ProtocolError as exc:
            self.state.rejected += 1
            self.error(exc.code, str(exc), seq=exc.seq)
            raise
        return self._sequencer.offer(batch, now)

    def expire(self, now: float, *, force: bool = False) -> tuple[list[P.SampleBatch], list[tuple]]:
        """Declare the gaps in front of packets held too long (all, if ``force``) -> (ready, gaps)."""
        return self._sequencer.expire(now, force=force)

    def time_to_expiry(self, now: float) -> float | None:
        """Seconds until held packets are given up on (None when nothing is held)."""
        return self._sequencer.time_to_expiry(now)

    def store_batch(self, batch: P.SampleBatch) -> str | None:
        """Append a batch in seq order to the raw store (before any processing).

        Returns None when stored, else the error message (already sent to viewers) for the gateway.
        """
        if self.abandoned:
            return P.error_message("moved", "this session moved to another server process; reconnect.")
        last_t = self.store.last_t_s
        if last_t is not None and batch.t_s[0] <= last_t:
            self.state.rejected += 1
            msg = P.error_message("bad_time", f"packet {batch.seq} starts at t = {batch.t_s[0]:.6f} s, not after "
                                  f"the last stored sample (t = {last_t:.6f} s); device time must increase. "
                                  "Packet dropped.", seq=batch.seq)
            self.publish(msg)
            return msg
        self.store.append(batch.seq, batch.t_s, batch.values, batch.rows)
        return None

    def record_gap(self, first: int, last: int) -> dict:
        gap = {"first_missing_seq": first, "last_missing_seq": last, "n_packets": last - first + 1,
               "after_t_s": self.store.last_t_s, "at_sample": self.store.n_samples}
        self.state.gaps.append(gap)
        self.save()
        self.error("gap", f"packets {first}..{last} never arrived; the stream has a hole after "
                   f"t = {gap['after_t_s']} s (not filled in).", **gap)
        return gap

    def process_many(self, batches: list[P.SampleBatch]) -> None:
        """Stored batches in order; consecutive live packets go through the estimator as one step
        (the estimator gives the same numbers for any split into packets)."""
        now = time.monotonic()
        if now - self._last_tick_s >= TICK_S:  # the pages' sample count, stream time and "data flowing"
            self._last_tick_s = now
            self.publish(self.phase_message())
        if self.phase == Phase.LIVE:
            rows = batches[0].rows if len(batches) == 1 else np.concatenate([b.rows for b in batches])
            self._estimator.feed(rows)
            return
        for batch in batches:
            if self.phase in (Phase.STILL, Phase.AA):
                self._still_aa.collect(batch.rows)
            elif self.phase == Phase.MOTION_CALIBRATING:
                self._motion.attempt(float(batch.rows[-1, T]))
            elif self.phase == Phase.LIVE:  # cannot change mid-group today; kept correct if it does
                self._estimator.feed(batch.rows)

    # ------------------------------------------------------------------ angles
    def flush_angles(self) -> None:
        """Send the angles waiting for the pacer now."""
        self._pacer.flush()

    async def go_live(self, message: str) -> None:
        """Into ``live`` with the current calibration: the estimator catches up, then streams."""
        self._estimator.discard()
        self._strides.reset()
        self._pacer.recent.clear()
        self._live_t0_s = None
        self.set_phase(Phase.LIVE, message)
        await self._estimator.start()

    async def resume_after_restart(self) -> None:
        """After a server restart in the live phase (or a move from another server process), rebuild
        the estimator from the stored stream; only new packets' angles go out."""
        if self._resume_live:
            self._resume_live = False
            await self._estimator.start(resume=True)

    async def close(self) -> None:
        self.flush_angles()
        for task in list(self._tasks):
            task.cancel()
        self.save()
        await asyncio.to_thread(self.store.close)

