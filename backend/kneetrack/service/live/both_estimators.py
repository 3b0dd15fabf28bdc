"""Both knees live: two instances of the one-leg live estimator
(:class:`kneetrack.service.live.estimator.LiveEstimator`), one per leg, each fed its leg's thigh and
shank columns (:class:`kneetrack.service.live.legs.LegView`), behind the interface of one estimator
(``start``, ``feed``, ``discard``, ``stop``).

The two legs' angles are joined sample by sample before they go out: each leg's estimator gets the
same samples, but their catch-ups end at different moments, so a leg's angles wait here until the
other leg has the same samples; then both go to the pacer as one (n, 2) array (left, right) and each
leg's to its strides."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from kneetrack.bilateral import LEGS
from kneetrack.service.live.estimator import LiveEstimator
from kneetrack.service.live.legs import LegView
from kneetrack.service.live.rows import SHANK_ACC, SHANK_GYR

if TYPE_CHECKING:
    from kneetrack.service.live.both_strides import BothStrides
    from kneetrack.service.live.session import LiveSession


def _side_check(cal, warn: Callable[[str], None]) -> Callable[[np.ndarray], None]:
    """Once per live segment and leg: the angle bends the wrong way (both knees: a leg's sensors are
    probably the other leg's; the one-leg check, :func:`kneetrack.service.live.estimator.side_check`,
    with the advice of a both-knees session)."""
    from kneetrack.checks import mirrored_side_warning

    told = False

    def check(deg: np.ndarray) -> None:
        nonlocal told
        if told:
            return
        message = mirrored_side_warning(deg, cal, fix="check that the left and right sensors are not swapped "
                                        "(the gateway's --left-... and --right-... ids), then run Still and AA again")
        if message:
            told = True
            warn(message)

    return check


class _Joiner:
    """Each leg's angles in order; what both legs have goes out together."""

    def __init__(self, out: Callable[[np.ndarray, np.ndarray, dict], None]):
        self.out = out
        self.clear()

    def clear(self) -> None:
        self._t = {leg: np.zeros(0) for leg in LEGS}
        self._deg = {leg: np.zeros(0) for leg in LEGS}
        self._flags: dict[str, dict[str, np.ndarray]] = {leg: {} for leg in LEGS}

    def add(self, leg: str, t_s: np.ndarray, deg: np.ndarray, flags: dict | None) -> None:
        n_before = len(self._t[leg])
        self._t[leg] = np.concatenate([self._t[leg], t_s])
        self._deg[leg] = np.concatenate([self._deg[leg], deg])
        for name in set(self._flags[leg]) | set(flags or {}):
            old = self._flags[leg].get(name, np.zeros(n_before, bool))
            new = np.asarray((flags or {}).get(name, np.zeros(len(t_s), bool)), bool)
            self._flags[leg][name] = np.concatenate([old, new])
        n = min(len(self._t[g]) for g in LEGS)
        if n == 0:
            return
        t = self._t["left"][:n]
        deg2 = np.column_stack([self._deg["left"][:n], self._deg["right"][:n]])
        names = set(self._flags["left"]) | set(self._flags["right"])
        flags_out = {k: np.logical_or(self._flags["left"].get(k, np.zeros(n, bool))[:n],
                                      self._flags["right"].get(k, np.zeros(n, bool))[:n]) for k in names}
        for g in LEGS:
            self._t[g], self._deg[g] = self._t[g][n:], self._deg[g][n:]
            self._flags[g] = {k: v[n:] for k, v in self._flags[g].items()}
        self.out(t, deg2, flags_out)


class BothEstimators:
    """One live estimator per leg, seen by the session as one."""

    def __init__(self, sess: LiveSession, strides: BothStrides,
                 emit: Callable[[np.ndarray, np.ndarray, dict], None]):
        self.sess = sess
        self.strides = strides
        self._joiner = _Joiner(emit)
        self.legs = {leg: LiveEstimator(LegView(sess, leg), self._emitter(leg), self._on_started(leg)) for leg in LEGS}

    def _emitter(self, leg: str):
        def emit(t_s: np.ndarray, deg: np.ndarray, rows: np.ndarray, flags: dict | None = None) -> None:
            self.strides.add(leg, t_s, deg, rows[:, SHANK_GYR], rows[:, SHANK_ACC])
            self._joiner.add(leg, t_s, deg, flags)
        return emit

    def _on_started(self, leg: str):
        def started(cal) -> None:
            s = self.strides.legs[leg]
            s.shank_axis = cal.flexion_axis_shank
            s.on_window = _side_check(cal, lambda msg: self.sess.error("side_mismatch", f"{leg.capitalize()} knee: {msg}",
                                                                       fatal=False, leg=leg))
        return started

    def discard(self) -> None:
        for est in self.legs.values():
            est.discard()
        self._joiner.clear()

    def stop(self) -> None:
        for est in self.legs.values():
            est.stop()
        self._joiner.clear()

    async def start(self, *, resume: bool = False) -> None:
        """Both legs catch up on the stored stream (in worker threads, one after the other's start)."""
        await asyncio.gather(*(est.start(resume=resume) for est in self.legs.values()))

    def feed(self, rows: np.ndarray) -> None:
        """The (n, 25) rows of the packets just stored: each leg's columns to its estimator."""
        from kneetrack.service.live.legs import leg_rows

        for leg, est in self.legs.items():
            est.feed(leg_rows(rows, leg))
