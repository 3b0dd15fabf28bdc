"""Live-stream messages: parsing what gateways and browsers send, building what
the server sends. No I/O here; see docs/protocol.md for the wire format.

Every message is a JSON object with a ``type``; ingest sample batches may also
come as one compact binary frame (:func:`encode_binary_samples`), which is
the same batch without the JSON cost at 1000 Hz.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kneetrack.errors import InputError
from kneetrack.io.timing import AT_TIME_STAMPS, declared_timing
from kneetrack.jsonsafe import json_safe
from kneetrack.recording import MIN_RATE_HZ
from kneetrack.units import acc_scale, gyr_scale
from kneetrack.vocab import PhaseRequest

try:  # optional: ~7x faster parsing of 1000 Hz JSON packets; the standard library otherwise
    import orjson as _orjson
except ImportError:  # pragma: no cover - depends on the environment
    _orjson = None

# ------------------------------------------------------------------ constants
CHANNELS = ("thigh_acc", "thigh_gyr", "shank_acc", "shank_gyr")
N_CHANNELS = 12  # 4 sensors quantities x 3 axes, in CHANNELS order
MAX_BATCH_SAMPLES = 20_000
MAX_SAMPLE_RATE_HZ = 4000.0
MIN_SAMPLE_RATE_HZ = MIN_RATE_HZ  # the recordings' time check: what is stored must also process
MAX_SEQ = 2**53 - 1  # exact in JSON for every client (JavaScript numbers)
MAX_ABS_T_S = 1e10  # |device time| in s: Unix time in s fits (until 2286); 1e300 is no device time

BINARY_MAGIC = b"KTB1"
# magic (4s), seq (uint64), n samples (uint32); then n float64 t, then n x 12 float32 values
_BINARY_HEADER = struct.Struct("<4sQI")
BINARY_HEADER_BYTES = _BINARY_HEADER.size  # 16

_ACC_SCALE = {u: acc_scale(u) for u in ("m/s^2", "m/s2", "g")}  # the units a gateway may declare
_GYR_SCALE = {u: gyr_scale(u) for u in ("rad/s", "deg/s")}

PHASE_REQUESTS = PhaseRequest.values()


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

    def to_meta(self) -> dict:
        return {
            "sample_rate_hz": self.sample_rate_hz,
            "side": self.side,
            "sample_timing": self.sample_timing,
            "units": {"acc": self.acc_unit, "gyr": self.gyr_unit},
            "devices": dict(self.devices),
            "gateway": self.gateway,
        }

    def check_continues(self, meta: dict | None, *, db_side: str | None, has_samples: bool) -> None:
        """A gateway (re)connecting must describe the same stream as before (``meta``, what
        :meth:`to_meta` gave when the stream began) and the session's leg (``db_side``)."""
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
        if self.side and self.side != meta["side"]:
            raise ProtocolError(
                f"this session's stream is for the {meta['side']} leg; the gateway now says {self.side}.",
                code="hello_mismatch")
        timing = meta.get("sample_timing", AT_TIME_STAMPS)
        if self.sample_timing != timing:
            raise ProtocolError(
                f"this session's stream has sample_timing {timing!r}; the gateway now says "
                f"{self.sample_timing!r}. Stop the session (phase stop) before changing it.", code="hello_mismatch")


@dataclass(frozen=True)
class SampleBatch:
    """One packet of samples, converted to SI units.

    Attributes:
        seq: the gateway's packet sequence number.
        t_s: (n,) device time in s, strictly increasing.
        values: (n, 12) thigh_acc xyz (m/s^2), thigh_gyr xyz (rad/s), shank_acc xyz, shank_gyr xyz.
    """

    seq: int
    t_s: np.ndarray
    values: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def rows(self) -> np.ndarray:
        """(n, 13) t_s then the 12 values: the layout of the raw store (computed once)."""
        cached = self.__dict__.get("_rows")
        if cached is None:
            cached = np.column_stack([self.t_s, self.values])
            object.__setattr__(self, "_rows", cached)
        return cached

    @property
    def thigh_acc_m_s2(self) -> np.ndarray:
        return self.values[:, 0:3]

    @property
    def thigh_gyr_rad_s(self) -> np.ndarray:
        return self.values[:, 3:6]

    @property
    def shank_acc_m_s2(self) -> np.ndarray:
        return self.values[:, 6:9]

    @property
    def shank_gyr_rad_s(self) -> np.ndarray:
        return self.values[:, 9:12]


