"""The ``hello`` of an ingest connection (docs/protocol.md): what a gateway streams — its
rate, units, side, sensors (one leg's thigh and shank, or the four sensors of both knees) and
sample timing — parsed and checked against the stream a session already holds. No I/O here."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

from kneetrack.errors import InputError
from kneetrack.io.timing import AT_TIME_STAMPS, declared_timing
from kneetrack.recording import MIN_RATE_HZ
from kneetrack.units import acc_scale, gyr_scale

CHANNELS = ("thigh_acc", "thigh_gyr", "shank_acc", "shank_gyr")
N_CHANNELS = 12  # 4 sensors quantities x 3 axes, in CHANNELS order
# a both-knees stream (hello ``sensors`` = BILATERAL_SENSORS): the left leg's four keys, then the right's,
# each in CHANNELS order (the native bilateral CSV's column order, kneetrack.columns.BILATERAL_COLUMNS)
ONE_LEG_SENSORS = ("thigh", "shank")
BILATERAL_SENSORS = ("left_thigh", "left_shank", "right_thigh", "right_shank")
BILATERAL_CHANNELS = tuple(f"{leg}_{c}" for leg in ("left", "right") for c in CHANNELS)
N_BILATERAL_CHANNELS = 24
MAX_SAMPLE_RATE_HZ = 4000.0
MIN_SAMPLE_RATE_HZ = MIN_RATE_HZ  # the recordings' time check: what is stored must also process

_ACC_SCALE = {u: acc_scale(u) for u in ("m/s^2", "m/s2", "g")}  # the units a gateway may declare
_GYR_SCALE = {u: gyr_scale(u) for u in ("rad/s", "deg/s")}


def show(val: Any) -> str:
    """A client's value for an error message: short, and never a recursion through a nested value."""
    if isinstance(val, (list, dict)):
        return f"a JSON {'array' if isinstance(val, list) else 'object'}"
    text = repr(val)
    return text if len(text) <= 60 else text[:57] + "..."


class ProtocolError(ValueError):
    """A message that cannot be understood; ``code`` is machine-readable, the text is for people."""

    def __init__(self, message: str, *, code: str = "bad_message", seq: int | None = None):
        self.code = code
        self.seq = seq
        super().__init__(message)


# ------------------------------------------------------------------ gateway -> server
@dataclass(frozen=True)
class Hello:
    """The first message of an ingest connection."""

    sample_rate_hz: float
    side: str | None = None  # None: the session's side (default right)
    acc_unit: str = "m/s^2"
    gyr_unit: str = "rad/s"
    devices: dict = field(default_factory=dict)
    gateway: str | None = None
    sample_timing: str = AT_TIME_STAMPS  # or INTERVAL_MEAN: the server moves the values (kneetrack.io.timing)
    sensors: tuple[str, ...] = ONE_LEG_SENSORS  # or BILATERAL_SENSORS: four sensors, side "both"

    @property
    def bilateral(self) -> bool:
        """Both knees: four sensors in each sample (24 values), side ``both``."""
        return self.sensors == BILATERAL_SENSORS

    @property
    def channels(self) -> tuple[str, ...]:
        """The JSON keys of a samples message, in the order of a row's values."""
        return BILATERAL_CHANNELS if self.bilateral else CHANNELS

    @property
    def n_channels(self) -> int:
        return N_BILATERAL_CHANNELS if self.bilateral else N_CHANNELS

    def to_meta(self) -> dict:
        meta = {
            "sample_rate_hz": self.sample_rate_hz,
            "side": self.side,
            "sample_timing": self.sample_timing,
            "units": {"acc": self.acc_unit, "gyr": self.gyr_unit},
            "devices": dict(self.devices),
            "gateway": self.gateway,
        }
        if self.bilateral:  # (a one-leg stream's state file stays as it was)
            meta["sensors"] = list(self.sensors)
        return meta

    def check_continues(self, meta: dict | None, *, db_side: str | None, has_samples: bool) -> None:
        """A gateway (re)connecting must describe the same stream as before (``meta``, what
        :meth:`to_meta` gave when the stream began) and the session's leg (``db_side``): a session of
        both knees takes four sensors, a one-leg session two."""
        if db_side == "both" and not self.bilateral:
            raise ProtocolError(
                "this session is for both knees: the gateway must stream four sensors (hello 'sensors': "
                + json.dumps(list(BILATERAL_SENSORS)) + "), not one leg's thigh and shank.", code="hello_mismatch")
        if db_side in ("left", "right") and self.bilateral:
            raise ProtocolError(
                f"this session is for the {db_side} leg (two sensors); the gateway streams four sensors (both knees). "
                "Set the session's leg to both, or stream the two sensors of that leg.", code="hello_mismatch")
        if self.side and db_side and self.side != db_side:
            raise ProtocolError(
                f"the gateway says the {self.side} leg but this session is for the {db_side} leg; "
                "fix the gateway's side (or leave it out to use the session's).", code="hello_mismatch")
        if meta is None or not has_samples:
            return
        if abs(self.sample_rate_hz - meta["sample_rate_hz"]) > 1e-6 * meta["sample_rate_hz"]:
            raise ProtocolError(
                f"this session's stream runs at {meta['sample_rate_hz']} Hz; the gateway now says "
                f"{self.sample_rate_hz} Hz. Stop the session (phase stop) before changing the rate.",
                code="hello_mismatch")
        if self.bilateral != (meta.get("side") == "both"):
            raise ProtocolError(
                f"this session's stream has {'four' if meta.get('side') == 'both' else 'two'} sensors; the gateway now "
                f"sends {'four' if self.bilateral else 'two'}. Stop the session (phase stop) before changing them.",
                code="hello_mismatch")
        if self.side and self.side != meta["side"]:
            raise ProtocolError(
                f"this session's stream is for the {meta['side']} leg; the gateway now says {self.side}.",
                code="hello_mismatch")
        timing = meta.get("sample_timing", AT_TIME_STAMPS)
        if self.sample_timing != timing:
            raise ProtocolError(
                f"this session's stream has sample_timing {timing!r}; the gateway now says "
                f"{self.sample_timing!r}. Stop the session (phase stop) before changing it.", code="hello_mismatch")


