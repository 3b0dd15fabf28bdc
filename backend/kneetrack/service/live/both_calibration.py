"""The still + AA calibration of both knees: still standing ONCE for both legs (10 s; stopped when
either leg moves), then the AA rotation of the left leg (20 s), then that of the right leg (20 s);
then each leg's calibration (:func:`kneetrack.calibration.calibrate` on that leg's sensors) in a worker
thread, put up for review as one result with a quality per leg. The coach presses AA once per leg:
after the left AA the session is back in ``still_done`` and the state's ``aa_leg`` says ``right``.

Same interface to the session as the one-leg :class:`~kneetrack.service.live.still_aa.StillAACalibration`
(``begin_still``, ``begin_aa``, ``collect``, ``still_cal``); the state's windows are ``still``,
``aa_left`` and ``aa_right``. Durations are device time."""

from __future__ import annotations

import asyncio
import logging
from typing import TYPE_CHECKING

import numpy as np

from kneetrack.bilateral import LEGS
from kneetrack.errors import CalibrationError, KneetrackError
from kneetrack.service.live import protocol as P
from kneetrack.service.live.legs import leg_rows
from kneetrack.service.live.rows import T
from kneetrack.service.live.state import CalibrationStatus
from kneetrack.service.live.still_aa import (
    AA_DURATION_S,
    FEEDBACK_INTERVAL_S,
    STILL_DURATION_S,
    STILL_WINDOW_S,
    aa_feedback_numbers,
    buffer_window,
)
from kneetrack.service.live.store import rows_to_recording
from kneetrack.vocab import Phase

if TYPE_CHECKING:
    from kneetrack.service.live.session import LiveSession

log = logging.getLogger(__name__)

AA_PROMPT = "{Leg} leg's AA-rotation: stand on the {other} leg, lift the straight {leg} leg sideways and back, about 30 deg, for 20 s."


def aa_prompt(leg: str) -> str:
    other = "right" if leg == "left" else "left"
    return AA_PROMPT.format(Leg=leg.capitalize(), leg=leg, other=other)


