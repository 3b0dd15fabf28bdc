"""Every real sample file in tests/data reads, with values checked against the
file's own text, the golden outputs (NilsPod) and physics (|acc| ~ 9.81 m/s^2 at
rest, gyro in rad/s). Expected numbers come from the files and their READMEs."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from kneetrack.errors import FormatError
from kneetrack.io.loaders import detect_format, read_recording, read_sensor_file
from kneetrack.io.registry import format_names
from kneetrack.io.timing import interval_means_to_time_stamps

DATA = Path(__file__).parent / "data"
MT = DATA / "xsens_mtmanager_txt"
DOT = DATA / "xsens_dot_csv"

EXPECTED_FORMAT = {
    "xsens_mtmanager_txt": "mtmanager", "xsens_dot_csv": "xsens_dot", "nilspod_bin": None, "xio_ngimu_csv": "ngimu",
    "apdm_csv": "apdm", "opensense_sto": "opensense_sto", "scikit_kinematics_walking": "mtmanager",
    "axivity_cwa": "axivity",
}
SAMPLE_FILES = sorted(
    p for p in DATA.rglob("*") if p.is_file() and p.parent.name in EXPECTED_FORMAT and p.suffix != ".json"
)


def acc_norm_median(s) -> float:
    return float(np.median(np.linalg.norm(s.acc_m_s2, axis=1)))


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_format_detected_from_content_not_name(path: Path, tmp_path: Path) -> None:
    expected = EXPECTED_FORMAT[path.parent.name]
    if path.parent.name == "nilspod_bin":
        expected = "nilspod" if path.suffix == ".bin" else "generic"
    assert detect_format(path) == expected
    anonymous = tmp_path / "upload_0001"
    shutil.copyfile(path, anonymous)
    assert detect_format(anonymous) == expected
    assert expected in format_names()


@pytest.mark.parametrize("path", [p for p in SAMPLE_FILES if (p.suffix != ".csv" or "nilspod" not in p.parent.name)
                                  and p.name != "ax3_testfile.cwa"],  # accelerometer only: refused (test_io_axivity)
                         ids=lambda p: p.name)
def test_every_sample_file_reads_with_plausible_units(path: Path) -> None:
    sensor = "Upper" if path.parent.name == "apdm_csv" and "imuData" in path.name else (
        "Lumbar" if path.parent.name == "apdm_csv" else None)
    s = read_sensor_file(path, sensor=sensor)
    assert len(s) >= 3
    assert np.all(np.diff(s.t_s) > 0)
    if s.acc_m_s2 is None:
        assert s.meta.get("orientation_only") or s.meta.get("has_orientation")
        return
    assert 9.0 < acc_norm_median(s) < 10.6, "median |acc| must be about gravity in m/s^2"
    assert np.percentile(np.abs(s.gyr_rad_s), 99.9) < 35.0, "gyro must be in rad/s (< 2000 deg/s)"


# ------------------------------------------------------------------ MT Manager
def test_mtmanager_first_row_matches_file_text() -> None:
    s = read_sensor_file(MT / "MT46_01-000_00B42D4D.txt")
    # line 6 of the file: 04097<TAB>...<TAB>9.645108  0.128211  -1.834658  0.024471  0.002012  0.007768
    np.testing.assert_allclose(s.acc_m_s2[0], [9.645108, 0.128211, -1.834658])
    np.testing.assert_allclose(s.gyr_rad_s[0], [0.024471, 0.002012, 0.007768])
    assert s.meta["nominal_rate_hz"] == 100.0 and s.meta["rate_from"] == "header"
    np.testing.assert_allclose(np.diff(s.t_s), 0.01, atol=1e-9)  # zero-padded PacketCounter 04097.. at 100 Hz
    assert s.meta["device_id"] == "00B42D4D"


def test_mtmanager_delimiter_variants_give_identical_values() -> None:
    comma = read_sensor_file(MT / "MT2022_ACC_GYRO_ROT_MAT_COMMA_00B42D4B.txt")
    semi = read_sensor_file(MT / "MT2022_ACC_GYRO_ROT_MAT_SEMICOLON_00B42D4B.txt")
    tab = read_sensor_file(MT / "MT2022_ACC_GYRO_ROT_ALL_TAB_NAN_00B42D4B.txt")
    np.testing.assert_array_equal(comma.acc_m_s2, semi.acc_m_s2)
    np.testing.assert_array_equal(comma.gyr_rad_s, semi.gyr_rad_s)
    assert comma.meta["delimiter"] == "comma" and semi.meta["delimiter"] == "semicolon"
    # the TAB file's first row has Acc_X = NaN: that sample is dropped and said so; the rest are equal
    assert len(tab) == len(comma) - 1
    np.testing.assert_array_equal(tab.acc_m_s2, comma.acc_m_s2[1:])
    assert any("blank/NaN" in note for note in tab.meta["cleaning"])


def test_mtmanager_without_rate_line_assumes_100hz_and_says_so() -> None:
    s = read_sensor_file(MT / "MT_01200454_000-000_00B40DE4.txt")
    assert s.meta["clock"]["rate_from"] == "assumed"
    assert any("assumed 100 Hz" in n for n in s.meta["cleaning"])
    assert s.meta["has_magnetometer"]


def test_mtmanager_awinda_pair_reads_as_a_synchronised_recording() -> None:
    rec, report = read_recording(thigh=MT / "MT_012005D6_031-000_00B4227B.txt",
                                 shank=MT / "MT_012005D6_031-000_00B421AF.txt")
    assert len(rec) == 3369 and abs(rec.sampling_rate_hz - 100.0) < 1e-6
    assert report["sync"]["method"] == "device_clock"
    raw = read_sensor_file(MT / "MT_012005D6_031-000_00B421AF.txt")
    # the file's interval means, moved to their time stamps (kneetrack.io.timing)
    np.testing.assert_allclose(rec.shank_acc_m_s2, interval_means_to_time_stamps(raw.t_s, raw.acc_m_s2), atol=1e-9)
    # README: max |gyr| 1.7 (00B421AF) and 5.8 (00B4227B) rad/s
    assert 1.5 < np.linalg.norm(rec.shank_gyr_rad_s, axis=1).max() < 1.9
    assert 5.5 < np.linalg.norm(rec.thigh_gyr_rad_s, axis=1).max() < 6.1


def test_old_mt_software_counter_header_crlf_trailing_tab() -> None:
    d = DATA / "scikit_kinematics_walking"
    rec, report = read_recording(thigh=d / "walking_xsens_upperLeg.txt", shank=d / "walking_xsens_lowerLeg.txt",
                                 check_names=True)
    assert len(rec) == 3511 and abs(rec.sampling_rate_hz - 120.0) < 1e-6
    np.testing.assert_allclose(rec.thigh_acc_m_s2[0], [-9.617241, -1.890491, -0.826315])
    assert 2.9 < np.linalg.norm(rec.thigh_gyr_rad_s, axis=1).max() < 3.3  # README: thigh peak 3.1 rad/s
    assert report["inputs"]["thigh"]["nominal_rate_hz"] == 120.0


# ------------------------------------------------------------------ Xsens DOT
def test_dot_recording_export_converts_deg_s_and_drops_zero_row() -> None:
    s = read_sensor_file(DOT / "yao_D4CA6EF177E4_20210830_170505.csv")
    assert s.meta["format"] == "xsens_dot" and s.meta["units"]["gyr"] == "deg/s"
    assert len(s) == 5900  # 5901 rows, row 0 all zero
    # file line 9 (PacketCounter 1): Gyr_X = 10.47605705261230 deg/s
    assert s.gyr_rad_s[0, 0] == pytest.approx(10.47605705261230 * np.pi / 180)
    assert s.acc_m_s2[0, 0] == pytest.approx(-9.36349201202393)
    assert 9.8 < acc_norm_median(s) < 10.2
    assert 6.0 < np.linalg.norm(s.gyr_rad_s, axis=1).max() < 9.0  # about 420 deg/s per axis
    np.testing.assert_allclose(np.median(np.diff(s.t_s)), 1 / 120, rtol=1e-3)


def test_dot_quaternion_export_is_rebuilt_from_its_orientation() -> None:
    """A DOT 'Sensor fusion' export (quaternion + free acceleration, no raw data): acc and gyr are
    rebuilt from the orientation (kneetrack.io.orientation, tests/test_io_orientation.py)."""
    s = read_sensor_file(DOT / "LFemur_20210820_202113_831.csv")
    assert s.meta["has_free_acc"] and s.meta["units"]["rebuilt_from_orientation"] == "quaternion and free acceleration"
    assert s.meta["sync_status"] == "Synced" and s.meta["device_tag"] == "zdt"
    assert len(s) == 195 and s.meta["gaps"], "dropped packets must be reported as gaps"
    assert 9.0 < np.median(np.linalg.norm(s.acc_m_s2, axis=1)) < 10.6  # gravity is back in the specific force
    assert any("rebuilt from the sensor's own orientation" in n for n in s.meta["cleaning"])
    rec, report = read_recording(thigh=DOT / "LFemur_20210820_202113_831.csv", shank=DOT / "LTibia_20210820_202113_811.csv",
                                 side="left")
    assert sum("LFemur" in w and "rebuilt" in w for w in report["warnings"]) == 1


# ------------------------------------------------------------------ NilsPod
def test_nilspod_matches_golden_csv() -> None:
    d = DATA / "nilspod_bin"
    s = read_sensor_file(d / "NilsPodX-6F13_20210109_162824.bin")
    golden = pd.read_csv(d / "NilsPodX-6F13_20210109_162824_data.csv")
    assert len(s) == len(golden) == 635
    np.testing.assert_allclose(s.t_s - s.t_s[0], golden["t"], atol=1e-9)
    np.testing.assert_allclose(s.acc_m_s2, golden[["acc_x", "acc_y", "acc_z"]], atol=1e-9)
    np.testing.assert_allclose(np.degrees(s.gyr_rad_s), golden[["gyr_x", "gyr_y", "gyr_z"]], atol=1e-9)
    assert s.meta["nominal_rate_hz"] == pytest.approx(102.4)


def test_nilspod_detected_and_read_without_bin_suffix(tmp_path: Path) -> None:
    f = tmp_path / "upload"
    shutil.copyfile(DATA / "nilspod_bin" / "NilsPodX-6F13_20210109_162824.bin", f)
    assert len(read_sensor_file(f)) == 635


# ------------------------------------------------------------------ NGIMU, APDM, .sto
def test_ngimu_units_from_header_and_duplicates_dropped() -> None:
    s = read_sensor_file(DATA / "xio_ngimu_csv" / "short_walk.csv")
    assert s.meta["units"] == {"acc": "g", "gyr": "deg/s"}
    assert len(s) == 16539 - 205
    assert any("205 exact duplicate rows" in n for n in s.meta["cleaning"])
    assert 9.7 < acc_norm_median(s) < 9.95  # 1.003 g
    assert 9.5 < np.abs(s.gyr_rad_s).max() < 12.5  # peak about 640 deg/s
    # file line 2: 0,-0.1428319,-0.7708032,-0.2320606,-0.4937814,0.2420433,0.8312204
    np.testing.assert_allclose(s.acc_m_s2[0], np.array([-0.4937814, 0.2420433, 0.8312204]) * 9.80665)


def test_apdm_labelled_sensor_choice_and_pair() -> None:
    f = DATA / "apdm_csv" / "imuData01.csv"
    with pytest.raises(FormatError, match="Static, Upper, Middle, Lower"):
        read_sensor_file(f)
    rec, report = read_recording(f, columns="thigh=Upper,shank=Lower")
    assert len(rec) == 1024 and abs(rec.sampling_rate_hz - 128) < 1e-6
    assert report["inputs"]["thigh"]["sensor_label"] == "Upper"
    assert 9.6 < np.median(np.linalg.norm(rec.thigh_acc_m_s2, axis=1)) < 10.0


def test_apdm_format7_ids_and_epoch_time() -> None:
    f = DATA / "apdm_csv" / "apdm_format7.csv"
    s = read_sensor_file(f, sensor="5718")
    assert s.meta["sensor_label"] == "Lumbar" and len(s) == 3
    # first data row: 1550879504438281 us, Accelerometer -9.982604,-2.450636,0.515763, Gyroscope -0.928487,...
    assert s.t_s[0] == pytest.approx(1550879504.438281)
    np.testing.assert_allclose(s.acc_m_s2[0], [-9.982604, -2.450636, 0.515763])
    np.testing.assert_allclose(s.gyr_rad_s[0], [-0.928487, -0.085719, -0.059549])
    assert read_sensor_file(f, sensor="right ankle").meta["device_id"] == "5778"


def test_opensense_sto_orientations_only() -> None:
    f = DATA / "opensense_sto" / "MT_012005D6_009-quaternions_calibration_trial_Facing_negX.sto"
    s = read_sensor_file(f, sensor="femur_r_imu")
    assert len(s) == 401 and s.t_s[0] == 678.0 and s.meta["nominal_rate_hz"] == 100.0
    assert "tibia_r_imu" in s.meta["sensors_in_file"]
    with pytest.raises(FormatError, match="orientations but no raw"):
        read_recording(f, columns="thigh=femur_r_imu,shank=tibia_r_imu")
