"""The layout of a stored live row, taken from :mod:`kneetrack.columns`: a row of the raw
store (and of every array the live rooms pass around) is the native CSV's columns in their
order, ``t`` then thigh acc, thigh gyr, shank acc, shank gyr (x, y, z each; SI units).

Index ``rows[:, THIGH_ACC]`` rather than spelling the columns' positions; also the two
time-stamp helpers every live room needs (interval means moved to their time stamps)."""

from __future__ import annotations

import numpy as np

from kneetrack.columns import NATIVE_COLUMNS, TIME, segment_columns
from kneetrack.io.timing import INTERVAL_MEAN, IntervalMeanMover, interval_means_to_time_stamps

N_COLUMNS = len(NATIVE_COLUMNS)  # 13
T = NATIVE_COLUMNS.index(TIME)  # the time column (s)
VALUES = slice(T + 1, N_COLUMNS)  # the 12 sensor values, in CHANNELS order


def _columns(segment: str, kind: str) -> slice:
    names = segment_columns(segment, kind)
    first = NATIVE_COLUMNS.index(names[0])
    return slice(first, first + len(names))


THIGH_ACC = _columns("thigh", "acc")  # m/s^2
THIGH_GYR = _columns("thigh", "gyr")  # rad/s
SHANK_ACC = _columns("shank", "acc")  # m/s^2
SHANK_GYR = _columns("shank", "gyr")  # rad/s


def sensor_arrays(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(n, 13) rows -> (thigh acc, thigh gyr, shank acc, shank gyr), each (n, 3) (views)."""
    return rows[:, THIGH_ACC], rows[:, THIGH_GYR], rows[:, SHANK_ACC], rows[:, SHANK_GYR]


def at_time_stamps(rows: np.ndarray, sample_timing: str, sample_rate_hz: float | None) -> np.ndarray:
    """Stored rows as everything after the store processes them: a gateway's interval means
    moved to their time stamps (kneetrack.io.timing; the declared rate sets the regular interval,
    so the live estimator's :class:`IntervalMeanMover` gives the same values)."""
    if sample_timing != INTERVAL_MEAN or len(rows) < 2:
        return rows
    # every value column: the one-leg row's 12, or a both-knees row's 24 (kneetrack.service.live.legs)
    moved = interval_means_to_time_stamps(rows[:, T], rows[:, T + 1:], 1.0 / float(sample_rate_hz))
    return np.column_stack([rows[:, T], moved])


def push_rows(mover: IntervalMeanMover, rows: np.ndarray) -> np.ndarray:
    """(n, 13) stored rows into the mover; the rows that are final now, moved."""
    t_s, values = mover.push(rows[:, T], rows[:, VALUES])
    return np.column_stack([t_s, values])
