"""One live session: sequence numbers, the raw store, the phase machine
(still -> aa -> review -> accept -> live -> stop), the causal estimator and what
goes to viewers. Runs on the event loop; every heavy step goes to a thread.

Phases (``LiveSession.phase``): ``idle``, ``still`` (collecting 10 s), ``still_done``,
``aa`` (collecting 20 s), ``calibrating``, ``review`` (result shown, accept/redo),
``ready`` (calibration accepted), ``live`` (angles streamed), ``stopping``, ``stopped``;
or, without still/AA, ``motion_calibrating`` (the calibration found from the first seconds
of motion, then straight to ``live`` with the angles from the request on).
Durations are measured in device time, so a replay faster than real time works.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kneetrack.errors import CalibrationError, KneetrackError
from kneetrack.io.timing import (
    AT_TIME_STAMPS,
    INTERVAL_MEAN,
    REGULAR_TOLERANCE,
    IntervalMeanMover,
    interval_means_to_time_stamps,
)
from kneetrack.service.live import protocol as P
from kneetrack.service.live.store import StreamStore, rows_to_recording
from kneetrack.service.live.strides_live import LiveStrides

log = logging.getLogger(__name__)

STILL_DURATION_S = 10.0
AA_DURATION_S = 20.0
FEEDBACK_INTERVAL_S = 0.25  # device time between calibration feedback messages
MOTION_ATTEMPT_INTERVAL_S = 1.0  # device time between attempts to calibrate from the motion
MOTION_ATTEMPT_MIN_SAMPLES = 10  # an attempt needs at least this many samples since the request
STILL_WINDOW_S = 1.0  # motion check window during still
ANGLE_MESSAGES_PER_S = 50.0  # angle messages per second per session, on average
ANGLE_BURST = 3.0  # ... with up to this many back to back (absorbs packet jitter)


class PhaseConflict(KneetrackError):
    """A phase request that does not fit the current phase (-> HTTP 409)."""


@dataclass
class Hooks:
    """What a live session needs from the service (all called from worker threads).

    ``session_info(session_id)`` -> None for an unknown session, else ``{"side": "left"|"right"|None,
    "calibration": Calibration.to_dict() | None}`` (the session's accepted calibration, if any).
    ``store_recording(session_id, csv_path, role=, motion=, meta=)`` -> recording id or None: turn a
    native CSV written by the live session into a recording row (reviewable like an upload).
    """

    session_info: Callable[[int], dict | None]
    store_recording: Callable[..., int | None]


def _default_info(session_id: int) -> dict:
    return {"side": None, "calibration": None}


def _default_store(session_id: int, csv_path: Path, **kw: Any) -> None:
    return None


DEFAULT_HOOKS = Hooks(_default_info, _default_store)


class Sequencer:
    """In-order delivery of packets by ``seq``: duplicates dropped, short reordering held,
    gaps declared (never filled in). ``acked`` is the highest seq up to which everything
    has been stored or declared missing; a reconnecting gateway resends from ``acked + 1``."""

    def __init__(self, acked: int | None, *, max_pending: int = 32, hold_s: float = 0.2):
        self.acked = acked
        self.max_pending = max_pending
        self.hold_s = hold_s
        self.pending: dict[int, P.SampleBatch] = {}
        self._pending_since: float | None = None

    @property
    def next_seq(self) -> int | None:
        return None if self.acked is None else self.acked + 1

    def reset_pending(self) -> None:
        self.pending.clear()
        self._pending_since = None

    def offer(self, batch: P.SampleBatch, now: float) -> tuple[list[P.SampleBatch], list[tuple], bool]:
        """-> (batches ready in order, gap events (first_missing, last_missing), duplicate?)."""
        if self.acked is None:
            self.acked = batch.seq - 1  # the first packet ever defines where the stream starts
        if batch.seq <= self.acked or batch.seq in self.pending:
            return [], [], True
        self.pending[batch.seq] = batch
        if self._pending_since is None:
            self._pending_since = now
        gaps: list[tuple] = []
        if len(self.pending) > self.max_pending:
            gaps.append(self._skip_to_pending())
        ready = self._drain(now)
        return ready, gaps, False

    def expire(self, now: float, *, force: bool = False) -> tuple[list[P.SampleBatch], list[tuple]]:
        """Declare the gap in front of packets held longer than ``hold_s`` (or all, if ``force``)."""
        ready: list[P.SampleBatch] = []
        gaps: list[tuple] = []
        while self.pending and (force or (self._pending_since is not None and now - self._pending_since >= self.hold_s)):
            gaps.append(self._skip_to_pending())
            ready += self._drain(now)
        return ready, gaps

    def time_to_expiry(self, now: float) -> float | None:
        if not self.pending or self._pending_since is None:
            return None
        return max(0.0, self.hold_s - (now - self._pending_since))

    def _skip_to_pending(self) -> tuple[int, int]:
        first = self.acked + 1
        low = min(self.pending)
        self.acked = low - 1
        return (first, low - 1)

    def _drain(self, now: float) -> list[P.SampleBatch]:
        ready = []
        while self.acked + 1 in self.pending:
            self.acked += 1
            ready.append(self.pending.pop(self.acked))
        if not self.pending:
            self._pending_since = None
        elif ready:
            self._pending_since = now  # a new hole starts waiting now
        return ready


class LiveSession:
    """State of one session's live stream. ``publish`` fans a text message out to its viewers."""

    def __init__(self, session_id: int, directory: Path, publish: Callable[[str], None],
                 hooks: Hooks = DEFAULT_HOOKS):
        self.session_id = session_id
        self.publish = publish
        self.hooks = hooks
        self.store = StreamStore(directory)
        st = self.store.load_state()
        self.meta: dict | None = st.get("meta")  # hello of the stream (rate, side, devices, units)
        self.phase: str = st.get("phase", "idle")
        self.calibration: dict | None = st.get("calibration")
        self.calibration_status: str = st.get("calibration_status", "none")  # none|review|accepted
        self.recording_ids: list[int | None] = st.get("recording_ids", [])
        self.segment_index: int = st.get("segment_index", 0)
        self.gaps: list[dict] = st.get("gaps", [])
        self.windows: dict = st.get("windows", {})  # phase -> [t0_s, t1_s]
        self.rejected: int = st.get("rejected", 0)
        self.message: str = st.get("message", "")
        last_seq = self.store.last_seq if self.store.last_seq is not None else st.get("last_seq")
        self.sequencer = Sequencer(last_seq)
        self.db_side: str | None = None  # the session's side in the service database, if known
        self.gateway_connected = False
        self.gateway_token: object | None = None
        self.lock = asyncio.Lock()  # serialises packet handling between a gateway and its replacement
        self._buf: list[np.ndarray] = []  # still/aa collection
        self._buf_t0: float | None = None
        self._next_feedback_t = 0.0
        self._still_cal = None
        self._aa_feedback_running = False
        self._motion_attempt_running = False
        self._motion_previous = None  # the last fit the next attempt compares with
        self._estimator = None
        self._mover: IntervalMeanMover | None = None  # interval means -> time stamps, for the estimator
        self._estimator_pending: list[tuple[int, np.ndarray]] | None = None  # (first sample index, rows) during catch-up
        self._live_from_sample = int(st.get("live_from_sample", 0))
        self._angles_t: list[np.ndarray] = []
        self._angles_deg: list[np.ndarray] = []
        self._angle_flags: dict[str, int] = {}  # health-flag sample counts of the pending angles
        self._tokens, self._tokens_t = ANGLE_BURST, time.monotonic()
        self._flush_handle: asyncio.TimerHandle | None = None
        self._strides = LiveStrides(publish)
        self._tasks: set[asyncio.Task] = set()
        if self.phase in ("still", "still_done", "aa", "calibrating", "motion_calibrating", "stopping"):
            # a restart in the middle of collecting: the coach must start that step again
            self.phase, self.message = "idle", "The server restarted during calibration; start the calibration again."
        self._resume_live = self.phase == "live"

    # ------------------------------------------------------------------ state
    @property
    def side(self) -> str:
        return (self.meta or {}).get("side", "right")

    @property
    def sample_rate_hz(self) -> float | None:
        return (self.meta or {}).get("sample_rate_hz")

    @property
    def sample_timing(self) -> str:
        return (self.meta or {}).get("sample_timing", AT_TIME_STAMPS)

    def _at_time_stamps(self, rows: np.ndarray) -> np.ndarray:
        """Stored rows as everything after the store processes them: a gateway's interval means
        moved to their time stamps (kneetrack.io.timing; the declared rate sets the regular interval,
        so the live estimator's :class:`IntervalMeanMover` gives the same values)."""
        if self.sample_timing != INTERVAL_MEAN or len(rows) < 2:
            return rows
        moved = interval_means_to_time_stamps(rows[:, 0], rows[:, 1:], 1.0 / float(self.sample_rate_hz))
        return np.column_stack([rows[:, 0], moved])

    def snapshot(self) -> dict:
        return {
            "session_id": self.session_id,
            "phase": self.phase,
            "message": self.message,
            "connected_gateway": self.gateway_connected,
            "n_samples": self.store.n_samples,
            "last_seq": self.sequencer.acked,
            "t_s": self.store.last_t_s,
            "sample_rate_hz": self.sample_rate_hz,
            "sample_timing": self.sample_timing,
            "calibration": None if self.calibration is None else {
                "status": self.calibration_status, "quality": self.calibration.get("quality")},
            "recording_id": self.recording_ids[-1] if self.recording_ids else None,
            "recording_ids": list(self.recording_ids),
            "gaps": self.gaps[-20:],
            "n_gaps": len(self.gaps),
            "rejected_packets": self.rejected,
        }

    def phase_message(self) -> str:
        return P.dumps(P.json_safe({"type": "phase", **self.snapshot()}))

    def save(self) -> None:
        """Persist the state (written in order by the store's background writer)."""
        self.store.save_state_async(P.json_safe({
            "meta": self.meta, "phase": self.phase, "calibration": self.calibration,
            "calibration_status": self.calibration_status, "recording_ids": self.recording_ids,
            "segment_index": self.segment_index, "gaps": self.gaps, "windows": self.windows,
            "last_seq": self.sequencer.acked, "rejected": self.rejected, "message": self.message,
            "live_from_sample": self._live_from_sample,
        }))

    def _set_phase(self, phase: str, message: str = "") -> None:
        self.phase, self.message = phase, message
        self.save()
        self.publish(self.phase_message())

    def _error(self, code: str, message: str, **extra: Any) -> None:
        self.publish(P.error_message(code, message, **extra))

    def _spawn(self, coro) -> asyncio.Task:
        task = asyncio.get_running_loop().create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    # ------------------------------------------------------------------ gateway
    def check_hello(self, hello: P.Hello) -> None:
        """A gateway (re)connecting must describe the same stream as before (and the session's leg)."""
        if hello.side and self.db_side and hello.side != self.db_side:
            raise P.ProtocolError(
                f"the gateway says the {hello.side} leg but this session is for the {self.db_side} leg; "
                "fix the gateway's side (or leave it out to use the session's).", code="hello_mismatch")
        if self.meta is None or self.store.n_samples == 0:
            return
        if abs(hello.sample_rate_hz - self.meta["sample_rate_hz"]) > 1e-6 * self.meta["sample_rate_hz"]:
            raise P.ProtocolError(
                f"this session's stream runs at {self.meta['sample_rate_hz']} Hz; the gateway now says "
                f"{hello.sample_rate_hz} Hz. Stop the session (phase stop) before changing the rate.",
                code="hello_mismatch")
        if hello.side and hello.side != self.meta["side"]:
            raise P.ProtocolError(
                f"this session's stream is for the {self.meta['side']} leg; the gateway now says {hello.side}.",
                code="hello_mismatch")
        if hello.sample_timing != self.sample_timing:
            raise P.ProtocolError(
                f"this session's stream has sample_timing {self.sample_timing!r}; the gateway now says "
                f"{hello.sample_timing!r}. Stop the session (phase stop) before changing it.", code="hello_mismatch")

    def accept_hello(self, hello: P.Hello) -> None:
        if self.meta is None or self.store.n_samples == 0:
            self.meta = hello.to_meta()
            self.meta["side"] = hello.side or self.db_side or "right"
            self.save()

    def welcome(self) -> str:
        acked = self.sequencer.acked
        return P.dumps({"type": "welcome", "session_id": self.session_id, "last_seq": acked,
                        "resume_from_seq": None if acked is None else acked + 1,
                        "n_samples": self.store.n_samples, "t_s": self.store.last_t_s, "phase": self.phase})

    def set_gateway(self, connected: bool) -> None:
        if connected != self.gateway_connected:
            self.gateway_connected = connected
            self.publish(self.phase_message())

    def store_batch(self, batch: P.SampleBatch) -> str | None:
        """Append a batch in seq order to the raw store (before any processing).

        Returns None when stored, else the error message (already sent to viewers) for the gateway.
        """
        last_t = self.store.last_t_s
        if last_t is not None and batch.t_s[0] <= last_t:
            self.rejected += 1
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
        self.gaps.append(gap)
        self.save()
        self._error("gap", f"packets {first}..{last} never arrived; the stream has a hole after "
                    f"t = {gap['after_t_s']} s (not filled in).", **gap)
        return gap

    # ------------------------------------------------------------------ processing
    def process(self, batch: P.SampleBatch) -> None:
        """Everything after storage, for one stored batch, in order."""
        self.process_many([batch])

    def process_many(self, batches: list[P.SampleBatch]) -> None:
        """Stored batches in order; consecutive live packets go through the estimator as one step
        (the estimator gives the same numbers for any split into packets)."""
        if self.phase == "live":
            rows = batches[0].rows if len(batches) == 1 else np.concatenate([b.rows for b in batches])
            self._live_rows(rows)
            return
        for batch in batches:
            if self.phase in ("still", "aa"):
                self._collect(batch.rows)
            elif self.phase == "motion_calibrating":
                self._motion_attempt(float(batch.rows[-1, 0]))
            elif self.phase == "live":  # cannot change mid-group today; kept correct if it does
                self._live_rows(batch.rows)

    # still / aa collection --------------------------------------------------
    def _collect(self, rows: np.ndarray) -> None:
        duration = STILL_DURATION_S if self.phase == "still" else AA_DURATION_S
        if self._buf_t0 is None:
            self._buf_t0 = float(rows[0, 0])
            self._next_feedback_t = self._buf_t0
        rows = rows[rows[:, 0] < self._buf_t0 + duration]
        if len(rows):
            self._buf.append(rows)
        t_last = float(self._buf[-1][-1, 0]) if self._buf else self._buf_t0
        elapsed = t_last - self._buf_t0
        done = len(rows) == 0 or elapsed >= duration - 1.5 / (self.sample_rate_hz or 1000.0)
        if self.phase == "still" and not self._still_motion_ok(t_last, elapsed):
            return
        if done:
            collected = np.concatenate(self._buf)
            self.windows[self.phase] = [float(collected[0, 0]), float(collected[-1, 0])]
            self._buf, self._buf_t0 = [], None
            if self.phase == "still":
                self._finish_still(collected)
            else:
                self._finish_aa(collected)
        elif t_last >= self._next_feedback_t:
            self._next_feedback_t = t_last + FEEDBACK_INTERVAL_S
            if self.phase == "aa":
                self._aa_feedback(elapsed)

    def _still_motion_ok(self, t_last: float, elapsed: float) -> bool:
        from kneetrack.calibration import CalibrationLimits, still_quality

        if t_last < self._next_feedback_t:
            return True
        self._next_feedback_t = t_last + FEEDBACK_INTERVAL_S
        recent = np.concatenate(self._buf[-200:])
        recent = recent[recent[:, 0] >= t_last - STILL_WINDOW_S]
        if len(recent) < 3:
            return True
        q = still_quality(rows_to_recording(recent, self.side))
        lim = CalibrationLimits()
        worst = max(q["thigh_gyr_rms_deg_s"], q["shank_gyr_rms_deg_s"])
        worst_acc = max(q["thigh_acc_norm_sd_m_s2"], q["shank_acc_norm_sd_m_s2"])
        self.publish(P.dumps(P.json_safe({
            "type": "calibration", "stage": "still", "progress": min(1.0, elapsed / STILL_DURATION_S),
            "elapsed_s": elapsed, "duration_s": STILL_DURATION_S, "gyr_rms_deg_s": worst,
            "acc_norm_sd_m_s2": worst_acc, "quality": None})))
        if worst > lim.still_max_gyr_rms_deg_s or worst_acc > lim.still_max_acc_norm_sd_m_s2:
            self._buf, self._buf_t0 = [], None
            msg = (f"The athlete moved during still standing (turning at {worst:.0f} deg/s RMS, limit "
                   f"{lim.still_max_gyr_rms_deg_s:.0f}). Stand still with straight legs and press Still again.")
            self._error("still_moved", msg)
            self._set_phase("idle", msg)
            return False
        return True

    def _finish_still(self, rows: np.ndarray) -> None:
        from kneetrack.calibration import calibrate_still

        try:
            self._still_cal = calibrate_still(rows_to_recording(rows, self.side))
        except (CalibrationError, KneetrackError) as exc:
            self._error("still_failed", str(exc), quality=P.json_safe(getattr(exc, "quality", {})))
            self._set_phase("idle", str(exc))
            return
        self.publish(P.dumps(P.json_safe({"type": "calibration", "stage": "still", "progress": 1.0,
                                          "status": "done", "quality": self._still_cal.quality})))
        self._set_phase("still_done", "Still standing recorded. Next: the AA-rotation (20 s).")

    def _aa_feedback(self, elapsed: float) -> None:
        sc = self._still_cal
        if sc is None or not self._buf or self._aa_feedback_running:
            return
        self._aa_feedback_running = True
        self._spawn(self._aa_feedback_task(list(self._buf), sc, elapsed))

    async def _aa_feedback_task(self, chunks: list[np.ndarray], sc, elapsed: float) -> None:
        try:
            q = await asyncio.to_thread(aa_feedback_numbers, chunks, sc)
        except Exception:  # feedback is advisory; the final calibration reports real errors
            log.exception("aa feedback failed")
            return
        finally:
            self._aa_feedback_running = False
        if self.phase == "aa" and q is not None:
            self.publish(P.dumps(P.json_safe({
                "type": "calibration", "stage": "aa", "progress": min(1.0, elapsed / AA_DURATION_S),
                "elapsed_s": elapsed, "duration_s": AA_DURATION_S, "quality": None, **q})))

    def _finish_aa(self, rows: np.ndarray) -> None:
        self._set_phase("calibrating", "Computing the calibration...")
        still_t = self.windows.get("still")
        self._spawn(self._calibrate_task(still_t, rows))

    async def _calibrate_task(self, still_t, aa_rows: np.ndarray) -> None:
        from kneetrack.calibration import calibrate

        still_cal = self._still_cal

        def work():
            feedback = None
            if still_cal is not None:  # the final AA numbers, over all 20 s, whatever the timing
                try:
                    feedback = aa_feedback_numbers([aa_rows], still_cal)
                except Exception:  # advisory only
                    log.exception("final aa feedback failed")
            still_rows = self._rows_between(*still_t)
            self._final_aa_feedback = feedback
            return calibrate(rows_to_recording(self._at_time_stamps(still_rows), self.side),
                             rows_to_recording(self._at_time_stamps(aa_rows), self.side), side=self.side)

        self._final_aa_feedback = None
        try:
            cal = await asyncio.to_thread(work)
            if self.phase != "calibrating":  # stopped or restarted meanwhile: the result is stale
                return
        except (CalibrationError, KneetrackError) as exc:
            if self.phase != "calibrating":
                return
            self._publish_final_aa_feedback()
            q = P.json_safe(getattr(exc, "quality", {}))
            self.publish(P.dumps({"type": "calibration", "stage": "result", "status": "failed", "quality": q,
                                  "message": str(exc)}))
            self._error("calibration_failed", str(exc), quality=q)
            self._set_phase("idle", str(exc))
            return
        except Exception as exc:  # a bug, not the athlete: still say something useful
            log.exception("calibration crashed")
            self._error("calibration_failed", f"calibration failed unexpectedly ({exc}); press Still to retry.")
            self._set_phase("idle", "Calibration failed; press Still to retry.")
            return
        self._publish_final_aa_feedback()
        self.calibration = P.json_safe(cal.to_dict())
        self.calibration_status = "review"
        self.publish(P.dumps({"type": "calibration", "stage": "result", "status": "review",
                              "quality": self.calibration.get("quality")}))
        self._set_phase("review", "Calibration done: check the quality, then Accept or Redo.")

    def _publish_final_aa_feedback(self) -> None:
        q = getattr(self, "_final_aa_feedback", None)
        if q is not None:
            self.publish(P.dumps(P.json_safe({
                "type": "calibration", "stage": "aa", "progress": 1.0, "elapsed_s": AA_DURATION_S,
                "duration_s": AA_DURATION_S, "quality": None, **q})))

    def _rows_between(self, t0_s: float, t1_s: float) -> np.ndarray:
        rows = self.store.read_rows()
        return rows[(rows[:, 0] >= t0_s) & (rows[:, 0] <= t1_s)]

    # calibration from the first seconds of motion ------------------------------
    def _motion_attempt(self, t_last: float) -> None:
        if self._motion_attempt_running or t_last < self._next_feedback_t:
            return
        if self.store.n_samples - self._live_from_sample < MOTION_ATTEMPT_MIN_SAMPLES:
            return  # the first packet(s) after the request: not yet a recording; the next packet tries
        self._next_feedback_t = t_last + MOTION_ATTEMPT_INTERVAL_S
        self._motion_attempt_running = True
        self._spawn(self._motion_attempt_task())

    async def _motion_attempt_task(self) -> None:
        """One attempt on the stream since the request (in a thread); a confident calibration goes
        live at once, and the angles since the request are sent first (the catch-up)."""
        from kneetrack.estimators.fusion.early_calibration import EarlyCalibrationLimits, try_early_calibration

        limits, start, side = EarlyCalibrationLimits(), self._live_from_sample, self.side
        previous = self._motion_previous

        def work():
            rows = self._at_time_stamps(self.store.read_rows(start))
            return try_early_calibration(rows_to_recording(rows, side), limits, previous)

        try:
            status = await asyncio.to_thread(work)
        except Exception as exc:  # a bug, not the athlete: still say something useful
            log.exception("calibration from the motion crashed")
            if self.phase == "motion_calibrating":
                self._error("calibration_failed", f"calibration from the motion failed unexpectedly ({exc}); "
                            "run Still and AA instead.")
                self._set_phase("idle", "Calibration from the motion failed; run Still and AA instead.")
            return
        finally:
            self._motion_attempt_running = False
        if self.phase != "motion_calibrating" or self._live_from_sample != start:
            return  # stopped or restarted meanwhile: the result is stale
        self._motion_previous = status.reference_for_next(previous, limits)
        if status.calibration is None:
            self.publish(P.dumps(P.json_safe({"type": "calibration", "stage": "motion", "quality": None,
                                              **status.to_message(limits)})))
            if status.give_up:
                msg = (f"No confident calibration after {status.elapsed_s:.0f} s ({status.message}) "
                       "Run Still and AA instead.")
                self._error("calibration_failed", msg)
                self._set_phase("idle", msg)
            elif self.store.last_t_s is not None:  # samples that came in meanwhile (a fast replay)
                self._motion_attempt(float(self.store.last_t_s))
            return
        self.calibration = P.json_safe(status.calibration.to_dict())
        self.calibration_status = "accepted"
        self.publish(P.dumps({"type": "calibration", "stage": "result", "status": "accepted",
                              "quality": self.calibration.get("quality")}))
        self._estimator = None
        self._strides.reset()
        self._set_phase("live", "Live (calibrated from the motion).")
        await self._start_estimator()

    # live ---------------------------------------------------------------------
    def _live_rows(self, rows: np.ndarray) -> None:
        if self._estimator_pending is not None:  # catch-up running in a thread
            self._estimator_pending.append((self.store.n_samples - len(rows), rows))
            return
        if self._estimator is None:
            return
        self._step_estimator(self._estimator, rows)

    def _step_estimator(self, est, rows: np.ndarray) -> None:
        """Raw stored rows (the next ones in the stream) through the estimator; angles out from the
        live start on. Interval means first go through the mover, which holds the last two back."""
        if self._mover is None:
            self._step_and_emit(est, rows)
            return
        first = self._mover.n_out
        rows = _push_rows(self._mover, rows)
        if len(rows):
            self._step_and_emit(est, rows, skip=max(0, self._live_from_sample - first))

    def _step_and_emit(self, est, rows: np.ndarray, skip: int = 0) -> None:
        """Rows at their time stamps through the estimator; the angles of all but the first ``skip``
        (samples from before the live start that the mover held back: stepped, not sent) go out."""
        deg = np.asarray(est.step(rows[:, 1:4], rows[:, 4:7], rows[:, 7:10], rows[:, 10:13]), float)
        flags = est.last_flags
        skip = min(skip, len(rows))
        if skip:
            rows, deg = rows[skip:], deg[skip:]
            flags = {k: np.asarray(v)[skip:] for k, v in (flags or {}).items()}
            if len(rows) == 0:
                return
        self._emit_angles(rows[:, 0], deg, rows, flags)

    def _emit_angles(self, t_s: np.ndarray, deg: np.ndarray, rows: np.ndarray,
                     flags: dict[str, np.ndarray] | None = None) -> None:
        self._angles_t.append(t_s)
        self._angles_deg.append(deg)
        for name, mask in (flags or {}).items():
            self._angle_flags[name] = self._angle_flags.get(name, 0) + int(np.count_nonzero(mask))
        self._strides.add(t_s, deg, rows[:, 10:13], rows[:, 7:10])
        now = time.monotonic()
        # token bucket: 50 messages/s on average, bursts of ANGLE_BURST absorb packet jitter
        self._tokens = min(ANGLE_BURST, self._tokens + (now - self._tokens_t) * ANGLE_MESSAGES_PER_S)
        self._tokens_t = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            self.flush_angles()
        elif self._flush_handle is None:
            wait_s = (1.0 - self._tokens) / ANGLE_MESSAGES_PER_S
            self._flush_handle = asyncio.get_running_loop().call_later(wait_s, self._timed_flush)

    def _timed_flush(self) -> None:
        self._flush_handle = None
        now = time.monotonic()
        self._tokens = max(0.0, min(ANGLE_BURST, self._tokens + (now - self._tokens_t) * ANGLE_MESSAGES_PER_S) - 1.0)
        self._tokens_t = now
        self.flush_angles()

    def flush_angles(self) -> None:
        if self._flush_handle is not None:
            self._flush_handle.cancel()
            self._flush_handle = None
        if not self._angles_t:
            return
        t = np.concatenate(self._angles_t)
        d = np.concatenate(self._angles_deg)
        flags, self._angles_t, self._angles_deg, self._angle_flags = self._angle_flags, [], [], {}
        self.publish(P.angle_message(t, d, flags))
        self._strides.maybe_run(self._spawn)

    def _calibration_object(self):
        from kneetrack.calibration import Calibration

        return Calibration.from_dict(self.calibration)

    async def _start_estimator(self) -> None:
        """Build the causal estimator and feed it the stream from its first sample (so the live
        angle equals offline processing of the stored stream); new packets wait meanwhile."""
        from kneetrack.estimators.fusion import StreamingKneeEstimator

        self._estimator_pending = []
        cal = self._calibration_object()
        declared_hz = float(self.sample_rate_hz or 1000.0)
        live_from = self._live_from_sample

        def catch_up():
            rows = self.store.read_rows()
            # offline processing uses the recording's median sample interval: so does live
            rate = 1.0 / float(np.median(np.diff(rows[:, 0]))) if len(rows) >= 100 else declared_hz
            est = StreamingKneeEstimator(cal, rate)
            mover = IntervalMeanMover(1.0 / declared_hz) if self.sample_timing == INTERVAL_MEAN else None
            old, backlog = rows[:live_from], rows[live_from:]
            if mover is not None:  # the stream is moved as a whole; the last two wait for the next packet
                moved = _push_rows(mover, rows)
                old, backlog = moved[:live_from], moved[live_from:]
            if len(old):
                est.step(old[:, 1:4], old[:, 4:7], old[:, 7:10], old[:, 10:13])
            return est, mover, backlog, len(rows), rate

        try:
            est, mover, backlog, n_read, rate = await asyncio.to_thread(catch_up)
        except Exception as exc:
            self._estimator_pending = None
            log.exception("estimator start failed")
            self._error("estimator_failed", f"could not start the live estimator ({exc}).", fatal=False)
            self._set_phase("ready", "Live estimation failed to start; see the error.")
            return
        if self.phase != "live" or self._estimator_pending is None:  # stopped while catching up
            return
        pending, self._estimator_pending = self._estimator_pending, None
        if mover is not None and abs(rate / declared_hz - 1.0) > REGULAR_TOLERANCE:
            self._error("rate_mismatch", f"the samples come at {rate:.1f} Hz but the gateway declared {declared_hz:g} Hz; "
                        "interval means are moved to their time stamps for the declared rate, so fix the "
                        "gateway's sample_rate_hz (stop the session first), or the angles may lag.")
        self._estimator, self._mover = est, mover
        self._strides.shank_axis = cal.flexion_axis_shank
        self._strides.on_window = self._side_check(cal)
        if len(backlog):  # already moved
            self._step_and_emit(est, backlog)
        for start, r in pending:  # packets stored while the catch-up ran (n_read samples); skip what it read
            skip = max(0, n_read - start)
            if skip < len(r):
                self._step_estimator(est, r[skip:])

    def _side_check(self, cal) -> Callable[[np.ndarray], None]:
        """Once per live segment: tell the viewers when the angle bends the wrong way (the
        session's leg is the other one: the still + AA calibration then mirrors flexion)."""
        from kneetrack.checks import mirrored_side_warning

        told = False

        def check(deg: np.ndarray) -> None:
            nonlocal told
            if told:
                return
            message = mirrored_side_warning(deg, cal, fix="set the session's leg to {other} and run Still and AA again")
            if message:
                told = True
                self._error("side_mismatch", message[0].upper() + message[1:], fatal=False)

        return check

    # ------------------------------------------------------------------ phases
    async def request_phase(self, phase: str) -> dict:
        handler = getattr(self, f"_req_{phase}")
        await handler()
        return self.snapshot()

    async def _req_still(self) -> None:
        if self.phase in ("live", "calibrating", "stopping"):
            raise PhaseConflict(f"cannot start Still while the session is {self.phase}; stop it first.")
        self._buf, self._buf_t0, self._still_cal = [], None, None
        self._set_phase("still", "Stand still with straight legs for 10 s.")

    async def _req_aa(self) -> None:
        if self.phase != "still_done" or self._still_cal is None:
            raise PhaseConflict("the AA-rotation comes after 10 s of still standing: press Still first.")
        self._buf, self._buf_t0 = [], None
        self._set_phase("aa", "Straight leg: lift it sideways and back, about 30 deg, for 20 s.")

    async def _req_accept(self) -> None:
        if self.phase != "review" or self.calibration is None:
            raise PhaseConflict("there is no calibration waiting for review; run Still and AA first.")
        self.calibration_status = "accepted"
        self._set_phase("ready", "Calibration accepted. Press Live when the athlete is ready.")
        self.publish(P.dumps({"type": "calibration", "stage": "result", "status": "accepted",
                              "quality": self.calibration.get("quality")}))
        self._spawn(self._store_calibration_recordings())

    async def _req_motion(self) -> None:
        if self.phase in ("live", "still", "aa", "calibrating", "motion_calibrating", "stopping"):
            raise PhaseConflict(f"cannot calibrate from the motion while the session is {self.phase}.")
        self.calibration, self.calibration_status, self._still_cal = None, "none", None
        self._live_from_sample = self.store.n_samples
        self._next_feedback_t, self._motion_previous = float("-inf"), None
        self._set_phase("motion_calibrating", "Stand still for 2 s with straight legs, then walk, run or squat: "
                        "the knee axis is found from the first seconds of motion.")

    async def _req_redo(self) -> None:
        if self.phase not in ("review", "still_done", "idle", "ready", "motion_calibrating"):
            raise PhaseConflict(f"cannot redo the calibration while the session is {self.phase}.")
        self.calibration, self.calibration_status = None, "none"
        self._still_cal = None
        self._set_phase("idle", "Calibration discarded. Press Still to start again.")

    async def _req_live(self) -> None:
        if self.phase == "live":
            return
        if self.phase in ("still", "aa", "calibrating", "stopping"):
            raise PhaseConflict(f"cannot go live while the session is {self.phase}.")
        if self.calibration is None or self.calibration_status != "accepted":
            info = await asyncio.to_thread(self.hooks.session_info, self.session_id) or {}
            if info.get("calibration"):
                self.calibration, self.calibration_status = info["calibration"], "accepted"
            else:
                raise PhaseConflict("there is no accepted calibration: run Still and AA and press Accept "
                                    "(or upload still and aa recordings to this session) before Live, or "
                                    "calibrate from the motion (phase 'motion').")
        self._live_from_sample = self.store.n_samples
        self._estimator = None
        self._strides.reset()
        self._set_phase("live", "Live.")
        await self._start_estimator()

    async def resume_after_restart(self) -> None:
        """After a server restart in the live phase, rebuild the estimator from the stored stream."""
        if self._resume_live:
            self._resume_live = False
            await self._start_estimator()

    async def _req_stop(self) -> None:
        if self.phase == "stopping":
            raise PhaseConflict("the session is already being stopped.")
        if self.store.n_samples < 2:
            raise PhaseConflict("nothing to store yet: no samples have arrived for this session.")
        self.flush_angles()
        self._estimator, self._estimator_pending, self._mover = None, None, None
        self._set_phase("stopping", "Storing the recording...")
        try:
            rec_id = await self._store_stream()
        except Exception as exc:
            log.exception("storing the live stream failed")
            self._error("store_failed", f"storing the stream failed ({exc}); the raw data is kept on the "
                        "server, press Stop again.")
            self._set_phase("idle", "Storing failed; press Stop again.")
            return
        self.recording_ids.append(rec_id)
        self._live_from_sample = 0
        self._set_phase("stopped", "Recording stored." if rec_id is not None else "Stream stored.")

    async def _store_stream(self) -> int | None:
        k = self.segment_index
        self.segment_index += 1
        meta = {"source": "live", "live_session_id": self.session_id, "segment": k, "gaps": self.gaps,
                "stream": self.meta, "windows": self.windows}
        if self.sample_timing == INTERVAL_MEAN:
            meta["values"] = ("acc and gyr moved from the gateway's interval means to their time stamps "
                              f"(raw stream: stream-{k:03d}.bin)")

        def work():
            from kneetrack.io.native_csv import write_native_csv

            rows = self._at_time_stamps(self.store.read_rows())
            csv_path = self.store.directory / f"live-{k:03d}.csv"
            write_native_csv(rows_to_recording(rows, self.side), csv_path)
            self.store.archive(f"stream-{k:03d}.bin")
            return self.hooks.store_recording(self.session_id, csv_path, role="trial", motion="live",
                                              meta=P.json_safe(meta))

        rec_id = await asyncio.to_thread(work)
        self.gaps, self.windows = [], {}
        return rec_id

    async def _store_calibration_recordings(self) -> None:
        """On accept, the still and AA slices also become recordings of the session."""
        def work():
            from kneetrack.io.native_csv import write_native_csv

            ids = {}
            for role in ("still", "aa"):
                t0, t1 = self.windows[role]
                path = self.store.directory / f"{role}-{self.segment_index:03d}.csv"
                write_native_csv(rows_to_recording(self._at_time_stamps(self._rows_between(t0, t1)), self.side), path)
                ids[role] = self.hooks.store_recording(self.session_id, path, role=role, motion=role,
                                                       meta={"source": "live", "window_s": [t0, t1]})
            return ids

        try:
            await asyncio.to_thread(work)
        except Exception:
            log.exception("storing the calibration recordings failed")

    async def close(self) -> None:
        self.flush_angles()
        for task in list(self._tasks):
            task.cancel()
        self.save()
        await asyncio.to_thread(self.store.close)


def _push_rows(mover: IntervalMeanMover, rows: np.ndarray) -> np.ndarray:
    """(n, 13) stored rows (t_s, then the 12 values) into the mover; the rows that are final now, moved."""
    t_s, values = mover.push(rows[:, 0], rows[:, 1:])
    return np.column_stack([t_s, values])


def aa_feedback_numbers(chunks: list[np.ndarray], still_cal) -> dict | None:
    """Live AA feedback from the samples so far: range (deg), peak rate, axis consistency."""
    from kneetrack.calibration import aa_quality

    rows = np.concatenate(chunks)
    if len(rows) < 10:
        return None

    w1 = (still_cal.R_Z_thigh @ (rows[:, 4:7] - still_cal.gyr_mean_thigh_rad_s).T).T
    w2 = (still_cal.R_Z_shank @ (rows[:, 10:13] - still_cal.gyr_mean_shank_rad_s).T).T
    q = aa_quality(w1, w2, rows[:, 1:4], rows[:, 7:10], rows[:, 0])
    for key in ("_axis", "_rate", "_dt"):
        q.pop(key, None)
    amplitude = q["range_deg"]
    hint = "good" if amplitude >= 20 and q["axis_consistency"] >= 0.8 else (
        "lift the leg further sideways" if amplitude < 20 else "move sideways only, keep the knee straight")
    return {"amplitude_deg": amplitude, "axis_consistency": q["axis_consistency"],
            "peak_rate_deg_s": q["peak_rate_deg_s"], "rate_ratio_shank_thigh": q["rate_ratio_shank_thigh"],
            "hint": hint}
