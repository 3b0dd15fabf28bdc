"""The still + AA calibration step: collects 10 s of still standing (stopped when the athlete
moves) and 20 s of AA rotation from the stored packets, sends the coach feedback while it
collects (motion during still, the AA's range and axis consistency), then computes the
calibration in a worker thread and puts it up for review. Durations are device time."""

from __future__ import annotations

import asyncio
import logging
from typing import TYPE_CHECKING

import numpy as np

from kneetrack.errors import CalibrationError, KneetrackError
from kneetrack.service.live import protocol as P
from kneetrack.service.live.rows import SHANK_ACC, SHANK_GYR, THIGH_ACC, THIGH_GYR, T
from kneetrack.service.live.state import CalibrationStatus
from kneetrack.service.live.store import rows_to_recording
from kneetrack.vocab import Phase

if TYPE_CHECKING:
    from kneetrack.service.live.session import LiveSession

log = logging.getLogger(__name__)

STILL_DURATION_S = 10.0
AA_DURATION_S = 20.0
FEEDBACK_INTERVAL_S = 0.25  # device time between calibration feedback messages
STILL_WINDOW_S = 1.0  # motion check window during still


def buffer_window(owner, rows: np.ndarray, duration_s: float, rate_hz: float | None) -> tuple[bool, float, float]:
    """Adds stored ``rows`` to ``owner``'s window (``_buf``, ``_buf_t0``, ``_next_feedback_t``: the
    one-leg and the both-knees still/AA steps) up to ``duration_s`` of device time from its first
    sample -> (done, t of the last sample kept, seconds collected)."""
    if owner._buf_t0 is None:
        owner._buf_t0 = float(rows[0, T])
        owner._next_feedback_t = owner._buf_t0
    rows = rows[rows[:, T] < owner._buf_t0 + duration_s]
    if len(rows):
        owner._buf.append(rows)
    t_last = float(owner._buf[-1][-1, T]) if owner._buf else owner._buf_t0
    elapsed = t_last - owner._buf_t0
    return len(rows) == 0 or elapsed >= duration_s - 1.5 / (rate_hz or 1000.0), t_last, elapsed


