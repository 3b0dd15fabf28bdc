"""One sensor's clock against the gateway's: device time -> gateway time, drift estimated as it goes.

A sample measured at device time ``d`` reaches the gateway at ``h = offset + (1 + drift) d + latency``
with a latency that is never negative and, now and then, close to its minimum. The lower envelope of
``h - d`` is therefore the clock's line: per window of ``window_s`` of device time the smallest
``h - d`` is kept, and a straight line is fitted through the last ``n_windows`` minima (offset and
drift; before three windows exist, the smallest ``h - d`` so far and no drift). The constant
minimum latency stays in the offset: it is the same for two sensors on one network, so it does not
move one against the other. No I/O: times come in as numbers.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

RESET_JUMP_S = 5.0  # a device time this far from the line: the device restarted (or its clock was set)


@dataclass(frozen=True)
class ClockLine:
    """``gateway_s = device_s + offset_s + drift * (device_s - ref_device_s)``."""

    offset_s: float
    drift: float  # dimensionless: 1e-4 = 100 ppm, the device clock runs slow against the gateway's
    ref_device_s: float

    def to_gateway(self, device_s):
        return device_s + self.offset_s + self.drift * (device_s - self.ref_device_s)

    def to_device(self, gateway_s):
        # invert d + o + k (d - r) = h  ->  d = (h - o + k r) / (1 + k)
        return (gateway_s - self.offset_s + self.drift * self.ref_device_s) / (1.0 + self.drift)


class ClockMap:
    """Learns a :class:`ClockLine` from (device time, arrival time) pairs of one sensor."""

    def __init__(self, *, window_s: float = 1.0, n_windows: int = 30):
        self.window_s = window_s
        self.n_windows = n_windows
        self._minima: OrderedDict[int, tuple[float, float]] = OrderedDict()  # window -> (device_s, h - d)
        self._line: ClockLine | None = None
        self.n_resets = 0

    @property
    def line(self) -> ClockLine | None:
        return self._line

    def add(self, device_s: float, arrival_s: float) -> bool:
        """One sample's device time and arrival time (both s). -> True if the clock was reset
        (the device restarted: its time jumped by more than ``RESET_JUMP_S``)."""
        reset = False
        if self._line is not None and abs(self._line.to_gateway(device_s) - arrival_s) > RESET_JUMP_S:
            self._minima.clear()
            self.n_resets += 1
            reset = True
        w = math.floor(device_s / self.window_s)
        diff = arrival_s - device_s
        best = self._minima.get(w)
        if best is None or diff < best[1]:
            self._minima[w] = (device_s, diff)
            if best is None:
                self._minima = OrderedDict(sorted(self._minima.items()))
                while len(self._minima) > self.n_windows:
                    self._minima.popitem(last=False)
            self._fit()
        return reset

    def _fit(self) -> None:
        pts = list(self._minima.values())
        if len(pts) < 3:  # the current (still filling) window only tightens the offset
            d, diff = min(pts, key=lambda p: p[1])
            self._line = ClockLine(diff, 0.0, d)
            return
        # the last window is still filling (its minimum may fall): fit the complete ones, and
        # let the line pass no higher than the newest window's minimum
        full = pts[:-1]
        n = len(full)
        md = sum(p[0] for p in full) / n
        mo = sum(p[1] for p in full) / n
        sdd = sum((p[0] - md) ** 2 for p in full)
        k = sum((p[0] - md) * (p[1] - mo) for p in full) / sdd if sdd > 0 else 0.0
        line = ClockLine(mo, k, md)
        last_d, last_diff = pts[-1]
        excess = (line.to_gateway(last_d) - last_d) - last_diff
        if excess > 0:
            line = ClockLine(mo - excess, k, md)
        self._line = line