class BothStillAA:
    """Still once, then each leg's AA in turn, then review (both knees)."""

    def __init__(self, sess: LiveSession):
        self.sess = sess
        self.still_cal: dict | None = None  # leg -> the still step's result, which the AA steps need
        self.aa_leg: str | None = None  # the leg whose AA is collected now, or comes next
        self._buf: list[np.ndarray] = []
        self._buf_t0: float | None = None
        self._next_feedback_t = 0.0
        self._feedback_running = False

    def begin_still(self) -> None:
        self._buf, self._buf_t0, self.still_cal, self.aa_leg = [], None, None, None
        self.sess.state.windows = {}

    def begin_aa(self) -> str:
        """The next leg's AA starts (-> that leg)."""
        self._buf, self._buf_t0 = [], None
        self.aa_leg = "right" if "aa_left" in self.sess.state.windows else "left"
        return self.aa_leg

    def collect(self, rows: np.ndarray) -> None:
        """Stored (n, 25) rows during the still or aa phase."""
        sess = self.sess
        phase = sess.phase
        duration = STILL_DURATION_S if phase == Phase.STILL else AA_DURATION_S
        done, t_last, elapsed = buffer_window(self, rows, duration, sess.sample_rate_hz)
        if phase == Phase.STILL and not self._still_ok(t_last, elapsed):
            return
        if done:
            collected = np.concatenate(self._buf)
            self._buf, self._buf_t0 = [], None
            window = [float(collected[0, T]), float(collected[-1, T])]
            if phase == Phase.STILL:
                sess.state.windows["still"] = window
                self._finish_still(collected)
            else:
                sess.state.windows[f"aa_{self.aa_leg}"] = window
                self._finish_aa()
        elif t_last >= self._next_feedback_t and phase == Phase.AA:
            self._next_feedback_t = t_last + FEEDBACK_INTERVAL_S
            self._aa_feedback(elapsed)

    # ------------------------------------------------------------------ still
    def _still_ok(self, t_last: float, elapsed: float) -> bool:
        from kneetrack.calibration import CalibrationLimits, still_quality

        if t_last < self._next_feedback_t:
            return True
        sess = self.sess
        self._next_feedback_t = t_last + FEEDBACK_INTERVAL_S
        recent = np.concatenate(self._buf[-200:])
        recent = recent[recent[:, T] >= t_last - STILL_WINDOW_S]
        if len(recent) < 3:
            return True
        worst, worst_acc, worst_leg = 0.0, 0.0, LEGS[0]
        for leg in LEGS:
            q = still_quality(rows_to_recording(leg_rows(recent, leg), leg))
            gyr = max(q["thigh_gyr_rms_deg_s"], q["shank_gyr_rms_deg_s"])
            if gyr > worst:
                worst, worst_leg = gyr, leg
            worst_acc = max(worst_acc, q["thigh_acc_norm_sd_m_s2"], q["shank_acc_norm_sd_m_s2"])
        lim = CalibrationLimits()
        sess.publish(P.dumps(P.json_safe({
            "type": "calibration", "stage": "still", "progress": min(1.0, elapsed / STILL_DURATION_S),
            "elapsed_s": elapsed, "duration_s": STILL_DURATION_S, "gyr_rms_deg_s": worst,
            "acc_norm_sd_m_s2": worst_acc, "quality": None, "leg": "both"})))
        if worst > lim.still_max_gyr_rms_deg_s or worst_acc > lim.still_max_acc_norm_sd_m_s2:
            self._buf, self._buf_t0 = [], None
            msg = (f"The athlete moved during still standing (the {worst_leg} leg turning at {worst:.0f} deg/s RMS, "
                   f"limit {lim.still_max_gyr_rms_deg_s:.0f}). Stand still on both straight legs and press Still again.")
            sess.error("still_moved", msg)
            sess.set_phase(Phase.IDLE, msg)
            return False
        return True

    def _finish_still(self, rows: np.ndarray) -> None:
        from kneetrack.calibration import calibrate_still

        sess = self.sess
        try:
            cals = {leg: calibrate_still(rows_to_recording(leg_rows(rows, leg), leg)) for leg in LEGS}
        except (CalibrationError, KneetrackError) as exc:
            sess.error("still_failed", str(exc), quality=P.json_safe(getattr(exc, "quality", {})))
            sess.set_phase(Phase.IDLE, str(exc))
            return
        self.still_cal, self.aa_leg = cals, "left"
        sess.publish(P.dumps(P.json_safe({"type": "calibration", "stage": "still", "progress": 1.0, "status": "done",
                                          "leg": "both", "quality": {leg: cals[leg].quality for leg in LEGS}})))
        sess.set_phase(Phase.STILL_DONE, "Still standing recorded for both legs. Next: the left leg's AA-rotation (20 s).")

    # ------------------------------------------------------------------ AA
    def _aa_feedback(self, elapsed: float) -> None:
        if self.still_cal is None or not self._buf or self._feedback_running:
            return
        self._feedback_running = True
        self.sess.spawn(self._aa_feedback_task(list(self._buf), self.aa_leg, elapsed))

    async def _aa_feedback_task(self, chunks: list[np.ndarray], leg: str, elapsed: float) -> None:
        try:
            q = await asyncio.to_thread(aa_feedback_numbers, [leg_rows(np.concatenate(chunks), leg)],
                                        self.still_cal[leg])
        except Exception:  # feedback is advisory; the final calibration reports real errors
            log.exception("aa feedback failed")
            return
        finally:
            self._feedback_running = False
        if self.sess.phase == Phase.AA and self.aa_leg == leg and q is not None:
            self.sess.publish(P.dumps(P.json_safe({
                "type": "calibration", "stage": "aa", "leg": leg, "progress": min(1.0, elapsed / AA_DURATION_S),
                "elapsed_s": elapsed, "duration_s": AA_DURATION_S, "quality": None, **q})))

    def _finish_aa(self) -> None:
        sess = self.sess
        if self.aa_leg == "left":
            self.aa_leg = "right"
            sess.set_phase(Phase.STILL_DONE, "Left leg's AA recorded. Next: the right leg's AA-rotation (20 s).")
            return
        sess.set_phase(Phase.CALIBRATING, "Computing the calibration of both legs...")
        sess.spawn(self._calibrate_task(dict(sess.state.windows)))

    async def _calibrate_task(self, windows: dict) -> None:
        from kneetrack.calibration import calibrate

        sess = self.sess

        def work():
            still = sess.at_time_stamps(sess.rows_between(*windows["still"]))
            cals, feedback = {}, {}
            for leg in LEGS:
                aa = sess.at_time_stamps(sess.rows_between(*windows[f"aa_{leg}"]))
                try:
                    feedback[leg] = aa_feedback_numbers([leg_rows(aa, leg)], self.still_cal[leg])
                except Exception:  # advisory only
                    log.exception("final aa feedback failed")
                try:
                    cals[leg] = calibrate(rows_to_recording(leg_rows(still, leg), leg),
                                          rows_to_recording(leg_rows(aa, leg), leg), side=leg)
                except (CalibrationError, KneetrackError) as exc:
                    raise CalibrationError(f"{leg} leg: {exc}") from exc
            return cals, feedback

        try:
            cals, feedback = await asyncio.to_thread(work)
        except (CalibrationError, KneetrackError) as exc:
            if sess.phase == Phase.CALIBRATING:
                sess.publish(P.dumps({"type": "calibration", "stage": "result", "status": "failed", "quality": {},
                                      "message": str(exc)}))
                sess.error("calibration_failed", str(exc))
                sess.set_phase(Phase.IDLE, str(exc))
            return
        except Exception as exc:  # a bug, not the athlete: still say something useful
            log.exception("calibration of both legs crashed")
            if sess.phase == Phase.CALIBRATING:
                sess.error("calibration_failed", f"calibration failed unexpectedly ({exc}); press Still to retry.")
                sess.set_phase(Phase.IDLE, "Calibration failed; press Still to retry.")
            return
        if sess.phase != Phase.CALIBRATING:  # stopped or restarted meanwhile: the result is stale
            return
        for leg in LEGS:
            if feedback.get(leg):
                sess.publish(P.dumps(P.json_safe({"type": "calibration", "stage": "aa", "leg": leg, "progress": 1.0,
                                                  "elapsed_s": AA_DURATION_S, "duration_s": AA_DURATION_S,
                                                  "quality": None, **feedback[leg]})))
        sess.state.calibration = both_calibration_dict(cals)
        sess.state.calibration_status = CalibrationStatus.REVIEW
        sess.publish(P.dumps({"type": "calibration", "stage": "result", "status": CalibrationStatus.REVIEW.value,
                              "quality": sess.state.calibration.get("quality")}))
        sess.set_phase(Phase.REVIEW, "Calibration of both legs done: check the quality, then Accept or Redo.")


def both_calibration_dict(cals: dict) -> dict:
    """The session state's calibration of both knees: ``{"side": "both", "legs": {leg: Calibration.to_dict()},
    "quality": {leg: quality}}`` (JSON-safe)."""
    legs = {leg: P.json_safe(cals[leg].to_dict()) for leg in LEGS}
    return {"side": "both", "legs": legs, "quality": {leg: legs[leg].get("quality") for leg in LEGS}}
