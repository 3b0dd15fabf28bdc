"""The calibration from the motion for both knees: the one-leg attempt
(:func:`kneetrack.estimators.fusion.early_calibration.try_early_calibration`) on each leg's sensors,
about once a second of device time, in a worker thread. A leg that is confident keeps its
calibration; once both are, the calibration of both knees is accepted and the session goes live
(the catch-up sends the angles since the request). Progress messages carry the ``leg``; after the
give-up time without both legs confident the session asks for still + AA. Same interface to the
session as :class:`kneetrack.service.live.motion_calibration.MotionCalibration`."""

from __future__ import annotations

import asyncio
import logging
from typing import TYPE_CHECKING

from kneetrack.bilateral import LEGS
from kneetrack.service.live import protocol as P
from kneetrack.service.live.both_calibration import both_calibration_dict
from kneetrack.service.live.legs import leg_rows
from kneetrack.service.live.motion_calibration import MOTION_ATTEMPT_INTERVAL_S, MOTION_ATTEMPT_MIN_SAMPLES
from kneetrack.service.live.state import CalibrationStatus
from kneetrack.service.live.store import rows_to_recording
from kneetrack.vocab import Phase

if TYPE_CHECKING:
    from kneetrack.service.live.session import LiveSession

log = logging.getLogger(__name__)


class BothMotionCalibration:
    """Attempts on both legs while the session is ``motion_calibrating``."""

    def __init__(self, sess: LiveSession):
        self.sess = sess
        self._next_attempt_t = 0.0
        self._running = False
        self._previous: dict = {}
        self._found: dict = {}  # leg -> its confident calibration

    def begin(self) -> None:
        self._next_attempt_t, self._previous, self._found = float("-inf"), {}, {}

    def attempt(self, t_last: float, *, new_samples: bool = False) -> None:
        """An attempt about once a second of device time; ``new_samples``: right after the last attempt,
        on the samples that came in while it ran (a replay faster than the attempts, whose last
        samples would otherwise never be tried once the stream ends)."""
        sess = self.sess
        if self._running or (t_last < self._next_attempt_t and not new_samples):
            return
        if sess.store.n_samples - sess.state.live_from_sample < MOTION_ATTEMPT_MIN_SAMPLES:
            return
        self._next_attempt_t = t_last + MOTION_ATTEMPT_INTERVAL_S
        self._running = True
        sess.spawn(self._attempt_task())

    async def _attempt_task(self) -> None:
        from kneetrack.estimators.fusion.early_calibration import EarlyCalibrationLimits, try_early_calibration

        sess = self.sess
        limits, start = EarlyCalibrationLimits(), sess.state.live_from_sample
        todo = [leg for leg in LEGS if leg not in self._found]
        previous = dict(self._previous)
        n_tried = sess.store.n_samples

        def work():
            rows = sess.at_time_stamps(sess.store.read_rows(start))
            return {leg: try_early_calibration(rows_to_recording(leg_rows(rows, leg), leg), limits, previous.get(leg))
                    for leg in todo}

        try:
            statuses = await asyncio.to_thread(work)
        except Exception as exc:  # a bug, not the athlete: still say something useful
            log.exception("calibration of both legs from the motion crashed")
            if sess.phase == Phase.MOTION_CALIBRATING:
                sess.error("calibration_failed", f"calibration from the motion failed unexpectedly ({exc}); "
                           "run Still and AA instead.")
                sess.set_phase(Phase.IDLE, "Calibration from the motion failed; run Still and AA instead.")
            return
        finally:
            self._running = False
        if sess.phase != Phase.MOTION_CALIBRATING or sess.state.live_from_sample != start:
            return  # stopped or restarted meanwhile: the result is stale
        give_up = False
        for leg, status in statuses.items():
            self._previous[leg] = status.reference_for_next(previous.get(leg), limits)
            if status.calibration is not None:
                self._found[leg] = status.calibration
                continue
            sess.publish(P.dumps(P.json_safe({"type": "calibration", "stage": "motion", "leg": leg, "quality": None,
                                              **status.to_message(limits)})))
            if status.give_up:
                give_up = f"{leg} leg: {status.message}"
        if len(self._found) == len(LEGS):
            sess.state.calibration = both_calibration_dict(self._found)
            sess.state.calibration_status = CalibrationStatus.ACCEPTED
            sess.publish(P.dumps({"type": "calibration", "stage": "result", "status": CalibrationStatus.ACCEPTED.value,
                                  "quality": sess.state.calibration.get("quality")}))
            await sess.go_live("Live, both knees (calibrated from the motion).")
        elif give_up:
            msg = f"No confident calibration of both legs from the motion ({give_up}) Run Still and AA instead."
            sess.error("calibration_failed", msg)
            sess.set_phase(Phase.IDLE, msg)
        elif sess.store.last_t_s is not None:  # samples that came in meanwhile (a fast replay)
            self.attempt(float(sess.store.last_t_s), new_samples=sess.store.n_samples > n_tried)
