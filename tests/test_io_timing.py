"""Sample timing (kneetrack.io.timing): interval means are moved to their time stamps, exactly for a
linearly changing signal; Xsens exports are interval means, as the devices' own orientation says."""

import io
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from kneetrack.io.loaders import read_recording, read_sensor_file
from kneetrack.io.stream import SensorStream
from kneetrack.io.timing import (
    AT_TIME_STAMPS,
    INTERVAL_MEAN,
    IntervalMeanMover,
    at_sample_times,
    interval_means_to_time_stamps,
)

DATA = Path(__file__).parent / "data"


def _interval_means(t, f, F):
    """Means of f over (t[k-1], t[k]] from its antiderivative F (the first interval: the second's length)."""
    t_prev = np.concatenate([[t[0] - (t[1] - t[0])], t[:-1]])
    return ((F(t) - F(t_prev)) / (t - t_prev))[:, None] * np.ones(3)


def test_a_linear_signal_comes_out_at_its_time_stamps_even_at_uneven_intervals():
    rng = np.random.default_rng(0)
    t = np.cumsum(0.01 * (1 + 0.2 * rng.uniform(-1, 1, 200)))
    means = _interval_means(t, None, lambda s: 2.0 * s + 1.5 * s**2)  # f = 2 + 3 t
    out = interval_means_to_time_stamps(t, means)
    np.testing.assert_allclose(out[1:-1, 0], 2.0 + 3.0 * t[1:-1], rtol=0, atol=1e-9)
    assert out[-1, 0] == means[-1, 0]  # no interval after the last sample: kept


def test_no_interpolation_across_a_gap():
    t = np.concatenate([np.arange(50), np.arange(60, 100)]) * 0.01
    x = np.arange(len(t), dtype=float)[:, None] * np.ones(3)
    out = interval_means_to_time_stamps(t, x)
    assert out[49, 0] == x[49, 0]  # the sample before the gap
    assert out[50, 0] == pytest.approx(50.5)  # after it: its own interval counted as an ordinary one
    assert out[10, 0] == pytest.approx(10.5)


def test_a_sine_sampled_as_interval_means_lands_within_the_differences_error():
    fs, f = 100.0, 3.0
    t = np.arange(300) / fs
    w = 2 * np.pi * f
    means = _interval_means(t, None, lambda s: -np.cos(w * s) / w)
    out = interval_means_to_time_stamps(t, means)[:, 0]
    truth = np.sin(w * t)
    assert np.max(np.abs(means[:-1, 0] - truth[:-1])) > 0.09  # half a sample away as they are
    # five-point difference inside, fourth order: (w dt)^4 / 30 = 4.2e-5 (measured 4.19e-5)
    assert np.max(np.abs(out[1:-2] - truth[1:-2])) < 5e-5
    # three-point at the first and second-to-last samples, second order: (w dt)^2 / 6 = 5.9e-3
    assert np.max(np.abs(out[[0, -2]] - truth[[0, -2]])) < 6e-3


def test_streams_at_their_time_stamps_are_left_alone_and_interval_means_are_moved():
    t = np.arange(10) * 0.01
    acc = np.tile([0.0, 0.0, 9.81], (10, 1))
    gyr = np.arange(30, dtype=float).reshape(10, 3)
    plain = SensorStream(t, acc, gyr, {"source": "x"})
    assert at_sample_times(plain) is plain
    moved = at_sample_times(SensorStream(t, acc, gyr, {"source": "x", "sample_timing": INTERVAL_MEAN}))
    assert moved.meta["sample_timing"] == AT_TIME_STAMPS
    assert "strapdown" in moved.meta["cleaning"][-1]
    np.testing.assert_allclose(moved.gyr_rad_s[:-1], 0.5 * (gyr[:-1] + gyr[1:]))  # linear: all differences agree
    assert not moved.gyr_rad_s.flags.writeable


def _increment_residuals(rot: Rotation, gyr: np.ndarray, moving: np.ndarray) -> tuple[float, float]:
    """RMS misfit of the device's own orientation increments (k-1 -> k, sensor frame) against the
    rate as the interval's mean (sample k) and as rates at the time stamps (trapezoid of k-1, k)."""
    inc = (rot[:-1].inv() * rot[1:]).as_rotvec()[moving[1:]]
    out = []
    for cand in (gyr[1:], 0.5 * (gyr[1:] + gyr[:-1])):
        c = cand[moving[1:]]
        dt = float((inc * c).sum() / (c * c).sum())
        out.append(float(np.sqrt(((inc - dt * c) ** 2).sum(1).mean())))
    return out[0], out[1]