class StillAACalibration:
    """The session's still and AA collection, from ``begin_still()`` to the review."""

    def __init__(self, sess: LiveSession):
        self.sess = sess
        self.still_cal = None  # the still step's result, which the AA step needs
        self._buf: list[np.ndarray] = []
        self._buf_t0: float | None = None
        self._next_feedback_t = 0.0
        self._aa_feedback_running = False
        self._final_aa_feedback: dict | None = None

    def begin_still(self) -> None:
        self._buf, self._buf_t0, self.still_cal = [], None, None

    def begin_aa(self) -> str | None:
        self._buf, self._buf_t0 = [], None
        return None  # (one leg: no leg to name)

    def collect(self, rows: np.ndarray) -> None:
        """Stored rows during the still or aa phase."""
        sess = self.sess
        phase = sess.phase
        duration = STILL_DURATION_S if phase == Phase.STILL else AA_DURATION_S
        done, t_last, elapsed = buffer_window(self, rows, duration, sess.sample_rate_hz)
        if phase == Phase.STILL and not self._still_motion_ok(t_last, elapsed):
            return
        if done:
            collected = np.concatenate(self._buf)
            sess.state.windows[phase.value] = [float(collected[0, T]), float(collected[-1, T])]
            self._buf, self._buf_t0 = [], None
            if phase == Phase.STILL:
                self._finish_still(collected)
            else:
                self._finish_aa(collected)
        elif t_last >= self._next_feedback_t:
            self._next_feedback_t = t_last + FEEDBACK_INTERVAL_S
            if phase == Phase.AA:
                self._aa_feedback(elapsed)

    def _still_motion_ok(self, t_last: float, elapsed: float) -> bool:
        from kneetrack.calibration import CalibrationLimits, still_quality

        if t_last < self._next_feedback_t:
            return True
        sess = self.sess
        self._next_feedback_t = t_last + FEEDBACK_INTERVAL_S
        recent = np.concatenate(self._buf[-200:])
        recent = recent[recent[:, T] >= t_last - STILL_WINDOW_S]
        if len(recent) < 3:
            return True
        q = still_quality(rows_to_recording(recent, sess.side))
        lim = CalibrationLimits()
        worst = max(q["thigh_gyr_rms_deg_s"], q["shank_gyr_rms_deg_s"])
        worst_acc = max(q["thigh_acc_norm_sd_m_s2"], q["shank_acc_norm_sd_m_s2"])
        sess.publish(P.dumps(P.json_safe({
            "type": "calibration", "stage": "still", "progress": min(1.0, elapsed / STILL_DURATION_S),
            "elapsed_s": elapsed, "duration_s": STILL_DURATION_S, "gyr_rms_deg_s": worst,
            "acc_norm_sd_m_s2": worst_acc, "quality": None})))
        if worst > lim.still_max_gyr_rms_deg_s or worst_acc > lim.still_max_acc_norm_sd_m_s2:
            self._buf, self._buf_t0 = [], None
            msg = (f"The athlete moved during still standing (turning at {worst:.0f} deg/s RMS, limit "
                   f"{lim.still_max_gyr_rms_deg_s:.0f}). Stand still with straight legs and press Still again.")
            sess.error("still_moved", msg)
            sess.set_phase(Phase.IDLE, msg)
            return False
        return True

    def _finish_still(self, rows: np.ndarray) -> None:
        from kneetrack.calibration import calibrate_still

        sess = self.sess
        try:
            self.still_cal = calibrate_still(rows_to_recording(rows, sess.side))
        except (CalibrationError, KneetrackError) as exc:
            sess.error("still_failed", str(exc), quality=P.json_safe(getattr(exc, "quality", {})))
            sess.set_phase(Phase.IDLE, str(exc))
            return
        sess.publish(P.dumps(P.json_safe({"type": "calibration", "stage": "still", "progress": 1.0,
                                          "status": "done", "quality": self.still_cal.quality})))
        sess.set_phase(Phase.STILL_DONE, "Still standing recorded. Next: the AA-rotation (20 s).")

    def _aa_feedback(self, elapsed: float) -> None:
        sc = self.still_cal
        if sc is None or not self._buf or self._aa_feedback_running:
            return
        self._aa_feedback_running = True
        self.sess.spawn(self._aa_feedback_task(list(self._buf), sc, elapsed))

    async def _aa_feedback_task(self, chunks: list[np.ndarray], sc, elapsed: float) -> None:
        try:
            q = await asyncio.to_thread(aa_feedback_numbers, chunks, sc)
        except Exception:  # feedback is advisory; the final calibration reports real errors
            log.exception("aa feedback failed")
            return
        finally:
            self._aa_feedback_running = False
        if self.sess.phase == Phase.AA and q is not None:
            self.sess.publish(P.dumps(P.json_safe({
                "type": "calibration", "stage": "aa", "progress": min(1.0, elapsed / AA_DURATION_S),
                "elapsed_s": elapsed, "duration_s": AA_DURATION_S, "quality": None, **q})))

    def _finish_aa(self, rows: np.ndarray) -> None:
        self.sess.set_phase(Phase.CALIBRATING, "Computing the calibration...")
        still_t = self.sess.state.windows.get(Phase.STILL.value)
        self.sess.spawn(self._calibrate_task(still_t, rows))

    async def _calibrate_task(self, still_t, aa_rows: np.ndarray) -> None:
        from kneetrack.calibration import calibrate

        sess = self.sess
        still_cal = self.still_cal

        def work():
            feedback = None
            if still_cal is not None:  # the final AA numbers, over all 20 s, whatever the timing
                try:
                    feedback = aa_feedback_numbers([aa_rows], still_cal)
                except Exception:  # advisory only
                    log.exception("final aa feedback failed")
            still_rows = sess.rows_between(*still_t)
            self._final_aa_feedback = feedback
            return calibrate(rows_to_recording(sess.at_time_stamps(still_rows), sess.side),
                             rows_to_recording(sess.at_time_stamps(aa_rows), sess.side), side=sess.side)

        self._final_aa_feedback = None
        try:
            cal = await asyncio.to_thread(work)
            if sess.phase != Phase.CALIBRATING:  # stopped or restarted meanwhile: the result is stale
                return
        except (CalibrationError, KneetrackError) as exc:
            if sess.phase != Phase.CALIBRATING:
                return
            self._publish_final_aa_feedback()
            q = P.json_safe(getattr(exc, "quality", {}))
            sess.publish(P.dumps({"type": "calibration", "stage": "result", "status": "failed", "quality": q,
                                  "message": str(exc)}))
            sess.error("calibration_failed", str(exc), quality=q)
            sess.set_phase(Phase.IDLE, str(exc))
            return
        except Exception as exc:  # a bug, not the athlete: still say something useful
            log.exception("calibration crashed")
            sess.error("calibration_failed", f"calibration failed unexpectedly ({exc}); press Still to retry.")
            sess.set_phase(Phase.IDLE, "Calibration failed; press Still to retry.")
            return
        self._publish_final_aa_feedback()
        sess.state.calibration = P.json_safe(cal.to_dict())
        sess.state.calibration_status = CalibrationStatus.REVIEW
        sess.publish(P.dumps({"type": "calibration", "stage": "result", "status": CalibrationStatus.REVIEW.value,
                              "quality": sess.state.calibration.get("quality")}))
        sess.set_phase(Phase.REVIEW, "Calibration done: check the quality, then Accept or Redo.")

    def _publish_final_aa_feedback(self) -> None:
        q = self._final_aa_feedback
        if q is not None:
            self.sess.publish(P.dumps(P.json_safe({
                "type": "calibration", "stage": "aa", "progress": 1.0, "elapsed_s": AA_DURATION_S,
                "duration_s": AA_DURATION_S, "quality": None, **q})))


def aa_feedback_numbers(chunks: list[np.ndarray], still_cal) -> dict | None:
    """Live AA feedback from the samples so far: range (deg), peak rate, axis consistency."""
    from kneetrack.calibration import aa_quality

    rows = np.concatenate(chunks)
    if len(rows) < 10:
        return None

    w1 = (still_cal.R_Z_thigh @ (rows[:, THIGH_GYR] - still_cal.gyr_mean_thigh_rad_s).T).T
    w2 = (still_cal.R_Z_shank @ (rows[:, SHANK_GYR] - still_cal.gyr_mean_shank_rad_s).T).T
    q = aa_quality(w1, w2, rows[:, THIGH_ACC], rows[:, SHANK_ACC], rows[:, T])
    for key in ("_axis", "_rate", "_dt"):
        q.pop(key, None)
    amplitude = q["range_deg"]
    hint = "good" if amplitude >= 20 and q["axis_consistency"] >= 0.8 else (
        "lift the leg further sideways" if amplitude < 20 else "move sideways only, keep the knee straight")
    return {"amplitude_deg": amplitude, "axis_consistency": q["axis_consistency"],
            "peak_rate_deg_s": q["peak_rate_deg_s"], "rate_ratio_shank_thigh": q["rate_ratio_shank_thigh"],
            "hint": hint}