@dataclass(frozen=True)
class Bye:
    """The gateway has sent everything (end of file / session over)."""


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
    if side not in ("left", "right", None):
        raise ProtocolError(f"side must be 'left' or 'right', got {show(side)}.")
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
        sample_timing=timing or AT_TIME_STAMPS,
    )


def _is_scalar(val: Any) -> bool:
    return not isinstance(val, (list, dict))


def _seq(obj: dict) -> int:
    seq = obj.get("seq")
    if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq <= MAX_SEQ:
        raise ProtocolError(f"'seq' must be an integer from 0 to 2^53 - 1, got {show(seq)}.", code="bad_seq")
    return seq


def check_batch(seq: int, t_s: np.ndarray, values: np.ndarray) -> None:
    """Refuse a batch that is empty, too large, non-finite or not increasing in time."""
    n = len(t_s)
    if n == 0:
        raise ProtocolError("a samples message needs at least one sample.", code="bad_samples", seq=seq)
    if n > MAX_BATCH_SAMPLES:
        raise ProtocolError(
            f"{n} samples in one message; send at most {MAX_BATCH_SAMPLES} (e.g. 20 ms packets).",
            code="bad_samples", seq=seq,
        )
    if not (np.isfinite(t_s).all() and np.isfinite(values).all()):
        raise ProtocolError("samples contain NaN or inf; drop or repair those samples on the gateway.",
                            code="bad_samples", seq=seq)
    if np.abs(t_s).max() > MAX_ABS_T_S:
        raise ProtocolError(f"t = {float(np.abs(t_s).max()):.6g} s is no device time (|t| must be at most "
                            f"{MAX_ABS_T_S:.0e} s); packet dropped.", code="bad_time", seq=seq)
    if n > 1 and (t_s[1:] <= t_s[:-1]).any():  # (np.diff's call costs 3x this on a live packet)
        raise ProtocolError("t is not strictly increasing inside the batch; sort samples by device time.",
                            code="bad_time", seq=seq)


def parse_samples_json(obj: dict, hello: Hello) -> SampleBatch:
    seq = _seq(obj)
    try:
        t_s = np.asarray(obj["t"], dtype=np.float64)
        cols = [np.asarray(obj[c], dtype=np.float64) for c in CHANNELS]
    except KeyError as exc:
        raise ProtocolError(f"samples message is missing {exc.args[0]!r}; it needs t, "
                            + ", ".join(CHANNELS) + ".", code="bad_samples", seq=seq) from None
    except (TypeError, ValueError):
        raise ProtocolError("t and the sensor arrays must hold numbers only.", code="bad_samples", seq=seq) from None
    n = len(t_s) if t_s.ndim == 1 else -1
    if n < 0:
        raise ProtocolError("t must be a flat list of times in s.", code="bad_samples", seq=seq)
    for name, c in zip(CHANNELS, cols):
        if c.shape != (n, 3):
            raise ProtocolError(f"{name} must be {n} rows of [x, y, z] (one per time stamp), got shape "
                                f"{c.shape}.", code="bad_samples", seq=seq)
    values = np.concatenate(cols, axis=1) if n else np.zeros((0, N_CHANNELS))
    check_batch(seq, t_s, values)
    return SampleBatch(seq, t_s, to_si(values, hello))