def _number(obj: dict, key: str, *, required: bool = True, default: Any = None) -> Any:
    if key not in obj:
        if required:
            raise ProtocolError(f"'{key}' is missing from the {show(obj.get('type'))} message.")
        return default
    val = obj[key]
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
        raise ProtocolError(f"'{key}' must be a finite number, got {show(val)}.")
    return val


def parse_hello(obj: dict) -> Hello:
    rate = float(_number(obj, "sample_rate_hz"))
    if not MIN_SAMPLE_RATE_HZ <= rate <= MAX_SAMPLE_RATE_HZ:
        raise ProtocolError(f"sample_rate_hz must be between {MIN_SAMPLE_RATE_HZ:.0f} and {MAX_SAMPLE_RATE_HZ:.0f} "
                            f"(a knee angle needs at least {MIN_SAMPLE_RATE_HZ:.0f} Hz), got {rate}.")
    side = obj.get("side")
    if side not in ("left", "right", "both", None):
        raise ProtocolError(f"side must be 'left', 'right' or 'both', got {show(side)}.")
    sensors = _sensors(obj.get("sensors"), side)
    side = "both" if sensors == BILATERAL_SENSORS else side
    units = obj.get("units") or {}
    if not isinstance(units, dict):
        raise ProtocolError("units must be an object like {\"acc\": \"m/s^2\", \"gyr\": \"rad/s\"}.")
    acc_unit = units.get("acc", "m/s^2")
    gyr_unit = units.get("gyr", "rad/s")
    if not isinstance(acc_unit, str) or acc_unit not in _ACC_SCALE:
        raise ProtocolError(f"units.acc must be one of {sorted(_ACC_SCALE)}, got {show(acc_unit)}.", code="bad_units")
    if not isinstance(gyr_unit, str) or gyr_unit not in _GYR_SCALE:
        raise ProtocolError(f"units.gyr must be one of {sorted(_GYR_SCALE)}, got {show(gyr_unit)}.", code="bad_units")
    devices = obj.get("devices") or {}
    if not isinstance(devices, dict) or not all(_is_scalar(v) for v in devices.values()):
        raise ProtocolError("devices must be an object like {\"thigh\": \"id\", \"shank\": \"id\"}.")
    gateway = obj.get("gateway")
    if not _is_scalar(gateway):
        raise ProtocolError("gateway must be a name (a string), like \"pixel-7\".")
    timing = obj.get("sample_timing")
    timing = timing if _is_scalar(timing) else show(timing)
    try:
        timing = declared_timing(None if timing is None else str(timing))
    except InputError:
        raise ProtocolError(f"sample_timing must be 'at_time_stamps' (each value is the signal at its time stamp) or "
                            "'interval_mean' (the mean over the interval before it, as Xsens devices send them), "
                            f"got {show(timing)}.", code="bad_timing") from None
    return Hello(
        sample_rate_hz=rate, side=side, acc_unit=acc_unit, gyr_unit=gyr_unit,
        devices={str(k): str(v) for k, v in devices.items()},
        gateway=str(gateway) if gateway is not None else None,
        sample_timing=timing or AT_TIME_STAMPS, sensors=sensors,
    )


def _sensors(val: Any, side: str | None) -> tuple[str, ...]:
    """The hello's ``sensors``: left out or ``["thigh", "shank"]`` for one leg, the four
    :data:`BILATERAL_SENSORS` (any order) for both knees; ``side`` must agree."""
    if val is None:
        if side == "both":
            raise ProtocolError("side 'both' needs the four sensors in the hello: 'sensors': "
                                + json.dumps(list(BILATERAL_SENSORS)) + ".")
        return ONE_LEG_SENSORS
    if not isinstance(val, list) or not all(isinstance(v, str) for v in val):
        raise ProtocolError("sensors must be a list of names, like " + json.dumps(list(BILATERAL_SENSORS)) + ".")
    if sorted(val) == sorted(ONE_LEG_SENSORS):
        if side == "both":
            raise ProtocolError("side 'both' needs four sensors (" + ", ".join(BILATERAL_SENSORS)
                                + "); the hello lists only thigh and shank.")
        return ONE_LEG_SENSORS
    if sorted(val) == sorted(BILATERAL_SENSORS):
        if side in ("left", "right"):
            raise ProtocolError(f"four sensors are both knees, but the hello says side {side!r}: "
                                "say side 'both' (or leave it out).")
        return BILATERAL_SENSORS
    raise ProtocolError("sensors must be [\"thigh\", \"shank\"] (one leg) or the four sensors "
                        + json.dumps(list(BILATERAL_SENSORS)) + f" (both knees), got {show(val)}.")


def _is_scalar(val: Any) -> bool:
    return not isinstance(val, (list, dict))
