"""Two sensors (or four: both knees) with their own clocks on one time base, resampled to one rate,
in 20 ms packets.

The core of ``kneetrack gateway`` (no I/O: samples and the gateway's clock come in as numbers).

* Each sensor's device time is mapped to the gateway's clock by its :class:`~.clock.ClockMap`
  (offset and drift, learnt as it goes). The grid is laid on the gateway's clock; the time stamps
  sent are the grid times on the thigh sensor's own clock (its device time stamps).
* The output is a regular grid ``t_k = t_0 + k / rate_hz`` on that base. A grid time is decided
  once both sensors have sent samples ``reorder_s`` past it (late and reordered UDP packets are
  in by then), or ``max_wait_s`` after it at the latest (a sensor that went silent).
* Each sensor's value at a grid time is the linear interpolation of its two samples around the
  grid time's device time, provided they are neighbours (no more than ``max_spacing`` of its sample
  intervals apart). Otherwise the grid time is missing: no value is invented; the packet ends
  there and the next packet's seq is one further (``Packet.skip_before``): the session records a gap.
* Duplicates (a device time already held) are dropped; a sample that arrives after its time was
  decided is dropped as late. Both are counted (:class:`SensorStats`).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from kneetrack.gateway.clock import ClockMap

ROLES = ("thigh", "shank")
BILATERAL_ROLES = ("left_thigh", "left_shank", "right_thigh", "right_shank")  # both knees, the protocol's order
PACKET_S = 0.02
MAX_SLEW = 2e-3  # the time stamps follow a refitted clock line by at most 2 ms per s
MIN_RATE_HZ = 10.0


@dataclass
class SensorStats:
    received: int = 0
    duplicates: int = 0
    late: int = 0
    clock_resets: int = 0
    rate_hz: float | None = None  # measured in device time (median interval of the last samples)
    drift_ppm: float | None = None  # how much faster the device clock runs than the gateway's
    last_arrival_s: float | None = None


@dataclass(frozen=True)
class Packet:
    """Samples to send: (n,) t_s on the thigh sensor's clock, (n, 12) SI values in the protocol's column order
    (thigh acc, thigh gyr, shank acc, shank gyr; both knees: (n, 24), the left leg's then the right's, time on
    the left thigh's clock); ``skip_before``: seq numbers left out before it."""

    t_s: np.ndarray
    values: np.ndarray
    skip_before: int = 0


@dataclass
class _Sensor:
    clock: ClockMap = field(default_factory=ClockMap)
    d: list = field(default_factory=list)  # device times, sorted
    v: list = field(default_factory=list)  # (6,) acc xyz m/s^2, gyr xyz rad/s, in the order of d
    stats: SensorStats = field(default_factory=SensorStats)
    newest_gateway_s: float = -math.inf
    dt_s: float | None = None  # the nominal sample interval, from the first samples
    intervals: list = field(default_factory=list)


class Aligner:
    """Feed samples with :meth:`add`, call :meth:`tick` now and then; it returns the packets due."""

    def __init__(self, *, rate_hz: float | None = None, packet_s: float = PACKET_S, reorder_s: float = 0.1,
                 max_wait_s: float = 0.5, max_spacing: float = 1.5, warmup_samples: int = 50,
                 roles: tuple[str, ...] = ROLES):
        if rate_hz is not None and rate_hz < MIN_RATE_HZ:
            raise ValueError(f"the output rate must be at least {MIN_RATE_HZ:g} Hz")
        self.rate_hz = rate_hz  # None: the faster sensor's rate, rounded to whole Hz, once known
        self.packet_s = packet_s
        self.reorder_s = reorder_s
        self.max_wait_s = max_wait_s
        self.max_spacing = max_spacing
        self.warmup_samples = warmup_samples
        self.roles = tuple(roles)  # the first one's clock gives the time stamps
        self.sensors = {role: _Sensor() for role in self.roles}
        self._k = 0  # next grid index to decide
        self._t0: float | None = None
        self._per_packet = 1
        self._pending_t: list[float] = []
        self._pending_v: list[np.ndarray] = []
        self._skip = 0  # seq numbers to leave out before the next packet
        self._t_shift = 0.0  # added to the thigh's device time (after a restart of the thigh sensor)
        self._last_stamp: float | None = None
        self._last_grid = 0.0
        self._resets_seen = 0
        self._n_packets = 0
        self.n_missing_grid = 0
        self.n_gaps = 0

    # ------------------------------------------------------------------ input
    def add(self, role: str, device_s: float, acc_m_s2, gyr_rad_s, arrival_s: float) -> None:
        """One sample of the ``role`` sensor: device time (s), acc (3,) m/s^2, gyr (3,) rad/s, and when
        it reached the gateway (s, the gateway's clock)."""
        s = self.sensors[role]
        s.stats.received += 1
        s.stats.last_arrival_s = arrival_s
        if s.clock.add(device_s, arrival_s):
            s.d, s.v, s.intervals, s.newest_gateway_s = [], [], [], -math.inf
            s.stats.clock_resets += 1
        i = bisect.bisect_left(s.d, device_s)
        if i < len(s.d) and s.d[i] == device_s:
            s.stats.duplicates += 1
            return
        line = s.clock.line
        g = line.to_gateway(device_s)
        if self._t0 is not None and g < self._grid(self._k) - 1.0 / self.rate_hz:
            s.stats.late += 1  # its time was decided without it
            return
        if 0 < i == len(s.d):
            s.intervals.append(device_s - s.d[-1])
            if len(s.intervals) > 200:
                del s.intervals[:100]
        s.d.insert(i, device_s)
        s.v.insert(i, np.concatenate([np.asarray(acc_m_s2, float), np.asarray(gyr_rad_s, float)]))
        s.newest_gateway_s = max(s.newest_gateway_s, g)
        if s.intervals:
            s.stats.rate_hz = 1.0 / float(np.median(s.intervals))
        s.stats.drift_ppm = -line.drift / (1.0 + line.drift) * 1e6  # > 0: the device clock runs fast
        if s.dt_s is None and len(s.intervals) >= self.warmup_samples:
            s.dt_s = float(np.median(s.intervals))

    # ------------------------------------------------------------------ output
    @property
    def started(self) -> bool:
        return self._t0 is not None

    def _grid(self, k: int) -> float:
        return self._t0 + k / self.rate_hz

    def _try_start(self) -> bool:
        if self._t0 is not None:
            return True
        if any(s.dt_s is None for s in self.sensors.values()):
            return False
        if self.rate_hz is None:
            self.rate_hz = max(MIN_RATE_HZ, float(round(max(1.0 / s.dt_s for s in self.sensors.values()))))
        self._per_packet = max(1, int(round(self.packet_s * self.rate_hz)))
        first = max(s.clock.line.to_gateway(s.d[0]) for s in self.sensors.values())
        self._t0 = math.ceil(first * self.rate_hz) / self.rate_hz
        return True

    def tick(self, now_s: float) -> list[Packet]:
        """The packets decided by ``now_s`` (the gateway's clock)."""
        if not self._try_start():
            return []
        horizon = min(max(s.newest_gateway_s - self.reorder_s, now_s - self.max_wait_s)
                      for s in self.sensors.values())
        return self._decide(horizon)

    def finish(self) -> list[Packet]:
        """The end of the stream: everything up to the last time both sensors delivered, at once."""
        if not self._try_start():
            return []
        return self._decide(min(s.newest_gateway_s for s in self.sensors.values())) + self._flush()

    def _decide(self, horizon: float) -> list[Packet]:
        k_end = math.floor((horizon - self._t0) * self.rate_hz) + 1
        if k_end <= self._k:
            return []
        k = np.arange(self._k, k_end)
        t = self._t0 + k / self.rate_hz
        vals, ok = [], np.ones(len(k), bool)
        for role in self.roles:
            v, good = self._interpolate(self.sensors[role], t)
            vals.append(v)
            ok &= good
        values = np.concatenate(vals, axis=1)
        stamps = self._stamps(t)
        self._k = k_end
        self._trim()
        return self._packets(k, stamps, values, ok)

    def _stamps(self, t: np.ndarray) -> np.ndarray:
        """The grid times (the gateway's clock) as the session's time stamps: on the thigh sensor's
        own clock (its device time stamps). The stamps follow the thigh's clock line, slewed by at most
        ``MAX_SLEW`` when a refit moves it (so they stay a regular grid to a few µs); after a restart of
        the thigh sensor its new clock is shifted to go on where the old one was."""
        th = self.sensors[self.roles[0]]
        line = th.clock.line
        target = line.to_device(t) + self._t_shift
        if self._last_stamp is None:
            out = target
        else:
            if th.stats.clock_resets != self._resets_seen:
                self._resets_seen = th.stats.clock_resets
                self._t_shift += self._last_stamp + (t[0] - self._last_grid) / (1.0 + line.drift) - target[0]
                target = line.to_device(t) + self._t_shift
            pred = self._last_stamp + (t - self._last_grid) / (1.0 + line.drift)
            room = MAX_SLEW * (t - self._last_grid)
            out = pred + np.clip(target - pred, -room, room)
        self._last_stamp, self._last_grid = float(out[-1]), float(t[-1])
        return out

    def _interpolate(self, s: _Sensor, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = np.zeros((len(t), 6))
        if len(s.d) < 2:
            return out, np.zeros(len(t), bool)
        d = np.asarray(s.d)
        v = np.asarray(s.v)
        want = s.clock.line.to_device(t)
        j = np.searchsorted(d, want, side="right")  # d[j-1] <= want < d[j]
        good = (j >= 1) & (j < len(d))
        jj = np.clip(j, 1, len(d) - 1)
        d0, d1 = d[jj - 1], d[jj]
        good &= (d1 - d0) <= self.max_spacing * s.dt_s
        w = np.clip((want - d0) / (d1 - d0), 0.0, 1.0)[:, None]
        out = v[jj - 1] * (1.0 - w) + v[jj] * w
        return out, good

    def _trim(self) -> None:
        """Samples more than 1 s of device time before the next grid time are no longer needed."""
        t_next = self._grid(self._k)
        for s in self.sensors.values():
            if not s.d:
                continue
            keep_from = bisect.bisect_left(s.d, s.clock.line.to_device(t_next) - 1.0) - 1
            if keep_from > 0:
                del s.d[:keep_from]
                del s.v[:keep_from]

    def _packets(self, k: np.ndarray, t: np.ndarray, values: np.ndarray, ok: np.ndarray) -> list[Packet]:
        """Grid points in blocks of ``packet_s``; a missing point ends a packet and leaves a seq out."""
        out: list[Packet] = []
        n = self._per_packet
        for idx in range(len(k)):
            if not ok[idx]:
                self.n_missing_grid += 1
                out += self._flush()
                self._skip = 1 if self._n_packets else 0  # (before the first packet: nothing to mark)
                continue
            self._pending_t.append(float(t[idx]))
            self._pending_v.append(values[idx])
            if (k[idx] + 1) % n == 0:
                out += self._flush()
        return out

    def _flush(self) -> list[Packet]:
        if not self._pending_t:
            return []
        pkt = Packet(np.array(self._pending_t), np.array(self._pending_v), self._skip)
        self.n_gaps += self._skip  # (a hole at the very end is no gap: nothing follows it)
        self._n_packets += 1
        self._pending_t, self._pending_v, self._skip = [], [], 0
        return [pkt]
