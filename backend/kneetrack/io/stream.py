"""One IMU's samples in SI units (:class:`SensorStream`) and the cleaning every
reader applies: unit conversion (by the factors of :mod:`kneetrack.units`), unwrapping
counters, dropping duplicated, blank and start-up rows, and finding gaps. Each step is recorded in ``meta``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io.cut_end import CUT_NOTE, trailing_cut_rows


@dataclass(frozen=True)
class SensorStream:
    """One IMU in SI units.

    Attributes:
        t_s: (N,) device time in s, strictly increasing.
        acc_m_s2: (N, 3) specific force in m/s^2 (gravity included), or None if the file has none.
        gyr_rad_s: (N, 3) angular rate in rad/s, or None.
        meta: JSON-safe provenance: ``format``, ``source``, ``device_id``, ``nominal_rate_hz``,
            ``clock`` (what t_s is derived from and whether it can be shared with another sensor),
            ``gaps`` (list of ``{"t_s", "duration_s", "missing_samples"}``), ``cleaning`` (list of notes),
            ``units`` (the units found in the file and the conversion applied).
    """

    t_s: np.ndarray
    acc_m_s2: np.ndarray | None
    gyr_rad_s: np.ndarray | None
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def source(self) -> str:
        return str(self.meta.get("source", "?"))

    @property
    def has_inertial(self) -> bool:
        return self.acc_m_s2 is not None and self.gyr_rad_s is not None

    @property
    def sampling_rate_hz(self) -> float:
        nominal = self.meta.get("nominal_rate_hz")
        if nominal:
            return float(nominal)
        return float(1.0 / np.median(np.diff(self.t_s))) if len(self.t_s) > 1 else float("nan")


def unwrap_counter(values: np.ndarray, modulus: float) -> tuple[np.ndarray, int]:
    """Unwrap a counter that wraps at ``modulus``; returns (unwrapped, number of wraps)."""
    v = np.asarray(values, dtype=np.float64)
    d = np.diff(v)
    wraps = d < -modulus / 2
    out = v + np.concatenate([[0.0], np.cumsum(wraps) * modulus])
    return out, int(wraps.sum())


def build_stream(
    t_s: np.ndarray,
    acc: np.ndarray | None,
    gyr: np.ndarray | None,
    meta: dict[str, Any],
    *,
    acc_scale: float = 1.0,
    gyr_scale: float = 1.0,
    notes: list[str] | None = None,
) -> SensorStream:
    """Convert to SI, clean, and find gaps. ``meta`` must hold ``source`` and ``format``."""
    source = str(meta.get("source"))
    cleaning = list(notes or [])
    t = np.array(t_s, dtype=np.float64, copy=True)
    acc = None if acc is None else np.array(acc, dtype=np.float64, copy=True) * acc_scale
    gyr = None if gyr is None else np.array(gyr, dtype=np.float64, copy=True) * gyr_scale
    n_cut = trailing_cut_rows(t, [a for a in (acc, gyr) if a is not None])
    if n_cut:
        cleaning.append(f"the last {n_cut} row(s) are partial ({CUT_NOTE}); dropped")
    keep = np.isfinite(t)
    if (~keep).any():
        cleaning.append(f"{int((~keep).sum())} row(s) without a time stamp/counter dropped")
    for arr, name in ((acc, "accelerometer"), (gyr, "gyroscope")):
        if arr is not None:
            bad = ~np.isfinite(arr).all(axis=1) & keep
            if bad.any():
                cleaning.append(
                    f"{int(bad.sum())} row(s) with blank/NaN {name} values treated as dropped samples"
                )
            keep &= ~bad
    if acc is not None and gyr is not None:
        zero = (acc == 0).all(axis=1) & (gyr == 0).all(axis=1) & keep
        if zero.any():
            cleaning.append(
                f"{int(zero.sum())} row(s) with all-zero accelerometer and gyroscope (sensor start-up) dropped"
            )
            keep &= ~zero
    t, acc, gyr = _take(t, acc, gyr, keep)
    if len(t) < 2:
        raise FormatError(
            f"only {len(t)} usable sample(s) after removing blank rows; a recording needs at least 2.", source=source
        )
    t, acc, gyr = _drop_duplicates_and_reversals(t, acc, gyr, cleaning, source)
    rate = meta.get("nominal_rate_hz") or _rate_from_time(t)
    meta = dict(meta)
    meta["nominal_rate_hz"] = float(rate)
    meta["n_samples"] = int(len(t))
    meta["duration_s"] = float(t[-1] - t[0])
    meta["gaps"] = find_gaps(t, float(rate))
    meta["cleaning"] = cleaning
    for arr in (t, acc, gyr):
        if arr is not None:
            arr.setflags(write=False)
    return SensorStream(t, acc, gyr, meta)


def _take(t, acc, gyr, idx):
    return t[idx], (None if acc is None else acc[idx]), (None if gyr is None else gyr[idx])


def _drop_duplicates_and_reversals(t, acc, gyr, cleaning, source):
    dt = np.diff(t)
    if (dt > 0).all():
        return t, acc, gyr
    n_equal = int((dt == 0).sum())
    n_back = int((dt < 0).sum())
    if n_back > max(2, 0.01 * len(t)):
        i = int(np.argmax(dt < 0))
        raise FormatError(
            f"time goes backwards {n_back} times (first after sample {i + 1}: {t[i]:.6f} s -> {t[i + 1]:.6f} s). "
            "The file may hold several recordings one after the other, or rows were sorted by a spreadsheet; "
            "export one recording per file.",
            source=source,
        )
    # keep a sample only if it is later than every sample kept before it
    keep = np.ones(len(t), dtype=bool)
    keep[1:] = t[1:] > np.maximum.accumulate(t)[:-1]
    dup_same = 0
    if n_equal:
        same = np.zeros(len(t), dtype=bool)
        same[1:] = dt == 0
        for arr in (acc, gyr):
            if arr is not None:
                same[1:] &= (arr[1:] == arr[:-1]).all(axis=1)
        dup_same = int(same.sum())
    if n_equal:
        cleaning.append(
            f"{n_equal} sample(s) repeated a time stamp and were dropped "
            f"({dup_same} exact duplicate rows, {n_equal - dup_same} with different values)"
        )
    if n_back:
        cleaning.append(f"{n_back} sample(s) went back in time and were dropped")
    return _take(t, acc, gyr, keep)


def _rate_from_time(t: np.ndarray) -> float:
    dt = float(np.median(np.diff(t)))
    return 1.0 / dt


def find_gaps(t_s: np.ndarray, rate_hz: float, *, limit: int = 50) -> list[dict]:
    """Intervals longer than 1.5 sample periods, as JSON-safe dicts (at most ``limit``)."""
    period = 1.0 / rate_hz
    dt = np.diff(t_s)
    idx = np.flatnonzero(dt > 1.5 * period)
    return [
        {
            "t_s": float(t_s[i]),
            "duration_s": float(dt[i]),
            "missing_samples": int(round(dt[i] / period)) - 1,
        }
        for i in idx[:limit]
    ] + ([{"more": int(len(idx) - limit)}] if len(idx) > limit else [])


def gyr_from_delta_q(dq_wxyz: np.ndarray, rate_hz: float) -> np.ndarray:
    """Angular rate (rad/s) from per-sample orientation increments (w, x, y, z)."""
    q = np.asarray(dq_wxyz, dtype=np.float64)
    w = np.clip(q[:, 0], -1.0, 1.0)
    v = q[:, 1:]
    s = np.linalg.norm(v, axis=1)
    angle = 2.0 * np.arctan2(s, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = np.where(s[:, None] > 1e-12, v / s[:, None], 0.0)
    return axis * angle[:, None] * rate_hz
