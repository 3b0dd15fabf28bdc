"""The recording model every reader produces and every algorithm consumes.

A :class:`Recording` holds one thigh and one shank IMU on one time base:
time in s, accelerometer in m/s^2 (specific force, gravity included: a sensor
at rest reads +9.81 m/s^2 along "up"), gyroscope in rad/s, each in the
sensor's own frame. It is validated on construction and immutable (arrays are
copied and made read-only), so no algorithm can change the caller's data.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from kneetrack.errors import InputError
from kneetrack.units import STANDARD_GRAVITY_M_S2

Side = Literal["left", "right"]
# The magnitude of gravity the estimators model at the sensor (|acc| at rest, in their thresholds and
# still checks): a model constant, like the simulator's gravity, not a unit. A file or a stream in g
# converts by kneetrack.units.STANDARD_GRAVITY_M_S2.
GRAVITY_M_S2 = 9.81

# Plausibility bounds used to catch unit mix-ups (documented in docs/formats.md).
_ACC_G_NORM_RANGE = (0.5, 2.5)  # median |acc| in this range: the file is in g
_ACC_MIN_PLAUSIBLE_M_S2 = 4.0  # median |acc| below this (and not g): gravity missing
_ACC_MAX_PLAUSIBLE_M_S2 = 40.0  # median |acc| above this: raw counts or mg
_GYR_MAX_PLAUSIBLE_RAD_S = 40.0  # > 2000 deg/s sensor range: values are deg/s
MIN_RATE_HZ, MAX_RATE_HZ = 10.0, 100_000.0  # body-worn IMU loggers: ~25-2000 Hz; outside, t is not in seconds


def _as_array(name: str, value: Any, shape_tail: tuple[int, ...], source: str | None) -> np.ndarray:
    """A read-only float64 copy of ``value``. An array that is already read-only float64 is
    taken as it is (readers hand over arrays nobody else holds; the caller's writable
    arrays are always copied, so no caller can change a Recording afterwards)."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64 and not value.flags.writeable:
        arr = value
        if arr.ndim == 1 + len(shape_tail) and arr.shape[1:] == shape_tail:
            return arr
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric ({exc}).", source=source) from None
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        want = "(N,)" if not shape_tail else f"(N, {shape_tail[0]})"
        raise InputError(f"{name} must have shape {want}, got {arr.shape}.", source=source)
    arr.setflags(write=False)
    return arr