def to_si(values: np.ndarray, hello: Hello) -> np.ndarray:
    """Scale (n, 12) values from the gateway's units to m/s^2 and rad/s (returns a new array)."""
    acc, gyr = _ACC_SCALE[hello.acc_unit], _GYR_SCALE[hello.gyr_unit]
    if acc == 1.0 and gyr == 1.0:
        return np.array(values, dtype=np.float64, copy=True)
    scale = np.array([acc] * 3 + [gyr] * 3 + [acc] * 3 + [gyr] * 3)
    return values * scale


def _scale_in_place(values: np.ndarray, hello: Hello) -> np.ndarray:
    acc, gyr = _ACC_SCALE[hello.acc_unit], _GYR_SCALE[hello.gyr_unit]
    if acc != 1.0 or gyr != 1.0:
        values *= np.array([acc] * 3 + [gyr] * 3 + [acc] * 3 + [gyr] * 3)
    return values


def parse_ingest_text(text: str, hello: Hello | None):
    """Parse one text frame from a gateway (``hello`` is None until the gateway has sent one) -> a
    Hello, SampleBatch, Bye or Status (:mod:`kneetrack.service.live.status_message`)."""
    obj = parse_json_object(text)
    kind = obj["type"]
    if kind == "hello":
        return parse_hello(obj)
    if kind == "samples":
        if hello is None:
            raise ProtocolError("send a 'hello' (sample_rate_hz, units, side, devices) before samples.",
                                code="no_hello")
        return parse_samples_json(obj, hello)
    if kind == "bye":
        return Bye()
    if kind == "status":
        if hello is None:
            raise ProtocolError("send a 'hello' before status.", code="no_hello")
        from kneetrack.service.live.status_message import parse_status  # (it imports this module)

        return parse_status(obj)
    raise ProtocolError(f"unknown message type {show(kind)}; a gateway sends hello, samples, status or bye.",
                        code="unknown_type")


def parse_json_object(text: str) -> dict:
    obj = None
    if _orjson is not None:
        try:
            obj = _orjson.loads(text)
        except ValueError:  # strict JSON only: let the standard parser try (NaN) and word the error
            obj = None
    try:
        obj = obj if obj is not None else json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"not valid JSON ({exc}).") from None
    except RecursionError:  # the standard parser recurses per level (orjson stops at 1024 levels)
        raise ProtocolError("not valid JSON: nested too deeply (a message needs 3 levels).") from None
    if not isinstance(obj, dict) or not isinstance(obj.get("type"), str):
        raise ProtocolError("every message must be a JSON object with a string 'type'.")
    return obj


def parse_binary_samples(data: bytes, hello: Hello | None) -> SampleBatch:
    """Parse the compact binary frame (see :func:`encode_binary_samples`)."""
    if hello is None:
        raise ProtocolError("send a 'hello' text message before binary sample frames.", code="no_hello")
    if len(data) < BINARY_HEADER_BYTES:
        raise ProtocolError("binary frame shorter than its 16-byte header.", code="bad_binary")
    magic, seq, n = _BINARY_HEADER.unpack_from(data)
    if magic != BINARY_MAGIC:
        raise ProtocolError(f"binary frame must start with {BINARY_MAGIC!r}, got {magic!r}.", code="bad_binary")
    if seq > MAX_SEQ:
        raise ProtocolError(f"'seq' must be an integer from 0 to 2^53 - 1, got {seq}.", code="bad_seq")
    want = BINARY_HEADER_BYTES + n * 8 + n * N_CHANNELS * 4
    if len(data) != want:
        raise ProtocolError(f"binary frame for {n} samples must be {want} bytes, got {len(data)}.",
                            code="bad_binary", seq=seq)
    rows = np.empty((n, 1 + N_CHANNELS))  # the raw store's row layout (t_s and values are views): no column_stack
    rows[:, 0] = np.frombuffer(data, dtype="<f8", count=n, offset=BINARY_HEADER_BYTES)
    rows[:, 1:] = np.frombuffer(data, dtype="<f4", count=n * N_CHANNELS, offset=BINARY_HEADER_BYTES + 8 * n).reshape(n, -1)
    check_batch(seq, rows[:, 0], rows[:, 1:])
    batch = SampleBatch(seq, rows[:, 0], _scale_in_place(rows[:, 1:], hello))  # (scaled in place: rows too)
    object.__setattr__(batch, "_rows", rows)
    return batch


