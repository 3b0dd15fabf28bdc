"""The live estimator: the causal knee-angle estimator of the live phase. On start it catches
up on the stored stream in a worker thread (so the live angle equals offline processing of the
stored stream) while new packets wait; then each stored packet steps it, and its angles from
the live start on go to the session's ``emit`` (the pacer and the strides)."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from kneetrack.io.timing import INTERVAL_MEAN, REGULAR_TOLERANCE, IntervalMeanMover
from kneetrack.service.live.rows import T, push_rows, sensor_arrays
from kneetrack.vocab import Phase

if TYPE_CHECKING:
    from kneetrack.calibration import Calibration
    from kneetrack.service.live.session import LiveSession

log = logging.getLogger(__name__)

# (t_s, knee flexion deg, rows, health flags) of the angles to send
Emit = Callable[[np.ndarray, np.ndarray, np.ndarray, "dict[str, np.ndarray] | None"], None]


class LiveEstimator:
    """The session's estimator while live: ``start()`` (catch-up), then ``feed()`` per stored packet."""

    def __init__(self, sess: LiveSession, emit: Emit, on_started: Callable[[Calibration], None]):
        self.sess = sess
        self.emit = emit
        self.on_started = on_started
        self._estimator = None
        self._mover: IntervalMeanMover | None = None  # interval means -> time stamps, for the estimator
        self._pending: list[tuple[int, np.ndarray]] | None = None  # (first sample index, rows) during catch-up

    def discard(self) -> None:
        """Forget the estimator (a new live stretch builds its own)."""
        self._estimator = None

    def stop(self) -> None:
        """Forget everything, a catch-up running included (its result is then dropped)."""
        self._estimator, self._pending, self._mover = None, None, None

    async def start(self, *, resume: bool = False) -> None:
        """Build the causal estimator and feed it the stream from its first sample (so the live
        angle equals offline processing of the stored stream); new packets wait meanwhile.

        ``resume``: the session was live before this process opened it (a restart, or it comes from
        another server process): the angles of what is stored went out already (or to nobody), so
        the catch-up sends none of them; the viewers get the angles of new packets only."""
        from kneetrack.calibration import Calibration
        from kneetrack.estimators.fusion.compiled import CompiledKneeEstimator  # loaded by preload()

        sess = self.sess
        self._pending = []
        cal = Calibration.from_dict(sess.state.calibration)
        declared_hz = float(sess.sample_rate_hz or 1000.0)
        live_from = sess.state.live_from_sample

        def catch_up():
            rows = sess.store.read_rows()
            n_read = len(rows)  # raw stored samples (the mover holds its last two back)
            # offline processing uses the recording's median sample interval: so does live
            rate = 1.0 / float(np.median(np.diff(rows[:, T]))) if len(rows) >= 100 else declared_hz
            est = CompiledKneeEstimator(cal, rate)  # the numbers of StreamingKneeEstimator, compiled
            mover = IntervalMeanMover(1.0 / declared_hz) if sess.sample_timing == INTERVAL_MEAN else None
            if mover is not None:  # the stream is moved as a whole; the last two wait for the next packet
                rows = push_rows(mover, rows)
            split = len(rows) if resume else live_from
            old, backlog = rows[:split], rows[split:]
            if len(old):
                est.step(*sensor_arrays(old), t_s=old[:, T])
            return est, mover, backlog, n_read, rate

        try:
            est, mover, backlog, n_read, rate = await asyncio.to_thread(catch_up)
        except Exception as exc:
            self._pending = None
            log.exception("estimator start failed")
            sess.error("estimator_failed", f"could not start the live estimator ({exc}).", fatal=False)
            sess.set_phase(Phase.READY, "Live estimation failed to start; see the error.")
            return
        if sess.phase != Phase.LIVE or self._pending is None:  # stopped while catching up
            return
        pending, self._pending = self._pending, None
        if mover is not None and abs(rate / declared_hz - 1.0) > REGULAR_TOLERANCE:
            sess.error("rate_mismatch", f"the samples come at {rate:.1f} Hz but the gateway declared {declared_hz:g} Hz; "
                       "interval means are moved to their time stamps for the declared rate, so fix the "
                       "gateway's sample_rate_hz (stop the session first), or the angles may lag.")
        self._estimator, self._mover = est, mover
        self.on_started(cal)
        if len(backlog):  # already moved
            self._step_and_emit(est, backlog)
        for start, r in pending:  # packets stored while the catch-up ran (n_read samples); skip what it read
            skip = max(0, n_read - start)
            if skip < len(r):
                self._step(est, r[skip:])

    def feed(self, rows: np.ndarray) -> None:
        """The rows of the packets just stored (the newest ``len(rows)`` samples of the store)."""
        if self._pending is not None:  # catch-up running in a thread
            self._pending.append((self.sess.store.n_samples - len(rows), rows))
            return
        if self._estimator is None:
            return
        self._step(self._estimator, rows)

    def _step(self, est, rows: np.ndarray) -> None:
        """Raw stored rows (the next ones in the stream) through the estimator; angles out from the
        live start on. Interval means first go through the mover, which holds the last two back."""
        if self._mover is None:
            self._step_and_emit(est, rows)
            return
        first = self._mover.n_out
        rows = push_rows(self._mover, rows)
        if len(rows):
            self._step_and_emit(est, rows, skip=max(0, self.sess.state.live_from_sample - first))

    def _step_and_emit(self, est, rows: np.ndarray, skip: int = 0) -> None:
        """Rows at their time stamps through the estimator; the angles of all but the first ``skip``
        (samples from before the live start that the mover held back: stepped, not sent) go out."""
        deg = np.asarray(est.step(*sensor_arrays(rows), t_s=rows[:, T]), float)
        flags = est.last_flags
        skip = min(skip, len(rows))
        if skip:
            rows, deg = rows[skip:], deg[skip:]
            flags = {k: np.asarray(v)[skip:] for k, v in (flags or {}).items()}
            if len(rows) == 0:
                return
        self.emit(rows[:, T], deg, rows, flags)


def preload() -> None:
    """Import the compiled estimator and frame kernel (numba and its cached kernels: ~1 s) at server start, not in
    the first session's live start on the event loop; a module-level import would also burden
    every importer of the live package (``kneetrack gateway`` on a small computer)."""
    import kneetrack.estimators.fusion.compiled  # noqa: F401
    from kneetrack.service.live import frame_kernel

    frame_kernel.install()  # the binary frames' rows and checks in one compiled call


def side_check(cal: Calibration, warn: Callable[[str], None]) -> Callable[[np.ndarray], None]:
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
            warn(message[0].upper() + message[1:])

    return check