def _subsample(x: np.ndarray, max_n: int = 100_000) -> np.ndarray:
    """Every k-th row, so plausibility statistics of long recordings stay cheap."""
    return x[:: max(1, len(x) // max_n)]


def _subsample_norms(x: np.ndarray) -> np.ndarray:
    """The row norms of a subsample (``_subsample``) of the (N, 3) array x."""
    sub = _subsample(x)
    return np.sqrt(np.einsum("ij,ij->i", sub, sub))


def _median_norm(x: np.ndarray) -> float:
    """The median row norm of a subsample of the (N, 3) array x."""
    return float(np.median(_subsample_norms(x)))


def check_acc_units(acc_m_s2: np.ndarray, label: str, source: str | None = None) -> None:
    """Refuse accelerometer data whose magnitude says it is not m/s^2 with gravity."""
    med = _median_norm(acc_m_s2)
    lo, hi = _ACC_G_NORM_RANGE
    if lo <= med <= hi:
        raise InputError(
            f"{label} accelerometer has a median magnitude of {med:.2f}; that looks like units of g, "
            f"not m/s^2. Multiply by {STANDARD_GRAVITY_M_S2} (or, for a generic CSV, pass --acc-unit g).",
            source=source,
        )
    if med < _ACC_MIN_PLAUSIBLE_M_S2:
        raise InputError(
            f"{label} accelerometer has a median magnitude of {med:.2f} m/s^2, far below gravity "
            f"({STANDARD_GRAVITY_M_S2:.2f}). It looks like gravity-free ('free') acceleration or a wrong unit; kneetrack needs "
            "the raw accelerometer (specific force including gravity) in m/s^2.",
            source=source,
        )
    if med > _ACC_MAX_PLAUSIBLE_M_S2:
        raise InputError(
            f"{label} accelerometer has a median magnitude of {med:.1f}; that is not m/s^2 "
            "(raw counts or mg?). Convert it to m/s^2 before loading.",
            source=source,
        )


def check_time_units(sampling_rate_hz: float, source: str | None = None) -> None:
    """Refuse time stamps whose sample interval (``Recording.sampling_rate_hz``) says they are not
    in seconds (e.g. milliseconds, which would otherwise read as a 1 Hz recording and give angles
    that mean nothing)."""
    step = 1.0 / sampling_rate_hz
    lo, hi = MIN_RATE_HZ, MAX_RATE_HZ
    if step > 1.0 / lo:
        guess = ("milliseconds: divide it by 1000" if 0.5 <= step < 500 else
                 "microseconds: divide it by 1e6" if 500 <= step < 5e5 else "not seconds")
        raise InputError(
            f"consecutive time stamps differ by {step:g} (median), which in seconds would be {1.0 / step:.3g} Hz. "
            f"The time column must be in seconds, and a knee recording needs at least {lo:g} Hz; this one "
            f"looks like {guess} (for a generic CSV: --columns t_unit=ms).",
            source=source,
        )
    if step < 1.0 / hi:
        raise InputError(
            f"the samples are {step:g} s apart ({1.0 / step:.3g} Hz), faster than any IMU logger: the time "
            "column is not in seconds (minutes or hours?). Convert it to seconds.",
            source=source,
        )


def check_not_swapped(acc_m_s2: np.ndarray, gyr_rad_s: np.ndarray, label: str, source: str | None = None) -> None:
    """Refuse a sensor whose gyroscope carries gravity and whose accelerometer does not: the two
    channels were swapped (the unit checks alone would call the accelerometer 'in g')."""
    acc = _median_norm(acc_m_s2)
    gyr = _median_norm(gyr_rad_s)
    if abs(gyr - STANDARD_GRAVITY_M_S2) < 3.0 and acc < _ACC_MIN_PLAUSIBLE_M_S2:  # no segment turns 170 deg/s and more half the time
        raise InputError(
            f"{label} gyroscope has a median magnitude of {gyr:.2f}, about gravity ({STANDARD_GRAVITY_M_S2:.2f} m/s^2), and its "
            f"accelerometer only {acc:.2f}: the accelerometer and gyroscope columns look swapped. Map acc_x..z "
            "to the accelerometer and gyr_x..z to the gyroscope (generic CSV: --columns acc_x=...,gyr_x=...).",
            source=source,
        )


def check_gyr_units(gyr_rad_s: np.ndarray, label: str, source: str | None = None) -> None:
    """Refuse gyroscope data whose magnitude says it is deg/s, not rad/s."""
    peak = float(np.percentile(np.abs(_subsample(gyr_rad_s)), 99.9)) if len(gyr_rad_s) else 0.0
    if peak > _GYR_MAX_PLAUSIBLE_RAD_S:
        raise InputError(
            f"{label} gyroscope reaches {peak:.0f} (99.9th percentile); no body segment turns that fast "
            "in rad/s, so the values look like deg/s. Multiply by pi/180 (or pass --gyr-unit deg/s).",
            source=source,
        )


@dataclass(frozen=True)
class Recording:
    """Thigh and shank IMU samples on one time base.

    Attributes:
        t_s: (N,) strictly increasing time in s.
        thigh_acc_m_s2, shank_acc_m_s2: (N, 3) specific force in m/s^2, sensor frame.
        thigh_gyr_rad_s, shank_gyr_rad_s: (N, 3) angular rate in rad/s, sensor frame.
        side: which leg, "left" or "right".
        meta: free-form provenance (source files, device ids, conversion report).
    """

    t_s: np.ndarray
    thigh_acc_m_s2: np.ndarray
    thigh_gyr_rad_s: np.ndarray
    shank_acc_m_s2: np.ndarray
    shank_gyr_rad_s: np.ndarray
    side: Side = "right"
    meta: Mapping[str, Any] = field(default_factory=dict)
    check_units: bool = True

    def __post_init__(self) -> None:
        src = str(self.meta.get("source")) if self.meta.get("source") else None
        object.__setattr__(self, "t_s", _as_array("t", self.t_s, (), src))
        n = len(self.t_s)
        for name in ("thigh_acc_m_s2", "thigh_gyr_rad_s", "shank_acc_m_s2", "shank_gyr_rad_s"):
            arr = _as_array(name, getattr(self, name), (3,), src)
            if len(arr) != n:
                raise InputError(
                    f"{name} has {len(arr)} samples but t has {n}; all channels must have one value per "
                    "time stamp.",
                    source=src,
                )
            object.__setattr__(self, name, arr)
        if self.side not in ("left", "right"):
            raise InputError(f"side must be 'left' or 'right', got {self.side!r}.", source=src)
        if n < 2:
            raise InputError(f"a recording needs at least 2 samples, got {n}.", source=src)
        self._check_finite(src)
        self._check_time(src)
        if self.check_units:
            check_time_units(self.sampling_rate_hz, src)
            for seg in ("thigh", "shank"):
                check_not_swapped(getattr(self, f"{seg}_acc_m_s2"), getattr(self, f"{seg}_gyr_rad_s"), seg, src)
            for seg in ("thigh", "shank"):
                check_acc_units(getattr(self, f"{seg}_acc_m_s2"), seg, src)
                check_gyr_units(getattr(self, f"{seg}_gyr_rad_s"), seg, src)
        object.__setattr__(self, "meta", dict(self.meta))

    def _check_finite(self, src: str | None) -> None:
        for name in ("t_s", "thigh_acc_m_s2", "thigh_gyr_rad_s", "shank_acc_m_s2", "shank_gyr_rad_s"):
            arr = getattr(self, name)
            with np.errstate(over="ignore", invalid="ignore"):
                total = np.add.reduce(arr, axis=None)
            if np.isfinite(total):
                continue  # a NaN or inf makes the sum non-finite (so may a huge value: looked at below)
            bad = ~np.isfinite(arr)
            if bad.any():
                row = int(np.argwhere(bad)[0][0])
                raise InputError(
                    f"{name} has {int(bad.any(axis=-1).sum()) if arr.ndim > 1 else int(bad.sum())} non-finite "
                    f"samples (NaN or inf), the first at sample {row} (t index). Remove or interpolate them "
                    "before processing.",
                    source=src,
                )

    def _check_time(self, src: str | None) -> None:
        dt = np.diff(self.t_s)
        if (dt <= 0).any():
            i = int(np.argmax(dt <= 0))
            raise InputError(
                f"time is not strictly increasing: t[{i + 1}] = {self.t_s[i + 1]:.6f} s follows "
                f"t[{i}] = {self.t_s[i]:.6f} s. Sort the samples and remove duplicates.",
                source=src,
            )
        object.__setattr__(self, "_sampling_rate_hz", float(1.0 / np.median(dt)))

    # ----------------------------------------------------------------- helpers
    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def sampling_rate_hz(self) -> float:
        """Nominal rate from the median sample interval (computed once, with the time check)."""
        return self._sampling_rate_hz

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    def acc(self, segment: str) -> np.ndarray:
        return getattr(self, f"{segment}_acc_m_s2")

    def gyr(self, segment: str) -> np.ndarray:
        return getattr(self, f"{segment}_gyr_rad_s")

    def slice_time(self, t0_s: float, t1_s: float) -> Recording:
        """Samples with t0_s <= t < t1_s, as a new recording (time kept as is)."""
        m = (self.t_s >= t0_s) & (self.t_s < t1_s)
        return self.take(m)

    def take(self, index: np.ndarray) -> Recording:
        return Recording(
            t_s=self.t_s[index],
            thigh_acc_m_s2=self.thigh_acc_m_s2[index],
            thigh_gyr_rad_s=self.thigh_gyr_rad_s[index],
            shank_acc_m_s2=self.shank_acc_m_s2[index],
            shank_gyr_rad_s=self.shank_gyr_rad_s[index],
            side=self.side,
            meta=self.meta,
            check_units=False,
        )