# ------------------------------------------------------------------ client-side encoders
def encode_binary_samples(seq: int, t_s: np.ndarray, values: np.ndarray) -> bytes:
    """Binary frame: b"KTB1", uint64 seq, uint32 n (little-endian), n float64 t, n x 12 float32."""
    t_s = np.ascontiguousarray(t_s, dtype="<f8")
    values = np.ascontiguousarray(values, dtype="<f4")
    if values.shape != (len(t_s), N_CHANNELS):
        raise ValueError(f"values must be (n, {N_CHANNELS}), got {values.shape}")
    return _BINARY_HEADER.pack(BINARY_MAGIC, seq, len(t_s)) + t_s.tobytes() + values.tobytes()


def encode_samples_json(seq: int, t_s: np.ndarray, values: np.ndarray) -> str:
    """The JSON ``samples`` message for (n,) t and (n, 12) values."""
    msg: dict[str, Any] = {"type": "samples", "seq": int(seq), "t": np.asarray(t_s, float).tolist()}
    values = np.asarray(values, float)
    for i, name in enumerate(CHANNELS):
        msg[name] = values[:, 3 * i:3 * i + 3].tolist()
    return json.dumps(msg, separators=(",", ":"))


def hello_message(sample_rate_hz: float, side: str | None = None, *, devices: dict | None = None,
                  gateway: str | None = None, sample_timing: str = AT_TIME_STAMPS) -> str:
    msg = {"type": "hello", "sample_rate_hz": sample_rate_hz, "side": side,
           "units": {"acc": "m/s^2", "gyr": "rad/s"}, "devices": devices or {}, "gateway": gateway}
    if sample_timing != AT_TIME_STAMPS:
        msg["sample_timing"] = sample_timing
    return dumps(msg)


# ------------------------------------------------------------------ server -> clients
def dumps(obj: dict) -> str:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


def error_message(code: str, message: str, *, fatal: bool = False, **extra: Any) -> str:
    return dumps({"type": "error", "code": code, "message": message, "fatal": fatal, **extra})


def angle_message(t_s: np.ndarray, knee_flexion_deg: np.ndarray, flags: dict[str, int] | None = None) -> str:
    """``{"type":"angle","t":[...],"knee_flexion_deg":[...]}``; t to 1 us, angle to 1e-4 deg;
    with ``flags``, ``"flags": {name: number of these samples flagged}`` (the estimator's health
    flags: ``acc_rejected``, ``converging``, ``axis_ill_defined``).

    A non-finite angle (the estimator could not tell) is sent as null."""
    # what np.round(x, 6) and (x, 4) compute (x * 10^d, rint, / 10^d): the same bits at 2/3 of its call cost
    t, deg = np.rint(np.asarray(t_s, float) * 1e6) / 1e6, np.rint(np.asarray(knee_flexion_deg, float) * 1e4) / 1e4
    msg: dict[str, Any] = {"type": "angle", "t": t, "knee_flexion_deg": deg}
    if flags is not None:
        msg["flags"] = {str(k): int(v) for k, v in flags.items()}
    if _orjson is not None and np.isfinite(deg).all():
        return _orjson.dumps(msg, option=_orjson.OPT_SERIALIZE_NUMPY).decode()
    msg["t"], msg["knee_flexion_deg"] = t.tolist(), json_safe(deg.tolist())
    return dumps(msg)


def parse_phase_request(body: Any) -> str:
    if not isinstance(body, dict) or body.get("phase") not in PHASE_REQUESTS:
        got = body.get("phase") if isinstance(body, dict) else body
        raise ProtocolError(f"phase must be one of {', '.join(PHASE_REQUESTS)}; got {show(got)}.",
                            code="bad_phase")
    return body["phase"]


