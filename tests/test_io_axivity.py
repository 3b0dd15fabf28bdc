"""Axivity AX6 .cwa files: the real GGIRread test files (values checked against GGIRread's
published numbers and against physics), damaged copies, and simulated sensors written as .cwa
by a writer built here from the format's specification (cwa.h), then processed by the CLI."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.signal import butter, filtfilt

from cwa_writer import write_cwa
from kneetrack.cli import main
from kneetrack.errors import FormatError, KneetrackError
from kneetrack.io.loaders import detect_format, read_recording, read_sensor_file
from kneetrack.pipeline import process
from kneetrack.simulate import random_athlete, simulate_trial

DATA = Path(__file__).parent / "data" / "axivity_cwa"
AX6 = DATA / "ax6_testfile.cwa"
AX3 = DATA / "ax3_testfile.cwa"


# ----------------------------------------------------------------- the real AX6 file
def test_ax6_is_detected_from_content_and_reads(tmp_path: Path) -> None:
    anonymous_copy = tmp_path / "upload_0001"
    shutil.copyfile(AX6, anonymous_copy)
    assert detect_format(anonymous_copy) == "axivity"
    s = read_sensor_file(AX6)
    assert s.meta["device"] == "AX6" and s.meta["nominal_rate_hz"] == 100.0
    assert len(s) == 11320 and s.meta["blocks"] == 283  # 283 blocks of 40 samples (formats README)
    assert np.all(np.diff(s.t_s) > 0) and not s.meta["gaps"]
    assert 99.0 < 1.0 / np.median(np.diff(s.t_s)) < 100.0  # the device's clock runs a little slow
    assert 9.7 < np.median(np.linalg.norm(s.acc_m_s2, axis=1)) < 10.0


def test_ax6_gyro_matches_ggirread() -> None:
    """GGIRread's test: readAxivity(ax6, start=0, end=1000) resampled to 100 Hz, 11428 rows,
    floor(sum(abs(gyro))) = 960046 deg/s. The same resampling of ours agrees to 0.1 %; a wrong gyro
    range (2000 instead of the file's 1000 deg/s) would double it, accel columns would give ~17000."""
    s = read_sensor_file(AX6)
    grid = s.t_s[0] + np.arange(11428) * 0.01
    gyr_dps = np.degrees(np.column_stack([np.interp(grid, s.t_s, s.gyr_rad_s[:, k]) for k in range(3)]))
    assert np.abs(gyr_dps).sum() == pytest.approx(960046, rel=1e-3)


def test_ax6_samples_and_times_match_ggirread_start_at_block_1() -> None:
    """GGIRread's test: readAxivity(ax6, start=1, end=4) resamples at 100 Hz from the start of data
    block 1: data[1,2] (gyro x) = 0.2670288, data[4,3] (gyro y) = -0.5026558 deg/s, data[30,5]
    (acc x) = -0.009452909 g. Interpolating ours on that grid gives them: the block times, the gyro
    range (1000 deg/s in this file) and the channel order (gyro, then accel) are GGIRread's."""
    s = read_sensor_file(AX6)
    grid = s.t_s[40] + np.arange(121) * 0.01  # 40 samples a block
    gyr_dps = np.degrees(s.gyr_rad_s)
    assert np.interp(grid[0], s.t_s, gyr_dps[:, 0]) == pytest.approx(0.2670288, abs=1e-6)
    assert np.interp(grid[3], s.t_s, gyr_dps[:, 1]) == pytest.approx(-0.5026558, abs=2e-5)
    assert np.interp(grid[29], s.t_s, s.acc_m_s2[:, 0] / 9.80665) == pytest.approx(-0.009452909, abs=5e-5)


def test_ax6_gyro_turns_gravity_as_the_accelerometer_sees_it() -> None:
    """Known answer: gravity seen by a turning sensor changes as dg/dt = -w x g. In the slow turns of
    the file's last 55 s the gyro predicts the accelerometer's gravity direction (axes, signs, range)."""
    s = read_sensor_file(AX6)
    b, a = butter(2, 2.0 / 50.0)
    acc = filtfilt(b, a, s.acc_m_s2, axis=0)
    w = filtfilt(b, a, s.gyr_rad_s, axis=0)
    g = acc / np.linalg.norm(acc, axis=1)[:, None]
    late = s.t_s - s.t_s[0] > 60.0
    measured = np.gradient(g, s.t_s, axis=0)[late].ravel()
    predicted = -np.cross(w, g)[late].ravel()
    assert np.corrcoef(measured, predicted)[0, 1] > 0.98
    assert np.dot(predicted, measured) / np.dot(predicted, predicted) == pytest.approx(1.0, abs=0.05)


def test_ax3_is_refused_with_what_to_record_instead() -> None:
    assert detect_format(AX3) == "axivity"
    with pytest.raises(FormatError, match="accelerometer only.*AX6"):
        read_sensor_file(AX3)


# ----------------------------------------------------------------- damaged files
def test_truncated_and_damaged_blocks_are_dropped_and_reported(tmp_path: Path) -> None:
    data = bytearray(AX6.read_bytes())
    cut = tmp_path / "cut.cwa"
    cut.write_bytes(bytes(data[:1024 + 512 * 100 + 200]))
    s = read_sensor_file(cut)
    assert len(s) == 100 * 40
    assert any("truncated" in note for note in s.meta["cleaning"])
    data[1024 + 512 * 50 + 100] ^= 0xFF  # one sample's byte: the block's checksum fails
    bad = tmp_path / "bad.cwa"
    bad.write_bytes(bytes(data))
    s = read_sensor_file(bad)
    assert len(s) == 11320 - 40
    assert any("1 of 283 data block(s) damaged" in note for note in s.meta["cleaning"])
    assert any("breaks 1 time" in note for note in s.meta["cleaning"])
    assert len(s.meta["gaps"]) == 1 and s.meta["gaps"][0]["duration_s"] == pytest.approx(0.41, abs=0.02)


@pytest.mark.parametrize("size, message", [(600, "header block is cut short"), (1024, "no data blocks"),
                                            (1024 + 511, "no data blocks")])
def test_a_file_cut_inside_its_header_or_first_block_says_so(tmp_path: Path, size: int, message: str) -> None:
    p = tmp_path / "short.cwa"
    p.write_bytes(AX6.read_bytes()[:size])
    assert detect_format(p) == "axivity"
    with pytest.raises(FormatError, match=message):
        read_sensor_file(p)


def test_units_cannot_be_overridden() -> None:
    with pytest.raises(FormatError, match="states its own units"):
        read_sensor_file(AX6, acc_unit="g")


# ----------------------------------------------------------------- simulated AX6 pair through the CLI
def test_writer_round_trip_is_exact_to_the_quantisation(tmp_path: Path) -> None:
    trial = simulate_trial("walking", 12.0, 100.0, random_athlete(5), seed=5)
    rec = trial.recording
    p = tmp_path / "thigh.cwa"
    write_cwa(p, 1.7e9 + 0.123, 100.0, rec.acc("thigh"), rec.gyr("thigh"))
    s = read_sensor_file(p)
    n = len(s)
    assert n == (len(rec.t_s) // 40) * 40
    assert np.allclose(s.t_s - s.t_s[0], rec.t_s[:n] - rec.t_s[0], atol=1e-4)
    assert s.t_s[0] == pytest.approx(1.7e9 + 0.123, abs=1e-4)
    assert np.abs(s.acc_m_s2 - rec.acc("thigh")[:n]).max() < 9.81 / 2048
    assert np.abs(s.gyr_rad_s - rec.gyr("thigh")[:n]).max() < np.radians(2000 / 32768)


@pytest.mark.parametrize("side", ["left", "right"])
def test_two_ax6_files_with_unsynchronised_clocks_process_through_the_cli(tmp_path: Path, side: str) -> None:
    """Thigh and shank recorded on two AX6 with their own RTCs (the shank's clock 2.37 s ahead, and
    the shank file starting 0.5 s later): the pair is aligned by the motion (the hinge scan; a
    correlation alone was 0.3 s off here), calibrated from it, and the angle is as good as that of
    the simulated recording itself (offset-aligned RMSE, the 100 Hz simulator: 1.43 deg)."""
    trial = simulate_trial("jogging", 40.0, 100.0, random_athlete(11, side=side), seed=11)
    rec = trial.recording
    late = 50  # samples the shank file starts after the thigh file
    write_cwa(tmp_path / "thigh.cwa", 1.7e9, 100.0, rec.acc("thigh"), rec.gyr("thigh"))
    write_cwa(tmp_path / "shank.cwa", 1.7e9 + 2.37 + late / 100.0, 100.0, rec.acc("shank")[late:],
              rec.gyr("shank")[late:], session_id=8)
    paired, report = read_recording(thigh=str(tmp_path / "thigh.cwa"), shank=str(tmp_path / "shank.cwa"), side=side)
    assert report["sync"]["method"] == "xcorr+hinge_scan"
    assert report["sync"]["offset_s"] == pytest.approx(-2.37, abs=0.01)
    out = tmp_path / "angles.csv"
    assert main(["process", "--thigh", str(tmp_path / "thigh.cwa"), "--shank", str(tmp_path / "shank.cwa"),
                 "--side", side, "-o", str(out)]) == 0
    est = pd.read_csv(out)
    t_est = est["t"].to_numpy() - est["t"].to_numpy()[0]
    t_truth = rec.t_s - rec.t_s[0]

    def rmse(shift_s: float) -> float:  # the output's time base starts where both sensors record
        err = est["knee_flexion_deg"].to_numpy() - np.interp(t_est + shift_s, t_truth, trial.knee_flexion_deg)
        return float(np.sqrt(np.mean((err - err.mean()) ** 2)))

    best = min(np.arange(0.0, 3.0, 0.01), key=rmse)
    assert best == pytest.approx(late / 100.0, abs=0.02)
    native = process(rec).knee_flexion_deg - trial.knee_flexion_deg
    assert rmse(best) < float(np.sqrt(np.mean((native - native.mean()) ** 2))) + 0.3


# ----------------------------------------------------------------- fuzz: damaged .cwa never crashes or invents
_REAL = AX6.read_bytes()[:1024 + 512 * 30]  # header + 30 blocks (1200 samples)
_ORIGINAL_ROWS: set = set()


@pytest.fixture(scope="module")
def original_rows() -> set:
    if not _ORIGINAL_ROWS:
        p = Path(__file__).parent / "data" / "axivity_cwa" / "ax6_testfile.cwa"
        s = read_sensor_file(p)
        _ORIGINAL_ROWS.update(map(tuple, np.round(np.c_[s.acc_m_s2, s.gyr_rad_s], 9)))
    return _ORIGINAL_ROWS


@given(ops=st.lists(st.tuples(st.sampled_from(["flip", "cut", "drop_block", "dup_block", "swap_blocks"]),
                              st.integers(0, len(_REAL) - 1), st.integers(1, 255)), min_size=1, max_size=4))
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
def test_damaged_cwa_fails_cleanly_or_reads_true_samples(ops, original_rows, tmp_path: Path) -> None:
    data = bytearray(_REAL)
    for op, pos, val in ops:
        n_blocks = (len(data) - 1024) // 512
        k = 1024 + 512 * (pos % max(n_blocks, 1))
        if op == "flip" and pos < len(data):
            data[pos] ^= val
        elif op == "cut":
            del data[pos:]
        elif op == "drop_block" and n_blocks:
            del data[k:k + 512]
        elif op == "dup_block" and n_blocks:
            data[k:k] = data[k:k + 512]
        elif op == "swap_blocks" and n_blocks > 1:
            j = 1024 + 512 * ((pos // 7) % n_blocks)
            a, b = bytes(data[k:k + 512]), bytes(data[j:j + 512])
            data[k:k + 512], data[j:j + 512] = b, a
    p = tmp_path / "damaged.cwa"
    p.write_bytes(bytes(data))
    try:
        s = read_sensor_file(p)
    except KneetrackError as exc:
        assert str(exc)
        return
    assert np.all(np.isfinite(s.t_s)) and np.all(np.diff(s.t_s) > 0)
    got = set(map(tuple, np.round(np.c_[s.acc_m_s2, s.gyr_rad_s], 9)))
    assert got <= original_rows, "the reader produced samples that are not in the file"
