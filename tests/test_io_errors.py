"""Bad files give one clear message naming the file, the line or column, what was
expected and how to fix it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kneetrack.errors import FormatError, InputError
from kneetrack.io.loaders import read_recording, read_sensor_file

DATA = Path(__file__).parent / "data"
MT46 = DATA / "xsens_mtmanager_txt" / "MT46_01-000_00B42D4D.txt"
SK = DATA / "scikit_kinematics_walking"
THIGH, SHANK = SK / "walking_xsens_upperLeg.txt", SK / "walking_xsens_lowerLeg.txt"


def write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


def test_empty_file(tmp_path: Path) -> None:
    p = write(tmp_path, "empty.txt", "")
    with pytest.raises(FormatError, match="empty") as e:
        read_sensor_file(p)
    assert str(p) in str(e.value)


def test_header_only_is_truncated(tmp_path: Path) -> None:
    lines = MT46.read_text().splitlines()
    p = write(tmp_path, "head.txt", "\n".join(lines[:5]) + "\n")
    with pytest.raises(FormatError, match="no samples|truncated") as e:
        read_sensor_file(p)
    assert "head.txt" in str(e.value)


def test_truncated_last_line_is_dropped_and_reported(tmp_path: Path) -> None:
    text = MT46.read_text()
    p = write(tmp_path, "cut.txt", text[: text.rindex("\t") - 3])
    s = read_sensor_file(p)
    assert len(s) == 4
    assert any("incomplete" in n or "cut" in n for n in s.meta["cleaning"])


def test_non_numeric_value_names_line_and_column(tmp_path: Path) -> None:
    lines = MT46.read_text().splitlines()
    fields = lines[7].split("\t")
    fields[9] = "0.02x"  # Gyr_X on file line 8
    lines[7] = "\t".join(fields)
    p = write(tmp_path, "bad.txt", "\n".join(lines) + "\n")
    with pytest.raises(FormatError, match=r"line 8, column 'Gyr_X': expected a number, found '0.02x'"):
        read_sensor_file(p)


def test_wrong_delimiter_in_some_lines(tmp_path: Path) -> None:
    lines = MT46.read_text().splitlines()
    lines[6] = lines[6].replace("\t", ";")
    p = write(tmp_path, "mixed.txt", "\n".join(lines) + "\n")
    with pytest.raises(FormatError, match="line 7") as e:
        read_sensor_file(p)
    assert "delimiter" in str(e.value)


def test_missing_gyro_columns(tmp_path: Path) -> None:
    text = "time,acc_x,acc_y,acc_z\n" + "\n".join(f"{i / 100},0,0,9.81" for i in range(50))
    p = write(tmp_path, "accel_only.csv", text)
    s = read_sensor_file(p)
    assert s.gyr_rad_s is None
    with pytest.raises(FormatError, match="no raw gyroscope") as e:
        read_recording(thigh=p, shank=SHANK)
    assert "accel_only.csv" in str(e.value)


def test_magnetometer_only(tmp_path: Path) -> None:
    text = "time,mag_x,mag_y,mag_z\n" + "\n".join(f"{i / 100},0.3,0.1,-0.9" for i in range(50))
    p = write(tmp_path, "mag.csv", text)
    with pytest.raises(FormatError, match="no accelerometer or gyroscope columns"):
        read_sensor_file(p)


def test_swapped_segments_by_name() -> None:
    with pytest.raises(InputError, match="Swap --thigh and --shank"):
        read_recording(thigh=SHANK, shank=THIGH)
    rec, report = read_recording(thigh=SHANK, shank=THIGH, check_names=False)
    assert any("looks like a shank sensor" in w for w in report["warnings"])


def test_same_file_for_both_segments() -> None:
    with pytest.raises(InputError, match="same file"):
        read_recording(thigh=THIGH, shank=THIGH)


def test_single_sensor_file_given_as_recording() -> None:
    with pytest.raises(FormatError, match="--thigh THIGH_FILE --shank SHANK_FILE"):
        read_recording(THIGH)


def _generic(tmp_path: Path, name: str, acc_scale: float, gyr_scale: float) -> Path:
    s = read_sensor_file(THIGH if "thigh" in name else SHANK)
    rows = [f"{t:.6f},{a[0]:.6f},{a[1]:.6f},{a[2]:.6f},{g[0]:.6f},{g[1]:.6f},{g[2]:.6f}"
            for t, a, g in zip(s.t_s - s.t_s[0], s.acc_m_s2 * acc_scale, s.gyr_rad_s * gyr_scale)]
    return write(tmp_path, name, "time,ax,ay,az,gx,gy,gz\n" + "\n".join(rows) + "\n")


COLS = "t=time,acc_x=ax,acc_y=ay,acc_z=az,gyr_x=gx,gyr_y=gy,gyr_z=gz"


def test_units_in_g_without_declaration_are_refused_with_the_fix(tmp_path: Path) -> None:
    thigh = _generic(tmp_path, "thigh_g.csv", 1 / 9.80665, 1.0)
    shank = _generic(tmp_path, "shank.csv", 1.0, 1.0)
    with pytest.raises(InputError, match="--acc-unit g") as e:
        read_recording(thigh=thigh, shank=shank, columns=COLS)
    assert "thigh_g.csv" in str(e.value)
    # declared: both files in g works
    shank_g = _generic(tmp_path, "shank_g.csv", 1 / 9.80665, 1.0)
    rec, report = read_recording(thigh=thigh, shank=shank_g, columns=COLS, acc_unit="g")
    assert 9.5 < np.median(np.linalg.norm(rec.thigh_acc_m_s2, axis=1)) < 10.5
    assert report["inputs"]["thigh"]["units"]["acc"] == "g"


def test_gyro_in_deg_s_without_declaration_is_refused(tmp_path: Path) -> None:
    thigh = _generic(tmp_path, "thigh_dps.csv", 1.0, 180 / np.pi)
    shank = _generic(tmp_path, "shank_dps.csv", 1.0, 180 / np.pi)
    with pytest.raises(InputError, match="deg/s"):
        read_recording(thigh=thigh, shank=shank, columns=COLS)
    rec, _ = read_recording(thigh=thigh, shank=shank, columns=COLS, gyr_unit="deg/s")
    assert np.abs(rec.shank_gyr_rad_s).max() < 10


def test_columns_mapping_errors(tmp_path: Path) -> None:
    thigh = _generic(tmp_path, "thigh.csv", 1.0, 1.0)
    with pytest.raises(InputError, match="unknown key"):
        read_sensor_file(thigh, columns="t=time,accel=ax")
    with pytest.raises(FormatError, match="no such column"):
        read_sensor_file(thigh, columns="t=time,acc_x=AX1,acc_y=ay,acc_z=az,gyr_x=gx,gyr_y=gy,gyr_z=gz")
    with pytest.raises(FormatError, match="gyr_z"):
        read_sensor_file(thigh, columns="t=time,acc_x=ax,acc_y=ay,acc_z=az,gyr_x=gx,gyr_y=gy")


def test_binary_garbage(tmp_path: Path) -> None:
    p = write(tmp_path, "x.bin", bytes(range(256)) * 8)
    with pytest.raises(FormatError, match="binary file"):
        read_sensor_file(p)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="not found"):
        read_sensor_file(tmp_path / "nope.csv")


def test_side_from_names_is_a_warning_not_an_error(tmp_path: Path) -> None:
    import shutil

    t, s = tmp_path / "S01_L_UpLeg.txt", tmp_path / "S01_L_LowLeg.txt"
    shutil.copyfile(THIGH, t)
    shutil.copyfile(SHANK, s)
    _, report = read_recording(thigh=t, shank=s, side="right")
    assert sum("looks like a left-leg sensor" in w for w in report["warnings"]) == 2
    _, report = read_recording(thigh=t, shank=s, side="left")
    assert not any("leg sensor" in w for w in report["warnings"])
    _, report = read_recording(thigh=THIGH, shank=SHANK, side="right")  # 'lowerLeg' is not 'left'
    assert not any("leg sensor" in w for w in report["warnings"])
