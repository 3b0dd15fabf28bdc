"""Two sensors, two clocks: shared clocks, offset estimation, gaps, resampling."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kneetrack.errors import FormatError
from kneetrack.io.loaders import read_recording, read_sensor_file
from kneetrack.io.stream import SensorStream, build_stream
from kneetrack.io.sync import synchronise

DATA = Path(__file__).parent / "data"
SK = DATA / "scikit_kinematics_walking"


@pytest.fixture(scope="module")
def walking_pair() -> tuple[SensorStream, SensorStream]:
    return read_sensor_file(SK / "walking_xsens_upperLeg.txt"), read_sensor_file(SK / "walking_xsens_lowerLeg.txt")


def as_unsynced(s: SensorStream, *, shift_s: float = 0.0, keep: slice | np.ndarray = slice(None),
                clock_scale: float = 1.0, name: str = "x") -> SensorStream:
    """The same samples as a separately recorded sensor: its own clock (shifted/scaled), not shared."""
    t = (s.t_s[keep] - s.t_s[0]) * clock_scale + shift_s
    meta = {"format": "generic", "source": f"/virtual/{name}.csv", "nominal_rate_hz": s.meta["nominal_rate_hz"],
            "clock": {"kind": "file_time", "shared": False}}
    return build_stream(t, s.acc_m_s2[keep], s.gyr_rad_s[keep], meta)


def test_shared_clock_pair_keeps_samples_exactly(walking_pair) -> None:
    thigh, shank = walking_pair
    pair = synchronise(thigh, shank)
    assert pair.report["sync"]["method"] == "device_clock"
    np.testing.assert_allclose(pair.thigh_gyr_rad_s, thigh.gyr_rad_s, atol=1e-9)
    np.testing.assert_allclose(pair.shank_acc_m_s2, shank.acc_m_s2, atol=1e-9)
    assert pair.t_s[0] == 0.0
    # the hinge-constraint check finds (almost) no residual lag on truly synchronous data
    assert abs(pair.report["sync"]["check_residual_lag_s"]) < 0.03


@pytest.mark.parametrize("shift_s", [-4.37, 0.8, 12.05])
def test_offset_estimated_when_clocks_are_not_shared(walking_pair, shift_s: float) -> None:
    thigh, shank = walking_pair
    # the shank recording starts 1.5 s later, on a clock that reads shift_s more than the thigh clock
    t_thigh = as_unsynced(thigh, name="thigh")
    start = 180  # 1.5 s at 120 Hz
    t_shank = as_unsynced(shank, shift_s=shift_s, keep=slice(start, None), name="shank")
    pair = synchronise(t_thigh, t_shank)
    rep = pair.report["sync"]
    assert rep["method"].startswith("xcorr")
    # truth: shank device time + offset = thigh time  => offset = -shift_s
    assert rep["offset_s"] == pytest.approx(-shift_s, abs=0.04)
    # and the samples line up again: same as the shared-clock result on the overlap
    ref = synchronise(thigh, shank)
    n = len(pair.t_s)
    i0 = int(round(pair.report["t0_device_s"] * 120))  # thigh-relative start index
    err = np.abs(pair.shank_gyr_rad_s - ref.shank_gyr_rad_s[i0 : i0 + n]).mean()
    assert err < 0.2 * np.abs(ref.shank_gyr_rad_s).mean()  # a wrong alignment gives ~100 %


def test_clock_drift_is_estimated_and_corrected(walking_pair) -> None:
    thigh, shank = walking_pair
    # the walk three times back to back = 88 s (drift needs > 60 s); the shank clock runs 500 ppm fast.
    # The repetition makes shifts by a whole walk look alike, so the search is bounded (max_offset_s).
    def tiled(s, name, scale=1.0, shift=0.0):
        t = np.arange(3 * len(s)) / 120.0
        meta = {"format": "generic", "source": f"/virtual/{name}.csv", "nominal_rate_hz": 120.0,
                "clock": {"kind": "file_time", "shared": False}}
        return build_stream(t * scale + shift, np.tile(s.acc_m_s2, (3, 1)), np.tile(s.gyr_rad_s, (3, 1)), meta)
    pair = synchronise(tiled(thigh, "thigh"), tiled(shank, "shank", scale=1 + 500e-6, shift=2.0), max_offset_s=10)
    drift = pair.report["sync"]["drift"]
    assert drift is not None and drift["applied"]
    # shank clock fast by 500 ppm => the correction applied to shank time is about -500 ppm
    assert drift["drift_ppm"] == pytest.approx(-500, abs=100)


def test_no_motion_falls_back_to_aligned_starts_with_warning() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(0, 20, 0.01)
    acc = np.tile([0, 0, 9.81], (len(t), 1)) + 0.01 * rng.standard_normal((len(t), 3))
    gyr = 0.005 * rng.standard_normal((len(t), 3))
    mk = lambda name, sh: build_stream(t + sh, acc, gyr, {"format": "generic", "source": name,
                                                          "clock": {"kind": "file_time", "shared": False}})
    pair = synchronise(mk("a", 0.0), mk("b", 100.0))
    assert pair.report["sync"]["method"] == "aligned_starts"
    assert any("too little motion" in w for w in pair.report["warnings"])


def test_short_gap_interpolated_long_gap_refused_or_longest_kept(walking_pair) -> None:
    thigh, shank = walking_pair
    keep = np.ones(len(shank), dtype=bool)
    keep[1000:1005] = False  # 5 samples = 50 ms: interpolated
    pair = synchronise(thigh, _drop(shank, keep))
    assert pair.report["gaps"]["interpolated"]["shank"][0]["duration_s"] == pytest.approx(6 / 120)
    keep[2000:2240] = False  # 2 s: too long
    with pytest.raises(FormatError, match=r"gap of 2\.00\d s .*--on-long-gap longest"):
        synchronise(thigh, _drop(shank, keep))
    pair = synchronise(thigh, _drop(shank, keep), on_long_gap="longest")
    assert pair.report["gaps"]["action"].startswith("kept the longest stretch")
    assert len(pair.t_s) == pytest.approx(2000, abs=3)  # samples 0..2000 are the longest gap-free stretch


def _drop(s: SensorStream, keep: np.ndarray) -> SensorStream:
    return SensorStream(s.t_s[keep], s.acc_m_s2[keep], s.gyr_rad_s[keep], dict(s.meta))


def test_resampling_to_a_lower_rate_uses_anti_alias_and_reports_it(walking_pair) -> None:
    thigh, shank = walking_pair
    pair = synchronise(thigh, shank, rate_hz=50)
    res = pair.report["resampling"]
    assert res["rate_hz"] == 50 and set(res["anti_alias_lowpass"]) == {"thigh", "shank"}
    np.testing.assert_allclose(np.diff(pair.t_s), 0.02, atol=1e-9)
    assert len(pair.t_s) == int((thigh.t_s[-1] - thigh.t_s[0]) * 50) + 1


def test_different_rates_resampled_to_the_higher(walking_pair) -> None:
    thigh, shank = walking_pair
    half = as_unsynced(shank, keep=slice(None, None, 2), name="shank60")
    object.__setattr__(half, "meta", {**half.meta, "nominal_rate_hz": 60.0})
    pair = synchronise(as_unsynced(thigh, name="t"), half, mode="start")
    assert pair.report["resampling"]["rate_hz"] == 120.0


def test_real_dot_pair_aligned_by_sample_time_fine(shared_data) -> None:
    d = shared_data / "unlabelled" / "imt-knee_tracking1"
    rec, report = read_recording(thigh=d / "femur.csv", shank=d / "tibia.csv")
    # README: the femur file has one extra first sample; both end at the same SampleTimeFine
    assert len(rec) == 3262 and report["sync"]["method"] == "device_clock"
    # femur lines 13-16 (its first four samples; line 14, STF 1020252590, is the first one kept). DOT values are
    # interval means, moved to their time stamps (kneetrack.io.timing): (-m13 + 7 m14 + 7 m15 - m16) / 12 of
    # Acc 0.642831 / 0.639424 / 0.651976 / 0.656657 (x), 0.249669 / 0.271287 / 0.274608 / 0.287822 (y),
    # 9.823106 / 9.834217 / 9.819379 / 9.788030 (z)
    np.testing.assert_allclose(rec.thigh_acc_m_s2[0], [0.645026, 0.2736478, 9.8303363], atol=1e-6)
    assert report["trimmed_s"]["thigh_start"] == pytest.approx(1 / 60, abs=1e-4)
    assert report["inputs"]["thigh"]["units"]["gyr"] == "deg/s"
    assert np.percentile(np.abs(rec.shank_gyr_rad_s), 99.9) < 10


def test_real_gaittoolbox_pair_shared_counter(shared_data) -> None:
    d = shared_data / "real" / "gaittoolbox-S02-walk"
    rec, report = read_recording(thigh=d / "S02-Trial-Walk-1-000_00B40C3C.txt",
                                 shank=d / "S02-Trial-Walk-1-000_00B40C47.txt")
    assert len(rec) == 2503 and rec.t_s[-1] == pytest.approx(25.02)
    assert abs(report["sync"]["check_residual_lag_s"]) < 0.05


def _simulated_unsynced_pair(motion: str) -> tuple[SensorStream, SensorStream]:
    """A simulated trial at 100 Hz as two files: the shank's clock 3.21 s ahead, its file 0.5 s later."""
    from kneetrack.simulate import random_athlete, simulate_trial

    rec = simulate_trial(motion, 30.0, 100.0, random_athlete(102, side="left"), 102).recording

    def stream(seg: str, shift_s: float, late: int) -> SensorStream:
        meta = {"format": "generic", "source": f"/virtual/{seg}.csv", "nominal_rate_hz": 100.0,
                "clock": {"kind": "file_time", "shared": False}}
        return build_stream(rec.t_s[late:] + shift_s, rec.acc(seg)[late:], rec.gyr(seg)[late:], meta)

    return stream("thigh", 0.0, 0), stream("shank", 3.21, 50)


