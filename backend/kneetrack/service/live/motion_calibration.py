"""The calibration from the motion (no still + AA): about once a second of device time, an
attempt on the stream since the request runs in a worker thread; progress goes to the
viewers, a confident calibration is accepted and the session goes live at once (the
estimator's catch-up then sends the angles since the request), and after too long without
one the session gives up and asks for still + AA."""

from __future__ import annotations

import asyncio
import logging
from typing import TYPE_CHECKING

from kneetrack.service.live import protocol as P
from kneetrack.service.live.state import CalibrationStatus
from kneetrack.service.live.store import rows_to_recording
from kneetrack.vocab import Phase

if TYPE_CHECKING:
    from kneetrack.service.live.session import LiveSession

log = logging.getLogger(__name__)

MOTION_ATTEMPT_INTERVAL_S = 1.0  # device time between attempts to calibrate from the motion
MOTION_ATTEMPT_MIN_SAMPLES = 10  # an attempt needs at least this many samples since the request


class MotionAttempts:
    """When an attempt runs, and running one in a worker thread (shared by the one-leg and the
    both-knees calibration from the motion): about once a second of device time, one at a time.
    (A replay faster than the attempts gets fewer of them; once it ends, none: the stream's own
    packets schedule them, as a live stream's do.)"""

    def __init__(self, sess: LiveSession):
        self.sess = sess
        self._next_attempt_t = 0.0
        self._running = False

    def attempt(self, t_last: float) -> None:
        """Called with the device time of the last stored sample; starts an attempt when one is due."""
        sess = self.sess
        if self._running or t_last < self._next_attempt_t:
            return
        if sess.store.n_samples - sess.state.live_from_sample < MOTION_ATTEMPT_MIN_SAMPLES:
            return  # the first packet(s) after the request: not yet a recording; the next packet tries
        self._next_attempt_t = t_last + MOTION_ATTEMPT_INTERVAL_S
        self._running = True
        sess.spawn(self._attempt_task())

    def _try_again(self) -> None:
        """After an attempt without a confident calibration: the samples that came in meanwhile (a fast
        replay), when an attempt is due for them."""
        if self.sess.store.last_t_s is not None:
            self.attempt(float(self.sess.store.last_t_s))

    async def _in_thread(self, work, what: str):
        """``work()`` in a worker thread -> its result; None when it crashed (said to the coach) or the
        session left this calibration meanwhile (the result is stale)."""
        sess = self.sess
        start = sess.state.live_from_sample
        try:
            return_value = await asyncio.to_thread(work)
        except Exception as exc:  # a bug, not the athlete: still say something useful
            log.exception("%s crashed", what)
            if sess.phase == Phase.MOTION_CALIBRATING:
                sess.error("calibration_failed", f"calibration from the motion failed unexpectedly ({exc}); "
                           "run Still and AA instead.")
                sess.set_phase(Phase.IDLE, "Calibration from the motion failed; run Still and AA instead.")
            return None
        finally:
            self._running = False
        if sess.phase != Phase.MOTION_CALIBRATING or sess.state.live_from_sample != start:
            return None
        return return_value

    async def _attempt_task(self) -> None:
        raise NotImplementedError


class MotionCalibration(MotionAttempts):
    """Attempts while the session is ``motion_calibrating``; a confident one goes live."""

    def __init__(self, sess: LiveSession):
        super().__init__(sess)
        self._previous = None  # the last fit the next attempt compares with

    def begin(self) -> None:
        """A new request: the next stored packet may try at once, with nothing to compare with."""
        self._next_attempt_t, self._previous = float("-inf"), None

    async def _attempt_task(self) -> None:
        """One attempt on the stream since the request (in a thread); a confident calibration goes
        live at once, and the angles since the request are sent first (the catch-up)."""
        from kneetrack.estimators.fusion.early_calibration import EarlyCalibrationLimits, try_early_calibration

        sess = self.sess
        limits, start, side = EarlyCalibrationLimits(), sess.state.live_from_sample, sess.side
        previous = self._previous

        def work():
            rows = sess.at_time_stamps(sess.store.read_rows(start))
            return try_early_calibration(rows_to_recording(rows, side), limits, previous)

        status = await self._in_thread(work, "calibration from the motion")
        if status is None:
            return
        self._previous = status.reference_for_next(previous, limits)
        if status.calibration is None:
            sess.publish(P.dumps(P.json_safe({"type": "calibration", "stage": "motion", "quality": None,
                                              **status.to_message(limits)})))
            if status.give_up:
                msg = (f"No confident calibration after {status.elapsed_s:.0f} s ({status.message}) "
                       "Run Still and AA instead.")
                sess.error("calibration_failed", msg)
                sess.set_phase(Phase.IDLE, msg)
            else:
                self._try_again()
            return
        sess.state.calibration = P.json_safe(status.calibration.to_dict())
        sess.state.calibration_status = CalibrationStatus.ACCEPTED
        sess.publish(P.dumps({"type": "calibration", "stage": "result", "status": CalibrationStatus.ACCEPTED.value,
                              "quality": sess.state.calibration.get("quality")}))
        await sess.go_live("Live (calibrated from the motion).")
