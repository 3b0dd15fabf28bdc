"""Which rooms a live session has: those of a one-leg stream (one estimator, one stride room, the
still + AA of one leg) or those of both knees (docs/live.md, "Both knees": an estimator and a stride
room per leg, still once then each leg's AA, the live symmetry), chosen by the stream's hello or the
session's side. A mixin of :class:`kneetrack.service.live.session.LiveSession`, with the callbacks
the estimators hand their angles to."""

from __future__ import annotations

import numpy as np

from kneetrack.service.live.both_calibration import BothStillAA
from kneetrack.service.live.both_estimators import BothEstimators
from kneetrack.service.live.both_motion import BothMotionCalibration
from kneetrack.service.live.both_strides import BothStrides
from kneetrack.service.live.estimator import LiveEstimator, side_check
from kneetrack.service.live.legs import N_BILATERAL_COLUMNS
from kneetrack.service.live.motion_calibration import MotionCalibration
from kneetrack.service.live.pacer import AnglePacer
from kneetrack.service.live.rows import N_COLUMNS, SHANK_ACC, SHANK_GYR
from kneetrack.service.live.state import CalibrationStatus
from kneetrack.service.live.still_aa import StillAACalibration
from kneetrack.service.live.strides_live import LiveStrides
from kneetrack.vocab import Phase


class Rooms:
    """The session's rooms for its kind of stream (see the module doc)."""

    def _build_rooms(self, bilateral: bool) -> None:
        """The rooms of a one-leg stream, or of both knees (docs/live.md, "Both knees")."""
        self._rooms_bilateral = bilateral
        self.store.row_width = N_BILATERAL_COLUMNS if bilateral else N_COLUMNS
        cal = self.state.calibration
        if cal is not None and ("legs" in cal) != bilateral:  # a calibration of the other kind of stream
            self.state.calibration, self.state.calibration_status = None, CalibrationStatus.NONE
        if bilateral:
            self._strides = BothStrides(self.publish)
            self._still_aa = BothStillAA(self)
            self._motion = BothMotionCalibration(self)
            self._estimator = BothEstimators(self, self._strides, self._emit_both)
        else:
            self._strides = LiveStrides(self.publish)
            self._still_aa = StillAACalibration(self)
            self._motion = MotionCalibration(self)
            self._estimator = LiveEstimator(self, self._emit_angles, self._estimator_started)
        self._pacer = AnglePacer(self.publish, on_flush=lambda: self._strides.maybe_run(self.spawn))
        if self.phase == Phase.MOTION_CALIBRATING:  # asked for before the sensors said what they are
            self._motion.begin()

    @property
    def bilateral(self) -> bool:
        """Both knees: four sensors (the stream's hello, or the session's side ``both``)."""
        side = (self.state.meta or {}).get("side") if self.state.meta is not None else None
        return side == "both" if side is not None else self.db_side == "both"

    @property
    def db_side(self) -> str | None:
        return self._db_side

    @db_side.setter
    def db_side(self, side: str | None) -> None:
        self._db_side = side
        if self.bilateral != self._rooms_bilateral and self.store.n_samples == 0:
            self._build_rooms(self.bilateral)

    def _emit_angles(self, t_s: np.ndarray, deg: np.ndarray, rows: np.ndarray,
                     flags: dict[str, np.ndarray] | None = None) -> None:
        if self._live_t0_s is None and len(t_s):
            self._live_t0_s = float(t_s[0])
        self._strides.add(t_s, deg, rows[:, SHANK_GYR], rows[:, SHANK_ACC])
        self._pacer.push(t_s, deg, flags)

    def _emit_both(self, t_s: np.ndarray, deg_lr: np.ndarray, flags: dict[str, np.ndarray]) -> None:
        """Both knees' angles ((n, 2): left, right) of the same samples."""
        if self._live_t0_s is None and len(t_s):
            self._live_t0_s = float(t_s[0])
        self._pacer.push(t_s, deg_lr, flags)

    def _estimator_started(self, cal) -> None:
        self._strides.shank_axis = cal.flexion_axis_shank
        self._strides.on_window = side_check(cal, lambda msg: self.error("side_mismatch", msg, fatal=False))