@pytest.mark.parametrize("motion", ["walking", "running"])
def test_gait_offset_found_by_the_hinge_scan_where_the_correlation_is_off(motion: str) -> None:
    """Simulated gait: the rate correlation peaks where the shank's swing lines up with the thigh's
    (> 0.2 s off); the hinge-residual scan finds the simultaneous samples."""
    from kneetrack.io.sync import estimate_offset

    thigh, shank = _simulated_unsynced_pair(motion)
    base = float(thigh.t_s[0] - shank.t_s[0])
    coarse = base + estimate_offset(thigh.t_s, thigh.gyr_rad_s, shank.t_s + base, shank.gyr_rad_s)["offset_s"]
    assert abs(coarse + 3.21) > 0.2
    rep = synchronise(thigh, shank).report["sync"]
    assert rep["method"] == "xcorr+hinge_scan" and rep["hinge_contrast"] >= 4.0
    assert rep["offset_s"] == pytest.approx(-3.21, abs=0.01)


@pytest.mark.parametrize("motion", ["squats", "jumps"])
def test_one_waveform_keeps_the_correlation_offset(motion: str) -> None:
    """Squats and jumps: thigh and shank rates correlate at r >= 0.95 and the correlation's peak is the
    offset (within 10 ms); no refinement moves it."""
    rep = synchronise(*_simulated_unsynced_pair(motion)).report["sync"]
    assert rep["method"] == "xcorr" and rep["coarse_r"] >= 0.95
    assert rep["offset_s"] == pytest.approx(-3.21, abs=0.01)
