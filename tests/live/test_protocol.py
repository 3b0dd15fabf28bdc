"""Live protocol parsing: JSON and binary sample frames, hello, errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from kneetrack.service.live import protocol as P
from kneetrack.units import STANDARD_GRAVITY_M_S2

HELLO = P.Hello(sample_rate_hz=1000.0)


def _values(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, 12))


def test_json_samples_roundtrip_keeps_channel_order():
    t = np.arange(5) / 1000.0
    v = _values(5)
    batch = P.parse_ingest_text(P.encode_samples_json(3, t, v), HELLO)
    assert batch.seq == 3
    np.testing.assert_array_equal(batch.t_s, t)
    np.testing.assert_array_equal(batch.thigh_acc_m_s2, v[:, 0:3])
    np.testing.assert_array_equal(batch.shank_gyr_rad_s, v[:, 9:12])


def test_binary_frame_matches_json_to_float32_precision():
    t = 100.0 + np.arange(20) / 1000.0
    v = _values(20, 1) * 10
    frame = P.encode_binary_samples(7, t, v)
    assert len(frame) == 16 + 56 * 20
    b = P.parse_binary_samples(frame, HELLO)
    assert b.seq == 7
    np.testing.assert_array_equal(b.t_s, t)  # time stays float64
    np.testing.assert_allclose(b.values, v, rtol=1e-6, atol=1e-6)


def test_units_g_and_deg_s_are_converted_to_si():
    hello = P.parse_hello({"type": "hello", "sample_rate_hz": 100, "units": {"acc": "g", "gyr": "deg/s"}})
    v = np.ones((2, 12))
    b = P.parse_samples_json(json.loads(P.encode_samples_json(0, [0.0, 0.01], v)), hello)
    np.testing.assert_allclose(b.thigh_acc_m_s2, STANDARD_GRAVITY_M_S2)  # 1 g, as the readers convert it
    np.testing.assert_allclose(b.thigh_gyr_rad_s, math.pi / 180)
    np.testing.assert_allclose(v, 1.0)  # caller's array untouched


@pytest.mark.parametrize("msg, code", [
    ({"type": "samples", "seq": 0, "t": [0.0, 0.0]}, "bad_samples"),  # channels missing
    ({"type": "samples", "seq": -1}, "bad_seq"),
    ({"type": "samples", "seq": 1.5}, "bad_seq"),
    ({"type": "nonsense"}, "unknown_type"),
])
def test_bad_messages_raise_with_a_code(msg, code):
    with pytest.raises(P.ProtocolError) as err:
        P.parse_ingest_text(json.dumps(msg), HELLO)
    assert err.value.code == code


def test_time_must_increase_and_values_be_finite():
    v = _values(3)
    with pytest.raises(P.ProtocolError, match="strictly increasing") as err:
        P.parse_ingest_text(P.encode_samples_json(0, [0.0, 0.002, 0.001], v), HELLO)
    assert err.value.code == "bad_time"
    v[1, 4] = np.nan
    with pytest.raises(P.ProtocolError, match="NaN"):
        P.parse_ingest_text(P.encode_samples_json(0, [0.0, 0.001, 0.002], v).replace("NaN", "NaN"), HELLO)


def test_wrong_row_shape_is_reported_with_the_channel_name():
    obj = json.loads(P.encode_samples_json(0, [0.0, 0.001], _values(2)))
    obj["shank_acc"] = [[1, 2], [3, 4]]
    with pytest.raises(P.ProtocolError, match="shank_acc"):
        P.parse_samples_json(obj, HELLO)


def test_samples_before_hello_and_bad_binary():
    frame = P.encode_binary_samples(0, [0.0], _values(1))
    with pytest.raises(P.ProtocolError) as err:
        P.parse_binary_samples(frame, None)
    assert err.value.code == "no_hello"
    with pytest.raises(P.ProtocolError) as err:
        P.parse_binary_samples(b"XXXX" + frame[4:], HELLO)
    assert err.value.code == "bad_binary"
    with pytest.raises(P.ProtocolError) as err:
        P.parse_binary_samples(frame[:-4], HELLO)
    assert err.value.code == "bad_binary"


@pytest.mark.parametrize("hello", [
    {"type": "hello"},
    {"type": "hello", "sample_rate_hz": 0},
    {"type": "hello", "sample_rate_hz": 5},  # below 10 Hz: the stored recording could not be processed
    {"type": "hello", "sample_rate_hz": 1000, "side": "middle"},
    {"type": "hello", "sample_rate_hz": 1000, "units": {"acc": "mg"}},
    {"type": "hello", "sample_rate_hz": 1000, "sample_timing": "midpoint"},
])
def test_bad_hello(hello):
    with pytest.raises(P.ProtocolError):
        P.parse_hello(hello)


def test_hello_sample_timing():
    assert P.parse_hello({"type": "hello", "sample_rate_hz": 100}).sample_timing == "at_time_stamps"
    hello = P.parse_hello(json.loads(P.hello_message(100.0, sample_timing="interval_mean")))
    assert hello.sample_timing == "interval_mean" and hello.to_meta()["sample_timing"] == "interval_mean"
    assert P.parse_hello({"type": "hello", "sample_rate_hz": 100, "sample_timing": "interval"}).sample_timing == \
        "interval_mean"
    with pytest.raises(P.ProtocolError) as err:
        P.parse_hello({"type": "hello", "sample_rate_hz": 100, "sample_timing": 3})
    assert err.value.code == "bad_timing" and "'interval_mean'" in str(err.value)


def test_phase_request_and_json_safety():
    assert P.parse_phase_request({"phase": "aa"}) == "aa"
    with pytest.raises(P.ProtocolError):
        P.parse_phase_request({"phase": "dance"})
    assert P.json_safe({"a": np.float32(1.5), "b": float("nan"), "c": np.arange(2)}) == {"a": 1.5, "b": None, "c": [0, 1]}
    msg = json.loads(P.angle_message(np.array([1.0000004]), np.array([12.345678])))
    assert msg == {"type": "angle", "t": [1.0], "knee_flexion_deg": [12.3457]}
    flagged = json.loads(P.angle_message(np.array([1.0, 1.001]), np.array([1.0, np.nan]),
                                         {"acc_rejected": np.int64(1), "converging": 0}))
    assert flagged["flags"] == {"acc_rejected": 1, "converging": 0} and flagged["knee_flexion_deg"] == [1.0, None]
