"""One sensor's clock against the gateway's: device time -> gateway time, drift estimated as it goes.

A sample measured at device time ``d`` reaches the gateway at ``h = offset + (1 + drift) d + latency``
with a latency that is never negative and, now and then, close to its minimum. The lower envelope of
``h - d`` is therefore the clock's line: per window of ``window_s`` of device time the smallest
``h - d`` is kept, and the line under the last ``n_windows`` minima that lies closest to them is
taken (offset and drift; before four windows exist, the smallest ``h - d`` so far and no drift). A
gateway that stalls (a busy laptop) delays arrivals: that only raises minima, never tilts the line. The constant
minimum latency stays in the offset: it is the same for two sensors on one network, so it does not
move one against the other. No I/O: times come in as numbers.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

RESET_JUMP_S = 5.0  # a device time this far from the line: the device restarted (or its clock was set)
MIN_WINDOWS_FOR_DRIFT = 4  # windows (s of device time) before a drift is estimated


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
        """The line under all window minima that lies closest to them (the lower envelope: a
        linear programme over the lines through two minima). A stall of the gateway only raises
        some minima, so it cannot tilt the line, unlike a least-squares fit through them."""
        pts = np.array(list(self._minima.values()))
        if len(pts) < MIN_WINDOWS_FOR_DRIFT:  # too short a span for a drift: the lowest point, no drift
            d, diff = pts[np.argmin(pts[:, 1])]
            self._line = ClockLine(float(diff), 0.0, float(d))
            return
        ref = pts[-1, 0]
        x, y = pts[:, 0] - ref, pts[:, 1]
        i, j = np.triu_indices(len(x), k=1)
        far = (x[j] - x[i]) >= (MIN_WINDOWS_FOR_DRIFT - 1) * self.window_s * 0.5
        i, j = i[far], j[far]
        k = (y[j] - y[i]) / (x[j] - x[i])
        a = y[i] - k * x[i]
        gaps = y[None, :] - (a[:, None] + k[:, None] * x[None, :])
        ok = gaps.min(axis=1) >= -1e-9
        if not ok.any():  # (rounding): the least-squares line, lowered under every point
            k0 = float(np.polyfit(x, y, 1)[0])
            self._line = ClockLine(float(np.min(y - k0 * x)), k0, float(ref))
            return
        best = np.flatnonzero(ok)[np.argmin(gaps[ok].sum(axis=1))]
        self._line = ClockLine(float(a[best]), float(k[best]), float(ref))