def test_a_dot_exports_interval_means_as_its_own_orientation_shows():
    """The Movella DOT file's Euler angles come from the device's strapdown integration of the same
    interval means its Gyr column holds."""
    path = DATA / "xsens_dot_csv" / "yao_D4CA6EF177E4_20210830_170505.csv"
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("PacketCounter"))
    table = pd.read_csv(io.StringIO("\n".join(lines[start:]))).iloc[1:]  # row 0: the all-zero start-up sample
    rot = Rotation.from_euler("ZYX", table[["Euler_Z", "Euler_Y", "Euler_X"]].to_numpy(), degrees=True)
    gyr = np.radians(table[["Gyr_X", "Gyr_Y", "Gyr_Z"]].to_numpy())
    as_means, as_samples = _increment_residuals(rot, gyr, np.linalg.norm(gyr, axis=1) > 1.0)
    assert as_means * 3 < as_samples
    assert read_sensor_file(path).meta["sample_timing"] == INTERVAL_MEAN


def test_the_mtw_walk_exports_interval_means_as_its_own_orientation_shows(shared_data):
    paths = sorted((shared_data / "real" / "gaittoolbox-S02-walk").glob("S02-Trial-Walk-1-000_*.txt"))
    assert len(paths) == 6
    for path in paths:
        lines = path.read_text().splitlines()
        start = next(i for i, line in enumerate(lines) if line.startswith("PacketCounter"))
        table = pd.read_csv(io.StringIO("\n".join(lines[start:])))
        rot = Rotation.from_quat(table[["Quat_q1", "Quat_q2", "Quat_q3", "Quat_q0"]].to_numpy())
        gyr = table[["Gyr_X", "Gyr_Y", "Gyr_Z"]].to_numpy()
        as_means, as_samples = _increment_residuals(rot, gyr, np.linalg.norm(gyr, axis=1) > 1.0)
        assert as_means * 5 < as_samples, path.name


def test_an_mt_manager_pair_is_read_at_its_time_stamps():
    thigh, shank = (DATA / "xsens_mtmanager_txt" / f"MT_012005D6_031-000_{i}.txt" for i in ("00B421AF", "00B4227B"))
    raw = read_sensor_file(thigh)
    assert raw.meta["sample_timing"] == INTERVAL_MEAN
    rec, report = read_recording(thigh=thigh, shank=shank, check_names=False)
    assert report["inputs"]["thigh"]["sample_timing"] == AT_TIME_STAMPS
    assert len(rec) == len(raw)  # one shared device clock at the same rate: no resampling here
    np.testing.assert_allclose(rec.thigh_acc_m_s2, interval_means_to_time_stamps(raw.t_s, raw.acc_m_s2), rtol=0, atol=1e-9)
    g = raw.gyr_rad_s  # regular 10 ms intervals, no gap: the five-point difference everywhere but at the ends
    np.testing.assert_allclose(rec.thigh_gyr_rad_s[1:-2], (7 * (g[1:-2] + g[2:-1]) - g[:-3] - g[3:]) / 12, rtol=0, atol=1e-9)


def test_a_legacy_mt_export_holds_samples_and_is_left_as_it_is():
    """The scikit-kinematics walk (MTx firmware 2.5, an XKF "scenario"): calibrated samples."""
    path = DATA / "scikit_kinematics_walking" / "walking_xsens_upperLeg.txt"
    stream = read_sensor_file(path)
    assert stream.meta["sample_timing"] == AT_TIME_STAMPS
    assert at_sample_times(stream) is stream


