"""The calibration from the motion for both knees: the one-leg attempt
(:func:`kneetrack.estimators.fusion.early_calibration.try_early_calibration`) on each leg's sensors,
about once a second of device time, in a worker thread. A leg that is confident keeps its
calibration; once both are, the calibration of both knees is accepted and the session goes live
(the catch-up sends the angles since the request). Progress messages carry the ``leg``; after the
give-up time without both legs confident the session asks for still + AA. Same interface to the
session as :class:`kneetrack.service.live.motion_calibration.MotionCalibration`."""

from __future__ import annotations

from typing import TYPE_CHECKING

from kneetrack.bilateral import LEGS
from kneetrack.service.live import protocol as P
from kneetrack.service.live.both_calibration import both_calibration_dict
from kneetrack.service.live.legs import leg_rows
from kneetrack.service.live.motion_calibration import MotionAttempts
from kneetrack.service.live.state import CalibrationStatus
from kneetrack.service.live.store import rows_to_recording
from kneetrack.vocab import Phase

if TYPE_CHECKING:
    from kneetrack.service.live.session import LiveSession


class BothMotionCalibration(MotionAttempts):
    """Attempts on both legs while the session is ``motion_calibrating``."""

    def __init__(self, sess: LiveSession):
        super().__init__(sess)
        self._previous: dict = {}
        self._found: dict = {}  # leg -> its confident calibration

    def begin(self) -> None:
        self._next_attempt_t, self._previous, self._found = float("-inf"), {}, {}

    async def _attempt_task(self) -> None:
        from kneetrack.estimators.fusion.early_calibration import EarlyCalibrationLimits, try_early_calibration

        sess = self.sess
        limits, start = EarlyCalibrationLimits(), sess.state.live_from_sample
        todo = [leg for leg in LEGS if leg not in self._found]
        previous = dict(self._previous)

        def work():
            rows = sess.at_time_stamps(sess.store.read_rows(start))
            return {leg: try_early_calibration(rows_to_recording(leg_rows(rows, leg), leg), limits, previous.get(leg))
                    for leg in todo}

        statuses = await self._in_thread(work, "calibration of both legs from the motion")
        if statuses is None:
            return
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
        else:
            self._try_again()
