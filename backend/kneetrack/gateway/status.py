"""Each sensor's battery, signal and rate: what the gateway knows, as the ``status`` message.

No I/O. ``signal_pct`` is the radio's strength when the sensor reports one (``rssi_dbm``, mapped
-100 dBm -> 0 %, -50 dBm -> 100 %), otherwise the share of its samples that arrived over the last
``window_s`` (what a coach needs to know about the link either way). ``rate_hz`` is the rate the
samples come at, in device time.
"""

from __future__ import annotations

import json
from collections import deque
from dataclasses import dataclass, field

CONNECTED_WITHIN_S = 1.5  # no sample for longer: the sensor is shown as not connected
LOW_BATTERY_PCT = 15.0  # the live page warns below this


@dataclass
class SensorStatus:
    sensor_id: str | None = None
    battery_pct: float | None = None
    rssi_dbm: float | None = None
    rate_hz: float | None = None
    last_arrival_s: float | None = None
    recent: deque = field(default_factory=lambda: deque(maxlen=4000))  # (arrival_s, device_s)

    def note_sample(self, arrival_s: float, device_s: float, window_s: float) -> None:
        self.last_arrival_s = arrival_s
        self.recent.append((arrival_s, device_s))
        while self.recent and self.recent[0][0] < arrival_s - window_s:
            self.recent.popleft()

    def delivered_pct(self, dt_s: float | None) -> float | None:
        """Share of the samples expected over the recent device-time span that arrived."""
        if dt_s is None or len(self.recent) < 2:
            return None
        ds = sorted(d for _, d in self.recent)
        span = ds[-1] - ds[0]
        if span <= 0:
            return None
        return max(0.0, min(100.0, 100.0 * (len(ds) - 1) * dt_s / span))

    def to_dict(self, now_s: float, dt_s: float | None) -> dict:
        signal = None
        if self.rssi_dbm is not None:
            signal = max(0.0, min(100.0, 2.0 * (self.rssi_dbm + 100.0)))
        else:
            signal = self.delivered_pct(dt_s)
        connected = self.last_arrival_s is not None and now_s - self.last_arrival_s <= CONNECTED_WITHIN_S
        return {"id": self.sensor_id, "connected": connected,
                "battery_pct": None if self.battery_pct is None else round(float(self.battery_pct), 1),
                "signal_pct": None if signal is None else round(float(signal), 1),
                "rssi_dbm": None if self.rssi_dbm is None else round(float(self.rssi_dbm), 1),
                "rate_hz": None if self.rate_hz is None else round(float(self.rate_hz), 2)}


def status_message(sensors: dict[str, dict]) -> str:
    """``{"type": "status", "sensors": {"thigh": {...}, "shank": {...}}}`` (docs/protocol.md)."""
    return json.dumps({"type": "status", "sensors": sensors}, separators=(",", ":"), allow_nan=False)
