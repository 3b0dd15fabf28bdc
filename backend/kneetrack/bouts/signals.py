"""What the bout detector reads of a recording, in one small value (pure numpy, no I/O).

Seven series on the angle's time base: the knee angle, the shank's rate about the flexion axis
(``strides.sagittal_rate``, signed so that mid-swing peaks are positive) and the magnitudes of
both sensors' gyroscopes and accelerometers. They are all the bout statistics need, so a coach's
correction is applied to these (kept beside the result) without reading the raw files again or
computing the angle again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kneetrack.errors import InputError
from kneetrack.recording import Recording
from kneetrack.strides import sagittal_rate

COLUMNS = ("knee_flexion_deg", "shank_rate_rad_s", "thigh_gyr_norm_rad_s", "shank_gyr_norm_rad_s",
           "thigh_acc_norm_m_s2", "shank_acc_norm_m_s2")


@dataclass(frozen=True, eq=False)
class BoutSignals:
    """(N,) series on the time base ``t_s`` (s, strictly increasing); angles in deg, rates in rad/s,
    accelerations in m/s^2. ``shank_rate_rad_s`` is None when the angle is on another time base than
    the sensors (then there are no strides, only repetitions)."""

    t_s: np.ndarray
    knee_flexion_deg: np.ndarray
    shank_rate_rad_s: np.ndarray | None
    thigh_gyr_norm_rad_s: np.ndarray | None
    shank_gyr_norm_rad_s: np.ndarray | None
    thigh_acc_norm_m_s2: np.ndarray | None
    shank_acc_norm_m_s2: np.ndarray | None

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, float)
        if t.ndim != 1 or len(t) < 2 or np.any(np.diff(t) <= 0):
            raise InputError("bouts need at least 2 samples with strictly increasing time stamps.")
        for name in ("t_s",) + COLUMNS:
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.array(value, dtype=float)
            if arr.shape != t.shape:
                raise InputError(f"{name} must have one value per time stamp: {arr.shape} against {t.shape}.")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def sampling_rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.t_s)))

    @property
    def has_sensors(self) -> bool:
        return self.shank_rate_rad_s is not None

    def window(self, t0_s: float, t1_s: float) -> slice:
        """The samples with t0_s <= t <= t1_s as a slice."""
        return slice(int(np.searchsorted(self.t_s, t0_s, "left")), int(np.searchsorted(self.t_s, t1_s, "right")))

    def to_array(self) -> np.ndarray:
        """(7, N) float array (t_s first, then COLUMNS; NaN rows for missing series) for storage."""
        rows = [self.t_s] + [getattr(self, c) if getattr(self, c) is not None else np.full(len(self.t_s), np.nan)
                             for c in COLUMNS]
        return np.vstack(rows)

    @classmethod
    def from_array(cls, data: np.ndarray) -> BoutSignals:
        data = np.asarray(data, float)
        if data.ndim != 2 or data.shape[0] != 1 + len(COLUMNS):
            raise InputError(f"stored bout signals must have {1 + len(COLUMNS)} rows, got shape {data.shape}.")
        cols = {c: (None if np.all(np.isnan(row)) else row) for c, row in zip(COLUMNS, data[1:])}
        return cls(t_s=data[0], **cols)


def from_recording(rec: Recording, t_s: np.ndarray, knee_flexion_deg: np.ndarray,
                   shank_axis: np.ndarray | None = None) -> BoutSignals:
    """The signals of ``rec`` with its knee angle (``t_s`` the angle's time base; when it is not the
    recording's own, only the angle is kept)."""
    t_s, angle = np.asarray(t_s, float), np.asarray(knee_flexion_deg, float)
    if len(t_s) != len(rec.t_s):
        return BoutSignals(t_s, angle, None, None, None, None, None)
    norm = lambda x: np.linalg.norm(np.nan_to_num(np.asarray(x, float)), axis=1)
    return BoutSignals(
        t_s=t_s, knee_flexion_deg=angle, shank_rate_rad_s=sagittal_rate(np.nan_to_num(rec.shank_gyr_rad_s), shank_axis),
        thigh_gyr_norm_rad_s=norm(rec.thigh_gyr_rad_s), shank_gyr_norm_rad_s=norm(rec.shank_gyr_rad_s),
        thigh_acc_norm_m_s2=norm(rec.thigh_acc_m_s2), shank_acc_norm_m_s2=norm(rec.shank_acc_m_s2))
