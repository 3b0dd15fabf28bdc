"""The Movella (Xsens) DOT's Bluetooth LE services, as the DOT BLE Services Specification documents
them: characteristic UUIDs, the control messages and the notification payloads, decoded byte by
byte. No I/O here (:mod:`.dot` talks to the sensors).

All UUIDs are ``1517xxxx-4947-11e9-8646-d663bd873d93``. All numbers are little-endian.

* Device control ``0x1002`` (read/write, 32 bytes): byte 0 the "visit index" (which field a write
  changes: ``0x10`` the output rate), bytes 24-25 the output rate in Hz (uint16; 1, 4, 10, 12, 15,
  20, 30, 60 or 120).
* Measurement control ``0x2001`` (write): type ``0x01`` (measurement), action (``0x01`` start,
  ``0x00`` stop), payload mode.
* Medium payload ``0x2003`` (notify, up to 40 bytes), payload mode 21 "rate quantities" (what the
  gateway uses: calibrated acceleration and angular velocity, no orientation):
  bytes 0-3 timestamp (uint32, µs, the sensor's clock, wraps after 2^32 µs ≈ 71.6 min),
  4-15 acceleration x, y, z (float32, m/s², gravity included), 16-27 angular velocity x, y, z
  (float32, deg/s).
* Long payload ``0x2002`` (notify, up to 63 bytes), payload mode 26 "custom mode 5":
  0-3 timestamp, 4-19 quaternion w, x, y, z, 20-31 acceleration, 32-43 angular velocity.
* Battery ``0x3001`` (read/notify): byte 0 level (%), byte 1 charging (0/1).

The DOT's acceleration and angular velocity are means over the sample interval (the server's
``sample_timing: "interval_mean"``).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

BASE = "1517{:04x}-4947-11e9-8646-d663bd873d93"
DEVICE_CONTROL = BASE.format(0x1002)
MEASUREMENT_CONTROL = BASE.format(0x2001)
LONG_PAYLOAD = BASE.format(0x2002)
MEDIUM_PAYLOAD = BASE.format(0x2003)
BATTERY = BASE.format(0x3001)
MEASUREMENT_SERVICE = BASE.format(0x2000)

RATES_HZ = (1, 4, 10, 12, 15, 20, 30, 60, 120)
VISIT_OUTPUT_RATE = 0x10
OUTPUT_RATE_OFFSET = 24


@dataclass(frozen=True)
class PayloadMode:
    name: str
    code: int
    characteristic: str
    acc_offset: int
    gyr_offset: int
    min_bytes: int


RATE_QUANTITIES = PayloadMode("rate_quantities", 21, MEDIUM_PAYLOAD, 4, 16, 28)
CUSTOM_MODE_5 = PayloadMode("custom_mode_5", 26, LONG_PAYLOAD, 20, 32, 44)
PAYLOAD_MODES = {m.name: m for m in (RATE_QUANTITIES, CUSTOM_MODE_5)}

_U32 = struct.Struct("<I")
_VEC = struct.Struct("<3f")


class PayloadError(ValueError):
    pass


@dataclass(frozen=True)
class Measurement:
    timestamp_us: int  # the sensor's raw uint32 clock
    acc_m_s2: tuple[float, float, float]
    gyr_deg_s: tuple[float, float, float]


def decode_measurement(payload: bytes, mode: PayloadMode = RATE_QUANTITIES) -> Measurement:
    """One notification of the measurement characteristic of ``mode``."""
    if len(payload) < mode.min_bytes:
        raise PayloadError(f"a {mode.name} notification has at least {mode.min_bytes} bytes, got {len(payload)}")
    (ts,) = _U32.unpack_from(payload, 0)
    return Measurement(ts, _VEC.unpack_from(payload, mode.acc_offset), _VEC.unpack_from(payload, mode.gyr_offset))


def decode_battery(payload: bytes) -> tuple[int, bool]:
    """-> (level %, charging)."""
    if len(payload) < 1:
        raise PayloadError("an empty battery notification")
    return payload[0], bool(payload[1]) if len(payload) > 1 else False


def start_message(mode: PayloadMode = RATE_QUANTITIES) -> bytes:
    return bytes([0x01, 0x01, mode.code])


def stop_message(mode: PayloadMode = RATE_QUANTITIES) -> bytes:
    return bytes([0x01, 0x00, mode.code])


def with_output_rate(device_control: bytes, rate_hz: int) -> bytes:
    """The device control value that sets the output rate (from the value read from the sensor)."""
    if rate_hz not in RATES_HZ:
        raise ValueError(f"a DOT streams at {', '.join(map(str, RATES_HZ))} Hz, not {rate_hz}")
    buf = bytearray(device_control)
    if len(buf) < OUTPUT_RATE_OFFSET + 2:
        raise PayloadError(f"device control has {len(buf)} bytes; the output rate is at bytes 24-25")
    buf[0] = VISIT_OUTPUT_RATE
    struct.pack_into("<H", buf, OUTPUT_RATE_OFFSET, rate_hz)
    return bytes(buf)


def output_rate(device_control: bytes) -> int | None:
    if len(device_control) < OUTPUT_RATE_OFFSET + 2:
        return None
    return struct.unpack_from("<H", device_control, OUTPUT_RATE_OFFSET)[0]


class TimestampUnwrapper:
    """The uint32 µs clock as seconds that keep increasing across its wrap (every ~71.6 min)."""

    WRAP = 2**32

    def __init__(self):
        self._last: int | None = None
        self._wraps = 0

    def seconds(self, ts_us: int) -> float:
        if self._last is not None and ts_us < self._last and self._last - ts_us > self.WRAP // 2:
            self._wraps += 1
        self._last = ts_us
        return (ts_us + self._wraps * self.WRAP) * 1e-6
