"""Both knees in one live session: the layout of a both-knees row and one leg's view of it.

A stored row of a both-knees stream is the native bilateral CSV's columns in order
(:data:`kneetrack.columns.BILATERAL_COLUMNS`): ``t``, the left leg's 12 values, the right leg's 12,
each leg in the one-leg order. :func:`leg_rows` cuts out one leg as a one-leg row (t + 12), so every
one-leg room (the still and AA checks, the live estimator, the strides) works on it unchanged.

:class:`LegView` is what a one-leg room sees of the session when it works for one leg: the session
itself, except that its store reads that leg's rows and its state's calibration is that leg's.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from kneetrack.bilateral import LEGS, BilateralRecording
from kneetrack.columns import BILATERAL_COLUMNS, TIME, leg_columns
from kneetrack.service.live.rows import N_COLUMNS, T

if TYPE_CHECKING:
    from kneetrack.service.live.session import LiveSession

N_BILATERAL_COLUMNS = len(BILATERAL_COLUMNS)  # 25
_T = BILATERAL_COLUMNS.index(TIME)


def _block(leg: str) -> slice:
    first = BILATERAL_COLUMNS.index(leg_columns(leg)[0])
    return slice(first, first + N_COLUMNS - 1)


LEG_VALUES = {leg: _block(leg) for leg in LEGS}  # the 12 values of each leg in a both-knees row


def leg_rows(rows: np.ndarray, leg: str) -> np.ndarray:
    """(n, 25) both-knees rows -> (n, 13) one-leg rows of ``leg`` (a copy)."""
    out = np.empty((len(rows), N_COLUMNS))
    out[:, T] = rows[:, _T]
    out[:, T + 1:] = rows[:, LEG_VALUES[leg]]
    return out


def rows_to_bilateral(rows: np.ndarray, meta: dict | None = None) -> BilateralRecording:
    """(n, 25) stored rows -> :class:`BilateralRecording` (unit checks skipped: the gateway declared units)."""
    t = rows[:, _T]
    sensors = {}
    for leg in LEGS:
        v = rows[:, LEG_VALUES[leg]]
        sensors[f"{leg}_thigh"] = (v[:, 0:3], v[:, 3:6])
        sensors[f"{leg}_shank"] = (v[:, 6:9], v[:, 9:12])
    return BilateralRecording.from_arrays(t, sensors, meta, check_units=False)


class _LegStore:
    """The session's store, read as one leg's rows."""

    def __init__(self, sess: LiveSession, leg: str):
        self._sess, self.leg = sess, leg

    @property
    def n_samples(self) -> int:
        return self._sess.store.n_samples

    def read_rows(self, start_sample: int = 0) -> np.ndarray:
        return leg_rows(self._sess.store.read_rows(start_sample), self.leg)


class _LegState:
    """The session's state with that leg's calibration."""

    def __init__(self, sess: LiveSession, leg: str):
        self._sess, self.leg = sess, leg

    @property
    def calibration(self) -> dict | None:
        cal = self._sess.state.calibration
        return None if cal is None else cal["legs"][self.leg]

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sess.state, name)


class LegView:
    """The session as a one-leg room sees it when it works for ``leg`` (the rest is the session's)."""

    def __init__(self, sess: LiveSession, leg: str):
        self._sess, self.leg = sess, leg
        self.store = _LegStore(sess, leg)
        self.state = _LegState(sess, leg)

    @property
    def side(self) -> str:
        return self.leg

    def at_time_stamps(self, rows: np.ndarray) -> np.ndarray:
        return self._sess.at_time_stamps(rows)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sess, name)