def test_the_user_can_declare_the_timing_for_any_format(tmp_path):
    thigh, shank = (DATA / "xsens_mtmanager_txt" / f"MT_012005D6_031-000_{i}.txt" for i in ("00B421AF", "00B4227B"))
    raw = read_sensor_file(thigh)
    rec, report = read_recording(thigh=thigh, shank=shank, check_names=False, columns="timing=samples")
    np.testing.assert_allclose(rec.thigh_gyr_rad_s, raw.gyr_rad_s, rtol=0, atol=1e-9)  # taken as samples: as they are
    assert "declared by the user" in report["inputs"]["thigh"]["cleaning"][-1]

    t = np.arange(400) / 100.0
    table = pd.DataFrame({"time": t, **{f"{s}_acc_{a}": v for s in ("thigh", "shank") for a, v in zip("xyz", (0, 0, 9.81))},
                          **{f"{s}_gyr_{a}": np.sin(t + k) for s in ("thigh", "shank") for k, a in enumerate("xyz")}})
    path = tmp_path / "both.csv"
    table.to_csv(path, index=False)
    mapping = "t=time," + ",".join(f"{s}_{q}_{a}={s}_{q}_{a}" for s in ("thigh", "shank") for q in ("acc", "gyr") for a in "xyz")
    plain, _ = read_recording(path, format="generic", columns=mapping)
    moved, _ = read_recording(path, format="generic", columns=mapping + ",timing=interval")
    np.testing.assert_allclose(plain.shank_gyr_rad_s, table[["shank_gyr_x", "shank_gyr_y", "shank_gyr_z"]], atol=1e-12)
    np.testing.assert_allclose(moved.shank_gyr_rad_s, interval_means_to_time_stamps(plain.t_s, plain.shank_gyr_rad_s),
                               atol=1e-12)
    assert np.abs(moved.shank_gyr_rad_s - plain.shank_gyr_rad_s).max() > 1e-3


def test_an_unknown_declared_timing_says_what_is_allowed():
    from kneetrack.errors import InputError
    from kneetrack.io.timing import declared_timing

    with pytest.raises(InputError, match="'interval'.*'samples'"):
        declared_timing("midpoint")


def test_an_xsens_like_sensor_keeps_time_when_read_as_interval_means(tmp_path):
    """End to end: a 1000 Hz simulation exported as 100 Hz interval means (as an Xsens device would) and read
    with timing=interval gives the angle at its time stamps; read as samples it trails by half a sample."""
    from kneetrack.calibration import calibrate
    from kneetrack.evaluation import compare
    from kneetrack.io.native_csv import write_native_csv
    from kneetrack.pipeline import process
    from kneetrack.simulate import as_interval_means, random_athlete, simulate_session

    ath = random_athlete(5, side="right")
    ses = simulate_session(ath, seed=5, durations={"running": 12.0}, sampling_rate_hz=1000.0)
    cal = calibrate(ses["still"].recording, ses["aa"].recording, side="right")
    coarse = as_interval_means(ses["running"].recording, 10)
    path = tmp_path / "xsens_like.csv"
    write_native_csv(coarse, path)
    lags_ms = {}
    for timing in ("interval", "samples"):
        rec, _ = read_recording(path, columns=f"timing={timing}")
        res = process(rec, calibration=cal)
        t_s = res.t_s - rec.t_s[0] + coarse.t_s[0]  # the reader starts the recording at t = 0
        m = compare(t_s, res.knee_flexion_deg, ses["running"].t_s, ses["running"].knee_flexion_deg)
        lags_ms[timing] = 1000 * m["time_offset_s"]
    assert abs(lags_ms["interval"]) < 1.0, lags_ms  # measured -0.07 ms
    assert 3.0 < lags_ms["samples"] < 6.0, lags_ms  # measured +4.05 ms


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_a_stream_moved_packet_by_packet_equals_the_whole_stream_moved(data):
    """The live mover (IntervalMeanMover) gives every sample the value the whole stream gets, for any
    packet split, with irregular intervals and gaps; each sample once, two held back until finish."""
    n = data.draw(st.integers(1, 80))
    factors = data.draw(st.lists(st.sampled_from([1.0, 1.0, 1.0, 1.004, 0.97, 1.3, 2.0, 5.0]), min_size=n, max_size=n))
    t = 3.0 + np.cumsum(0.01 * np.array(factors))
    x = np.random.default_rng(data.draw(st.integers(0, 1000))).normal(size=(n, 4))
    whole = interval_means_to_time_stamps(t, x, 0.01)
    mover = IntervalMeanMover(0.01)
    got_t, got_x, i = [], [], 0
    while i < n:
        k = data.draw(st.integers(1, 7))
        t_out, x_out = mover.push(t[i:i + k], x[i:i + k])
        assert mover.n_out == sum(len(a) for a in got_t) + len(t_out) >= min(n, i + k) - IntervalMeanMover.HOLD
        got_t.append(t_out)
        got_x.append(x_out)
        i += k
    t_out, x_out = mover.finish()
    got_t.append(t_out)
    got_x.append(x_out)
    np.testing.assert_array_equal(np.concatenate(got_t), t)
    np.testing.assert_array_equal(np.concatenate(got_x), whole)
