"""The binary frame decoded straight into the raw store's row layout (issue 24: one copy per
packet) gives the numbers of the plain decode, kept here as the reference, in every unit; the angle
message rounds as np.round."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.service.live import protocol as P
from kneetrack.units import acc_scale, gyr_scale


def _reference(frame: bytes, acc_unit: str, gyr_unit: str) -> tuple[np.ndarray, np.ndarray]:
    """The replaced decode: t as float64, values float32 -> float64, scaled per channel."""
    n = int.from_bytes(frame[12:16], "little")
    t = np.frombuffer(frame, "<f8", n, 16).astype(np.float64)
    v = np.frombuffer(frame, "<f4", 12 * n, 16 + 8 * n).astype(np.float64).reshape(n, 12)
    a, g = acc_scale(acc_unit), gyr_scale(gyr_unit)
    return t, v * np.array([a] * 3 + [g] * 3 + [a] * 3 + [g] * 3)


@pytest.mark.parametrize("acc_unit, gyr_unit", [("m/s^2", "rad/s"), ("g", "deg/s")])
@pytest.mark.parametrize("n", [1, 20, 1000])
def test_binary_rows_equal_the_plain_decode(acc_unit, gyr_unit, n):
    rng = np.random.default_rng(n)
    t = 5.0 + np.cumsum(rng.uniform(0.0005, 0.0015, n))
    frame = P.encode_binary_samples(11, t, rng.normal(scale=20.0, size=(n, 12)))
    hello = P.parse_hello({"type": "hello", "sample_rate_hz": 1000, "units": {"acc": acc_unit, "gyr": gyr_unit}})
    b = P.parse_binary_samples(frame, hello)
    t_ref, v_ref = _reference(frame, acc_unit, gyr_unit)
    assert b.seq == 11 and len(b) == n
    np.testing.assert_array_equal(b.t_s, t_ref)
    np.testing.assert_array_equal(b.values, v_ref)
    np.testing.assert_array_equal(b.rows, np.column_stack([t_ref, v_ref]))
    assert b.rows.shape == (n, 13) and b.rows.flags.c_contiguous and b.rows is b.rows
    np.testing.assert_array_equal(b.shank_gyr_rad_s, v_ref[:, 9:12])


@pytest.mark.parametrize("t", [[0.0, 0.001, 0.001], [0.0, 0.002, 0.001]])
def test_time_that_does_not_increase_is_still_refused(t):
    frame = P.encode_binary_samples(0, np.array(t), np.zeros((len(t), 12)))
    with pytest.raises(P.ProtocolError) as err:
        P.parse_binary_samples(frame, P.Hello(sample_rate_hz=1000.0))
    assert err.value.code == "bad_time" and "strictly increasing" in str(err.value)


def test_angle_message_rounds_as_np_round():
    """angle_message rounds t to 1 us and the angle to 1e-4 deg without np.round's wrapper: the
    same numbers, ties and non-finite angles included."""
    import json

    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0.0, 1e6, 400))
    deg = np.concatenate([rng.normal(scale=60.0, size=390), [0.00005, -0.00015, 0.00025, 12.34565, -0.0, 1e-9,
                                                               179.99995, -179.99995, 0.5, 2.5]])
    msg = json.loads(P.angle_message(t, deg, {"converging": 3}))
    assert msg["t"] == np.round(t, 6).tolist()
    assert msg["knee_flexion_deg"] == np.round(deg, 4).tolist() and msg["flags"] == {"converging": 3}
    deg[7] = np.nan
    msg = json.loads(P.angle_message(t[:10], deg[:10]))
    assert msg["knee_flexion_deg"][7] is None
    assert [x for i, x in enumerate(msg["knee_flexion_deg"]) if i != 7] == np.round(np.delete(deg[:10], 7), 4).tolist()
