"""The gateway's ``status`` message (its sensors' battery, signal, rate): checked and bounded before
anything of it reaches the viewers (docs/protocol.md, "status"). No I/O."""

from __future__ import annotations

import math
from dataclasses import dataclass

from kneetrack.service.live.protocol import MAX_SAMPLE_RATE_HZ, ProtocolError, dumps, show


@dataclass(frozen=True)
class Status:
    """The gateway's word on its sensors (battery, signal, rate), checked and bounded: see
    :func:`parse_status`. ``sensors`` maps "thigh"/"shank" to the checked fields."""

    sensors: dict

    def message(self) -> str:
        return dumps({"type": "status", "sensors": self.sensors})


STATUS_ROLES = ("thigh", "shank")
BILATERAL_STATUS_ROLES = ("left_thigh", "left_shank", "right_thigh", "right_shank")  # a both-knees gateway's
_STATUS_RANGES = {"battery_pct": (0.0, 100.0), "signal_pct": (0.0, 100.0), "rssi_dbm": (-150.0, 0.0),
                  "rate_hz": (0.0, MAX_SAMPLE_RATE_HZ)}
MAX_DEVICE_ID_CHARS = 64


def parse_status(obj: dict) -> Status:
    """``{"type": "status", "sensors": {"thigh": {...}, "shank": {...}}}`` (a both-knees gateway: the four
    roles ``left_thigh`` ... ``right_shank``): each sensor's ``id`` (a
    string of at most 64 characters, or null), ``connected`` (bool), ``battery_pct`` and ``signal_pct``
    (0-100), ``rssi_dbm`` (-150-0) and ``rate_hz`` (0-4000), each a number or null. Anything else
    (another role, another field, a value out of its range) is refused: nothing a gateway says reaches
    the viewers unchecked."""
    sensors = obj.get("sensors")
    if not isinstance(sensors, dict) or not sensors or not (
            set(sensors) <= set(STATUS_ROLES) or set(sensors) <= set(BILATERAL_STATUS_ROLES)):
        raise ProtocolError("status needs 'sensors': an object with 'thigh' and/or 'shank' (both knees: "
                            "left_thigh, left_shank, right_thigh, right_shank).", code="bad_status")
    out = {}
    for role, info in sensors.items():
        if not isinstance(info, dict):
            raise ProtocolError(f"status: sensors.{role} must be an object.", code="bad_status")
        unknown = set(info) - {"id", "connected", *_STATUS_RANGES}
        if unknown:
            raise ProtocolError(f"status: unknown field(s) {', '.join(sorted(map(show, unknown)))} for the {role} "
                                "sensor; send id, connected, battery_pct, signal_pct, rssi_dbm, rate_hz.",
                                code="bad_status")
        sid = info.get("id")
        if sid is not None and (not isinstance(sid, str) or len(sid) > MAX_DEVICE_ID_CHARS or not sid.isprintable()):
            raise ProtocolError(f"status: the {role} sensor's id must be a printable string of at most "
                                f"{MAX_DEVICE_ID_CHARS} characters, got {show(sid)}.", code="bad_status")
        connected = info.get("connected")
        if connected is not None and not isinstance(connected, bool):
            raise ProtocolError(f"status: sensors.{role}.connected must be true or false.", code="bad_status")
        checked = {"id": sid, "connected": connected}
        for key, (lo, hi) in _STATUS_RANGES.items():
            val = info.get(key)
            if val is not None and (isinstance(val, bool) or not isinstance(val, (int, float))
                                    or not math.isfinite(val) or not lo <= val <= hi):
                raise ProtocolError(f"status: sensors.{role}.{key} must be a number from {lo:g} to {hi:g} or null, "
                                    f"got {show(val)}.", code="bad_status")
            checked[key] = None if val is None else round(float(val), 2)
        out[role] = checked
    return Status(out)
