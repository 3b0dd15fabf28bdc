"""Live-stream messages: parsing what gateways and browsers send, building what
the server sends. No I/O here; see docs/protocol.md for the wire format.

Every message is a JSON object with a ``type``; ingest sample batches may also
come as one compact binary frame (:func:`encode_binary_samples`), which is
the same batch without the JSON cost at 1000 Hz.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

from kneetrack.io.timing import AT_TIME_STAMPS
from kneetrack.jsonsafe import json_safe
from kneetrack.service.live.hello import (  # noqa: F401  (the hello's names are kept here too)
    _ACC_SCALE,
    _GYR_SCALE,
    BILATERAL_CHANNELS,
    BILATERAL_SENSORS,
    CHANNELS,
    MAX_SAMPLE_RATE_HZ,
    MIN_SAMPLE_RATE_HZ,
    N_BILATERAL_CHANNELS,
    N_CHANNELS,
    ONE_LEG_SENSORS,
    Hello,
    ProtocolError,
    _is_scalar,
    _number,
    parse_hello,
    show,
)
from kneetrack.vocab import PhaseRequest

try:  # optional: ~7x faster parsing of 1000 Hz JSON packets; the standard library otherwise
    import orjson as _orjson
except ImportError:  # pragma: no cover - depends on the environment
    _orjson = None

# ------------------------------------------------------------------ constants
MAX_BATCH_SAMPLES = 20_000
MAX_SEQ = 2**53 - 1  # exact in JSON for every client (JavaScript numbers)
MAX_ABS_T_S = 1e10  # |device time| in s: Unix time in s fits (until 2286); 1e300 is no device time

BINARY_MAGIC = b"KTB1"
# magic (4s), seq (uint64), n samples (uint32); then n float64 t, then n x 12 float32 values (24: both knees)
_BINARY_HEADER = struct.Struct("<4sQI")
BINARY_HEADER_BYTES = _BINARY_HEADER.size  # 16

PHASE_REQUESTS = PhaseRequest.values()


# ------------------------------------------------------------------ gateway -> server
@dataclass(frozen=True)
class SampleBatch:
    """One packet of samples, converted to SI units.

    Attributes:
        seq: the gateway's packet sequence number.
        t_s: (n,) device time in s, strictly increasing.
        values: (n, 12) thigh_acc xyz (m/s^2), thigh_gyr xyz (rad/s), shank_acc xyz, shank_gyr xyz; (n, 24)
            for both knees: the left leg's 12, then the right's (:data:`BILATERAL_CHANNELS`).
    """

    seq: int
    t_s: np.ndarray
    values: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def rows(self) -> np.ndarray:
        """(n, 13) t_s then the 12 values (n, 25 for both knees): the layout of the raw store (computed once)."""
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
    channels = hello.channels
    try:
        t_s = np.asarray(obj["t"], dtype=np.float64)
        cols = [np.asarray(obj[c], dtype=np.float64) for c in channels]
    except KeyError as exc:
        raise ProtocolError(f"samples message is missing {exc.args[0]!r}; it needs t, "
                            + ", ".join(channels) + ".", code="bad_samples", seq=seq) from None
    except (TypeError, ValueError):
        raise ProtocolError("t and the sensor arrays must hold numbers only.", code="bad_samples", seq=seq) from None
    n = len(t_s) if t_s.ndim == 1 else -1
    if n < 0:
        raise ProtocolError("t must be a flat list of times in s.", code="bad_samples", seq=seq)
    for name, c in zip(channels, cols):
        if c.shape != (n, 3):
            raise ProtocolError(f"{name} must be {n} rows of [x, y, z] (one per time stamp), got shape "
                                f"{c.shape}.", code="bad_samples", seq=seq)
    values = np.concatenate(cols, axis=1) if n else np.zeros((0, hello.n_channels))
    check_batch(seq, t_s, values)
    return SampleBatch(seq, t_s, to_si(values, hello))


def to_si(values: np.ndarray, hello: Hello) -> np.ndarray:
    """Scale (n, 12) (or (n, 24), both knees) values from the gateway's units to m/s^2 and rad/s
    (returns a new array)."""
    acc, gyr = _ACC_SCALE[hello.acc_unit], _GYR_SCALE[hello.gyr_unit]
    if acc == 1.0 and gyr == 1.0:
        return np.array(values, dtype=np.float64, copy=True)
    return values * _scale(acc, gyr, values.shape[1] // 6)


def _scale(acc: float, gyr: float, n_sensors: int) -> np.ndarray:
    return np.array(([acc] * 3 + [gyr] * 3) * n_sensors)


def _scale_in_place(values: np.ndarray, hello: Hello) -> np.ndarray:
    acc, gyr = _ACC_SCALE[hello.acc_unit], _GYR_SCALE[hello.gyr_unit]
    if acc != 1.0 or gyr != 1.0:
        values *= _scale(acc, gyr, values.shape[1] // 6)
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
    n_channels = hello.n_channels  # 12, or 24 for both knees
    want = BINARY_HEADER_BYTES + n * 8 + n * n_channels * 4
    if len(data) != want:
        layout = " (both knees: 24 values per sample)" if hello.bilateral else ""
        raise ProtocolError(f"binary frame for {n} samples must be {want} bytes{layout}, got {len(data)}.",
                            code="bad_binary", seq=seq)
    rows = np.empty((n, 1 + n_channels))  # the raw store's row layout (t_s and values are views): no column_stack
    t_s = np.frombuffer(data, dtype="<f8", count=n, offset=BINARY_HEADER_BYTES)
    values = np.frombuffer(data, dtype="<f4", count=n * n_channels, offset=BINARY_HEADER_BYTES + 8 * n)
    if not (0 < n <= MAX_BATCH_SAMPLES and _compiled_rows(t_s, values, rows)):  # else: the numpy path's answer
        rows[:, 0] = t_s
        rows[:, 1:] = values.reshape(n, -1)
        check_batch(seq, rows[:, 0], rows[:, 1:])
    batch = SampleBatch(seq, rows[:, 0], _scale_in_place(rows[:, 1:], hello))  # (scaled in place: rows too)
    object.__setattr__(batch, "_rows", rows)
    return batch


_rows_kernel = None  # live.frame_kernel.rows_kernel once the live hub installed it (server start)


def use_rows_kernel(kernel) -> None:
    global _rows_kernel
    _rows_kernel = kernel


def _compiled_rows(t_s: np.ndarray, values: np.ndarray, rows: np.ndarray) -> bool:
    """True when the compiled kernel filled ``rows`` and every check passed; False (the numpy path
    then fills, checks and raises) without a kernel, for a frame that fails a check, or for arrays the
    kernel does not take (a buffer not 8-byte aligned)."""
    if _rows_kernel is None:
        return False
    try:
        return _rows_kernel(t_s, values, rows, MAX_ABS_T_S) == 0
    except TypeError:
        return False


# ------------------------------------------------------------------ client-side encoders
def encode_binary_samples(seq: int, t_s: np.ndarray, values: np.ndarray) -> bytes:
    """Binary frame: b"KTB1", uint64 seq, uint32 n (little-endian), n float64 t, n x 12 float32
    (n x 24 for a both-knees stream)."""
    t_s = np.ascontiguousarray(t_s, dtype="<f8")
    values = np.ascontiguousarray(values, dtype="<f4")
    if values.ndim != 2 or values.shape[0] != len(t_s) or values.shape[1] not in (N_CHANNELS, N_BILATERAL_CHANNELS):
        raise ValueError(f"values must be (n, {N_CHANNELS}) or (n, {N_BILATERAL_CHANNELS}), got {values.shape}")
    return _BINARY_HEADER.pack(BINARY_MAGIC, seq, len(t_s)) + t_s.tobytes() + values.tobytes()


def encode_samples_json(seq: int, t_s: np.ndarray, values: np.ndarray) -> str:
    """The JSON ``samples`` message for (n,) t and (n, 12) values ((n, 24): both knees' keys)."""
    msg: dict[str, Any] = {"type": "samples", "seq": int(seq), "t": np.asarray(t_s, float).tolist()}
    values = np.asarray(values, float)
    channels = BILATERAL_CHANNELS if values.shape[1] == N_BILATERAL_CHANNELS else CHANNELS
    for i, name in enumerate(channels):
        msg[name] = values[:, 3 * i:3 * i + 3].tolist()
    return json.dumps(msg, separators=(",", ":"))


def hello_message(sample_rate_hz: float, side: str | None = None, *, devices: dict | None = None,
                  gateway: str | None = None, sample_timing: str = AT_TIME_STAMPS,
                  sensors: tuple[str, ...] | None = None) -> str:
    """``sensors`` :data:`BILATERAL_SENSORS` (or side ``both``): a both-knees stream."""
    if side == "both" and sensors is None:
        sensors = BILATERAL_SENSORS
    msg = {"type": "hello", "sample_rate_hz": sample_rate_hz, "side": side,
           "units": {"acc": "m/s^2", "gyr": "rad/s"}, "devices": devices or {}, "gateway": gateway}
    if sample_timing != AT_TIME_STAMPS:
        msg["sample_timing"] = sample_timing
    if sensors is not None and tuple(sensors) != ONE_LEG_SENSORS:
        msg["sensors"] = list(sensors)
    return dumps(msg)


# ------------------------------------------------------------------ server -> clients
def dumps(obj: dict) -> str:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


def error_message(code: str, message: str, *, fatal: bool = False, **extra: Any) -> str:
    return dumps({"type": "error", "code": code, "message": message, "fatal": fatal, **extra})


def angle_message(t_s: np.ndarray, knee_flexion_deg: np.ndarray, flags: dict[str, int] | None = None) -> str:
    """``{"type":"angle","t":[...],"knee_flexion_deg":[...]}``; t to 1 us, angle to 1e-4 deg;
    with ``flags``, ``"flags": {name: number of these samples flagged}`` (the estimator's health
    flags: ``acc_rejected``, ``converging``, ``axis_ill_defined``). Both knees: ``knee_flexion_deg``
    (n, 2) (left, right) -> ``knee_flexion_left_deg`` and ``knee_flexion_right_deg`` instead (a flag
    counts a sample when either leg has it).

    A non-finite angle (the estimator could not tell) is sent as null."""
    # what np.round(x, 6) and (x, 4) compute (x * 10^d, rint, / 10^d): the same bits at 2/3 of its call cost
    t, deg = np.rint(np.asarray(t_s, float) * 1e6) / 1e6, np.rint(np.asarray(knee_flexion_deg, float) * 1e4) / 1e4
    msg: dict[str, Any] = {"type": "angle", "t": t, **angle_fields(deg)}
    if flags is not None:
        msg["flags"] = {str(k): int(v) for k, v in flags.items()}
    if _orjson is not None and np.isfinite(deg).all():
        return _orjson.dumps(msg, option=_orjson.OPT_SERIALIZE_NUMPY).decode()
    msg["t"] = t.tolist()
    for key, val in angle_fields(deg).items():
        msg[key] = json_safe(val.tolist())
    return dumps(msg)


BOTH_ANGLE_KEYS = ("knee_flexion_left_deg", "knee_flexion_right_deg")


def angle_fields(deg: np.ndarray) -> dict[str, np.ndarray]:
    """The angle message's angle keys: ``knee_flexion_deg`` of (n,) angles, or both knees' of (n, 2)."""
    if deg.ndim == 2:
        return {BOTH_ANGLE_KEYS[0]: np.ascontiguousarray(deg[:, 0]), BOTH_ANGLE_KEYS[1]: np.ascontiguousarray(deg[:, 1])}
    return {"knee_flexion_deg": deg}


def parse_phase_request(body: Any) -> str:
    if not isinstance(body, dict) or body.get("phase") not in PHASE_REQUESTS:
        got = body.get("phase") if isinstance(body, dict) else body
        raise ProtocolError(f"phase must be one of {', '.join(PHASE_REQUESTS)}; got {show(got)}.",
                            code="bad_phase")
    return body["phase"]


