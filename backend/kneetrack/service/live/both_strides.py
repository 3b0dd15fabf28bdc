"""Strides of both knees while live, and the live left-right symmetry.

Each leg has its own :class:`~kneetrack.service.live.strides_live.LiveStrides` (its ``stride``
messages carry ``"leg": "left"`` or ``"right"`` and their own ``index``). After every new gait stride
the symmetry of the recent strides (the last :data:`RECENT_STRIDES` of each leg, paired by their gait
events: :func:`kneetrack.symmetry.symmetry`) goes to the viewers as one ``symmetry`` message
(docs/protocol.md): per metric the left and right means over the pairs, their difference and
Robinson's symmetry index, flagged above ``threshold_pct``. Runs on the event loop (a few dozen
strides: microseconds)."""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from kneetrack.bilateral import LEGS
from kneetrack.service.live import protocol as P
from kneetrack.service.live.strides_live import LiveStrides
from kneetrack.symmetry import DEFINITION, FORMULA, METRICS, SymmetryParams, symmetry

RECENT_STRIDES = 10  # strides of each leg the live symmetry is computed over
_DEFAULT = SymmetryParams()  # 10 % threshold


def symmetry_message(left: list[dict], right: list[dict], params: SymmetryParams = _DEFAULT) -> str | None:
    """The ``symmetry`` message of these strides (None while no left stride pairs with a right one)."""
    res = symmetry(left, right, params)
    overall = res["overall"]
    if overall is None:
        return None
    return P.dumps(P.json_safe({
        "type": "symmetry", "definition": DEFINITION, "formula": FORMULA, "threshold_pct": params.threshold_pct,
        "n_pairs": overall["n_pairs"], "t_start_s": overall["t_start_s"], "t_end_s": overall["t_end_s"],
        "metrics": overall["metrics"], "flagged": overall["flagged"], "strides": res["strides"]}))


class _Recent:
    """What a viewer opening the page late gets: both legs' strides, then the last symmetry."""

    def __init__(self, owner: BothStrides):
        self._owner = owner

    @property
    def messages(self) -> list[str]:
        out = [m for leg in LEGS for m in self._owner.legs[leg].recent.messages]
        return out + ([self._owner.last_symmetry] if self._owner.last_symmetry else [])


class BothStrides:
    """The two legs' live strides, with the interface of one :class:`LiveStrides` to the session."""

    def __init__(self, publish: Callable[[str], None], params: SymmetryParams = _DEFAULT):
        self.publish = publish
        self.params = params
        self.legs = {leg: LiveStrides(lambda m, leg=leg: self._on_stride(leg, m), extra={"leg": leg}) for leg in LEGS}
        self._gait: dict[str, deque] = {leg: deque(maxlen=RECENT_STRIDES) for leg in LEGS}
        self.last_symmetry: str | None = None
        self.recent = _Recent(self)

    @property
    def count(self) -> int:
        return sum(s.count for s in self.legs.values())

    def reset(self) -> None:
        for leg in LEGS:
            self.legs[leg].reset()
            self._gait[leg].clear()
        self.last_symmetry = None

    def add(self, leg: str, t_s: np.ndarray, deg: np.ndarray, shank_gyr_rad_s: np.ndarray,
            shank_acc_m_s2: np.ndarray) -> None:
        self.legs[leg].add(t_s, deg, shank_gyr_rad_s, shank_acc_m_s2)

    def maybe_run(self, spawn: Callable[[Any], Any]) -> None:
        for s in self.legs.values():
            s.maybe_run(spawn)

    async def finish(self) -> None:
        for s in self.legs.values():
            await s.finish()

    def _on_stride(self, leg: str, message: str) -> None:
        self.publish(message)
        item = json.loads(message)
        if item.get("kind") != "gait" or any(item.get(m) is None for m in METRICS):
            return
        self._gait[leg].append(item)
        msg = symmetry_message(list(self._gait["left"]), list(self._gait["right"]), self.params)
        if msg is not None:
            self.last_symmetry = msg
            self.publish(msg)
