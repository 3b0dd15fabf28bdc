"""One unit table for every door: a file in g and a live stream in g give the same m/s^2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kneetrack.errors import FormatError
from kneetrack.io.loaders import read_recording, read_sensor_file
from kneetrack.service.live import protocol as P
from kneetrack.units import ACC_UNITS, GYR_UNITS, STANDARD_GRAVITY_M_S2, acc_scale, gyr_scale


def test_one_g_is_standard_gravity():
    assert STANDARD_GRAVITY_M_S2 == 9.80665
    assert acc_scale("g") == ACC_UNITS["g"] == 9.80665
    assert acc_scale(" MG ") == pytest.approx(9.80665e-3, rel=1e-15)
    assert acc_scale("m/s^2") == acc_scale("m/s/s") == 1.0
    assert gyr_scale("deg/s") == gyr_scale("degrees/sec") == GYR_UNITS["dps"] == np.pi / 180
    with pytest.raises(FormatError, match="unknown accelerometer unit 'furlong'"):
        acc_scale("furlong")


def _samples(n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    t = np.arange(n) / 100.0
    acc_g = np.array([0.0, 0.0, 1.0]) + 0.05 * rng.standard_normal((n, 3))
    gyr_dps = 20.0 * rng.standard_normal((n, 3))
    values = np.concatenate([acc_g, gyr_dps, acc_g[::-1], gyr_dps[::-1]], axis=1)
    return t, values


def _write(path, t: np.ndarray, v: np.ndarray) -> None:
    rows = [",".join(repr(float(x)) for x in (ti, *row)) for ti, row in zip(t, v)]
    path.write_text("t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z\n" + "\n".join(rows) + "\n", encoding="utf-8")


def test_an_upload_in_g_and_a_live_stream_in_g_give_identical_si_values(tmp_path):
    t, v = _samples()
    _write(tmp_path / "thigh.csv", t, v[:, 0:6])
    _write(tmp_path / "shank.csv", t, v[:, 6:12])

    hello = P.parse_hello({"type": "hello", "sample_rate_hz": 100, "units": {"acc": "g", "gyr": "deg/s"}})
    live = P.parse_samples_json(json.loads(P.encode_samples_json(0, t, v)), hello)

    thigh = read_sensor_file(tmp_path / "thigh.csv", "generic", acc_unit="g", gyr_unit="deg/s")
    np.testing.assert_array_equal(thigh.acc_m_s2, live.thigh_acc_m_s2)
    np.testing.assert_array_equal(thigh.gyr_rad_s, live.thigh_gyr_rad_s)
    np.testing.assert_array_equal(live.thigh_acc_m_s2, v[:, 0:3] * 9.80665)

    rec, _ = read_recording(thigh=tmp_path / "thigh.csv", shank=tmp_path / "shank.csv", format="generic",
                            acc_unit="g", gyr_unit="deg/s")
    for seg in ("thigh", "shank"):
        np.testing.assert_allclose(rec.acc(seg), getattr(live, f"{seg}_acc_m_s2"), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(rec.gyr(seg), getattr(live, f"{seg}_gyr_rad_s"), rtol=1e-12, atol=1e-12)
