"""The coach's phase requests on a live session (still, AA, accept, redo, motion, live, stop): what
each does once :data:`kneetrack.service.live.phases.RULES` allows it in the current phase. A mixin
of :class:`kneetrack.service.live.session.LiveSession` (it uses the session's rooms)."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable

from kneetrack.service.live import phases
from kneetrack.service.live import protocol as P
from kneetrack.service.live.both_calibration import aa_prompt
from kneetrack.service.live.phases import PhaseConflict
from kneetrack.service.live.state import CalibrationStatus
from kneetrack.vocab import Phase, PhaseRequest

log = logging.getLogger(__name__)

NO_SENSORS = ("the sensors are not connected, so there is nothing to record: start the sensor gateway "
              "and wait until the page says the sensors are connected, then press Start again.")
# timed steps that record the sensors from the request on: refused, with why, when no gateway is
# connected (a countdown that cannot run). The calibration from the motion is not timed: it waits for
# the motion, so it may be asked for before the sensors connect (the page says it waits for them).
_NEED_SENSORS = frozenset({PhaseRequest.STILL, PhaseRequest.AA})


class PhaseRequests:
    """The request handlers of :class:`LiveSession` (``request_phase`` runs one)."""

    async def request_phase(self, phase: str) -> dict:
        """A coach's request (:class:`PhaseRequest`) -> the new snapshot; :class:`PhaseConflict`
        when it does not fit the phase (:data:`phases.RULES`) or the session's state."""
        request = PhaseRequest(phase)
        phases.check(request, self.phase)
        if request in _NEED_SENSORS and not self.gateway_connected:
            raise PhaseConflict(NO_SENSORS)
        await _HANDLERS[request](self)
        return self.snapshot()

    async def _req_still(self) -> None:
        self._still_aa.begin_still()
        self.set_phase(Phase.STILL, "Stand still on both straight legs for 10 s (once for both knees)." if self.bilateral
                       else "Stand still with straight legs for 10 s.")

    async def _req_aa(self) -> None:
        if self._still_aa.still_cal is None:
            raise PhaseConflict(phases.RULES[PhaseRequest.AA].refusal)
        leg = self._still_aa.begin_aa()  # both knees: the left leg's AA, then the right's
        self.set_phase(Phase.AA, aa_prompt(leg) if self.bilateral else
                       "Straight leg: lift it sideways and back, about 30 deg, for 20 s.")

    async def _req_accept(self) -> None:
        if self.state.calibration is None:
            raise PhaseConflict(phases.RULES[PhaseRequest.ACCEPT].refusal)
        self.state.calibration_status = CalibrationStatus.ACCEPTED
        self.set_phase(Phase.READY, "Calibration accepted. Press Live when the athlete is ready.")
        self.publish(P.dumps({"type": "calibration", "stage": "result", "status": CalibrationStatus.ACCEPTED.value,
                              "quality": self.state.calibration.get("quality")}))
        self.spawn(self._recorder.store_calibration_windows())

    async def _req_motion(self) -> None:
        self.state.calibration, self.state.calibration_status = None, CalibrationStatus.NONE
        self._still_aa.still_cal = None
        self.state.live_from_sample = self.store.n_samples
        self._motion.begin()
        self.set_phase(Phase.MOTION_CALIBRATING, "Stand still for 2 s with straight legs, then walk, run or squat: "
                       "the knee axis is found from the first seconds of motion.")

    async def _req_redo(self) -> None:
        self.state.calibration, self.state.calibration_status = None, CalibrationStatus.NONE
        self._still_aa.still_cal = None
        self.set_phase(Phase.IDLE, "Calibration discarded. Press Still to start again.")

    async def _req_live(self) -> None:
        if self.phase == Phase.LIVE:
            return
        if self.state.calibration is None or self.state.calibration_status != CalibrationStatus.ACCEPTED:
            info = await asyncio.to_thread(self.hooks.session_info, self.session_id) or {}
            if info.get("calibration") and (not self.bilateral or "legs" in info["calibration"]):
                self.state.calibration, self.state.calibration_status = info["calibration"], CalibrationStatus.ACCEPTED
            else:
                raise PhaseConflict("there is no accepted calibration: run Still and AA and press Accept "
                                    "(or upload still and aa recordings to this session) before Live, or "
                                    "calibrate from the motion (phase 'motion').")
        self.state.live_from_sample = self.store.n_samples
        await self.go_live("Live.")

    async def _req_stop(self) -> None:
        if self.store.n_samples < 2:
            raise PhaseConflict("nothing to store yet: no samples have arrived for this session.")
        self.flush_angles()
        self._estimator.stop()
        self.set_phase(Phase.STOPPING, "Storing the recording...")
        await self._strides.finish()  # the strides not yet published, the stream's tail included
        try:
            rec_id = await self._recorder.store_stream()
        except Exception as exc:
            log.exception("storing the live stream failed")
            self.error("store_failed", f"storing the stream failed ({exc}); the raw data is kept on the "
                       "server, press Stop again.")
            self.set_phase(Phase.IDLE, "Storing failed; press Stop again.")
            return
        self.state.recording_ids.append(rec_id)
        self.state.live_from_sample = 0
        self._sequencer.last_t_s = self.store.last_t_s  # a new segment: its time may start anywhere
        self.set_phase(Phase.STOPPED, "Recording stored." if rec_id is not None else "Stream stored.")


# the handler of each phase request, after phases.check has allowed it, after phases.check has allowed it
_HANDLERS: dict[PhaseRequest, Callable[[PhaseRequests], Awaitable[None]]] = {
    PhaseRequest.STILL: PhaseRequests._req_still,
    PhaseRequest.AA: PhaseRequests._req_aa,
    PhaseRequest.ACCEPT: PhaseRequests._req_accept,
    PhaseRequest.REDO: PhaseRequests._req_redo,
    PhaseRequest.MOTION: PhaseRequests._req_motion,
    PhaseRequest.LIVE: PhaseRequests._req_live,
    PhaseRequest.STOP: PhaseRequests._req_stop,
}
