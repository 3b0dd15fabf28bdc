"""Property/fuzz tests: damaged versions of the real sample files. Only kneetrack
errors (InputError/FormatError) may come out, never another exception, and a read
that succeeds returns only samples that are in the undamaged file (no invented or
shifted values, no NaN, strictly increasing time)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kneetrack.errors import KneetrackError
from kneetrack.io.loaders import read_recording, read_sensor_file

DATA = Path(__file__).parent / "data"


def _head(path: Path, n_lines: int) -> bytes:
    data = path.read_bytes()
    lines = data.splitlines(keepends=True)
    return b"".join(lines[:n_lines])


SOURCES = {
    "mt_tab": (DATA / "xsens_mtmanager_txt" / "MT46_01-000_00B42D4D.txt").read_bytes(),
    "mt_nan": (DATA / "xsens_mtmanager_txt" / "MT2022_ACC_GYRO_ROT_ALL_TAB_NAN_00B42D4B.txt").read_bytes(),
    "mt_semicolon": (DATA / "xsens_mtmanager_txt" / "MT2022_ACC_GYRO_ROT_MAT_SEMICOLON_00B42D4B.txt").read_bytes(),
    "mt_awinda": _head(DATA / "xsens_mtmanager_txt" / "MT_012005D6_031-000_00B421AF.txt", 400),  # > 200 rows: fast parser
    "mt_old_crlf": _head(DATA / "scikit_kinematics_walking" / "walking_xsens_upperLeg.txt", 120),
    "dot": _head(DATA / "xsens_dot_csv" / "yao_D4CA6EF177E4_20210830_170505.csv", 300),
    "ngimu": _head(DATA / "xio_ngimu_csv" / "short_walk.csv", 150),
    "apdm7": (DATA / "apdm_csv" / "apdm_format7.csv").read_bytes(),
    "apdm_labelled": _head(DATA / "apdm_csv" / "imuData01.csv", 80),
    "generic": _head(DATA / "nilspod_bin" / "NilsPodX-6F13_20210109_162824_data.csv", 120),
}
SENSOR = {"apdm7": "Lumbar", "apdm_labelled": "Upper"}
_ORIGINAL: dict[str, dict] = {}

GARBAGE = [b"", b"NaN", b"abc", b"1e999", b"-", b"1,5", b"\xc2\xa9", b"0x1F", b"  ", b"9.81;0", b"\t", b'"']  # no valid numbers here


def _write(data: bytes) -> Path:
    f = tempfile.NamedTemporaryFile(prefix="fuzz_", suffix=".dat", delete=False)
    f.write(data)
    f.close()
    return Path(f.name)


def _original(name: str) -> dict[str, set]:
    """Every acc / gyr triple the undamaged file holds (any row where that channel is complete), in SI units."""
    if name not in _ORIGINAL:
        path = _write(SOURCES[name])
        s = read_sensor_file(path, sensor=SENSOR.get(name))
        path.unlink()
        text = SOURCES[name].decode("utf-8-sig")
        lines = text.splitlines()
        names = {"ngimu": (["Accelerometer X (g)", "Accelerometer Y (g)", "Accelerometer Z (g)"],
                           ["Gyroscope X (deg/s)", "Gyroscope Y (deg/s)", "Gyroscope Z (deg/s)"]),
                 "apdm_labelled": ([f"Upper/Acceleration/{a}" for a in "XYZ"],
                                   [f"Upper/Angular Velocity/{a}" for a in "XYZ"]),
                 "generic": (["acc_x", "acc_y", "acc_z"], ["gyr_x", "gyr_y", "gyr_z"])}.get(
            name, (["Acc_X", "Acc_Y", "Acc_Z"], ["Gyr_X", "Gyr_Y", "Gyr_Z"]))
        out = {"acc": _rows(s.acc_m_s2), "gyr": _rows(s.gyr_rad_s)}
        hdr = next((i for i, ln in enumerate(lines) if names[0][0] in ln), None)
        if hdr is not None:
            delim = "\t" if "\t" in lines[hdr] else (";" if ";" in lines[hdr] else ",")
            cols = lines[hdr].split(delim)
            scale = {"acc": s.meta["units"].get("acc_scale", 9.80665 if name == "ngimu" else 1.0),
                     "gyr": s.meta["units"].get("gyr_scale", np.pi / 180 if name in ("ngimu", "dot") else 1.0)}
            for kind, cnames in zip(("acc", "gyr"), names):
                idx = [cols.index(c) for c in cnames]
                for ln in lines[hdr + 1:]:
                    f = ln.split(delim)
                    try:
                        v = np.array([float(f[i]) for i in idx]) * scale[kind]
                    except (ValueError, IndexError):
                        continue
                    out[kind].add(tuple(np.round(v, 9)))
        _ORIGINAL[name] = out
    return _ORIGINAL[name]


@st.composite
def damaged(draw):
    name = draw(st.sampled_from(sorted(SOURCES)))
    data = SOURCES[name]
    lines = data.splitlines(keepends=True)
    ops = draw(st.lists(st.sampled_from(["truncate", "blank", "garbage", "swap_delim", "drop_line", "dup_line",
                                          "bytes"]), min_size=1, max_size=4))
    for op in ops:
        if not lines:
            break
        i = draw(st.integers(0, len(lines) - 1))
        if op == "truncate":
            cut = draw(st.integers(0, max(0, len(b"".join(lines)) - 1)))
            lines = b"".join(lines)[:cut].splitlines(keepends=True)
        elif op in ("blank", "garbage"):
            sep = b"\t" if b"\t" in lines[i] else (b";" if b";" in lines[i] else b",")
            fields = lines[i].split(sep)
            j = draw(st.integers(0, len(fields) - 1))
            end = b"\r\n" if fields[j].endswith(b"\r\n") else (b"\n" if fields[j].endswith(b"\n") else b"")
            fields[j] = (b"" if op == "blank" else draw(st.sampled_from(GARBAGE))) + end
            lines[i] = sep.join(fields)
        elif op == "swap_delim":
            a, b = draw(st.sampled_from([(b"\t", b","), (b",", b";"), (b";", b"\t"), (b",", b" "), (b"\t", b"  ")]))
            lines[i] = lines[i].replace(a, b)
        elif op == "drop_line":
            del lines[i]
        elif op == "dup_line":
            lines.insert(i, lines[i])
        else:
            pos = draw(st.integers(0, len(lines[i])))
            # no digits/sign/exponent: inserting those can form another valid number, which no reader can tell
            junk = draw(st.binary(min_size=1, max_size=6).filter(lambda b: not set(b) & set(b"0123456789.+-eE")))
            lines[i] = lines[i][:pos] + junk + lines[i][pos:]
    return name, b"".join(lines)


def _rows(a: np.ndarray) -> set:
    return set(map(tuple, np.round(a, 9)))


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(damaged())
def test_damaged_sensor_files_fail_cleanly_or_read_true_samples(case) -> None:
    name, data = case
    path = _write(data)
    try:
        s = read_sensor_file(path, sensor=SENSOR.get(name))
    except KneetrackError as exc:
        assert str(exc), "errors must carry a message"
        return
    except Exception as exc:  # pragma: no cover - this is the failure the test looks for
        pytest.fail(f"{name}: {type(exc).__name__} escaped the reader: {exc}")
    finally:
        path.unlink()
    orig = _original(name)
    assert np.all(np.diff(s.t_s) > 0) and np.all(np.isfinite(s.t_s))
    for got, want in ((s.acc_m_s2, orig["acc"]), (s.gyr_rad_s, orig["gyr"])):
        if got is None:
            continue
        assert np.all(np.isfinite(got))
        if want:
            invented = _rows(got) - want
            assert not invented, f"{name}: the reader produced samples that are not in the file: {list(invented)[:2]}"


SK = DATA / "scikit_kinematics_walking"
PAIR = (SK / "walking_xsens_upperLeg.txt", SK / "walking_xsens_lowerLeg.txt")


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cut=st.floats(0.0, 1.0), blank_rows=st.lists(st.integers(5, 3500), max_size=20), gap=st.integers(0, 400))
def test_damaged_pair_never_crashes_and_never_gives_nan(cut, blank_rows, gap) -> None:
    lines = PAIR[1].read_bytes().splitlines(keepends=True)
    body = lines[5:]
    for r in blank_rows:
        if r < len(body):
            body[r] = b"\t".join([b""] * 4 + body[r].split(b"\t")[4:])
    if gap:
        del body[1000 : 1000 + gap]
    data = b"".join(lines[:5] + body)
    data = data[: max(1, int(len(data) * cut))]
    path = _write(data)
    try:
        rec, report = read_recording(thigh=PAIR[0], shank=path, check_names=False, on_long_gap="longest")
    except KneetrackError:
        return
    except Exception as exc:  # pragma: no cover
        pytest.fail(f"{type(exc).__name__} escaped read_recording: {exc}")
    finally:
        path.unlink()
    for arr in (rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s):
        assert np.all(np.isfinite(arr))
    if gap > 12:  # > 0.1 s at 120 Hz: either refused or the longest stretch kept, and said so
        assert report["gaps"]["action"] or report["gaps"]["long_gaps"] == []


def test_nilspod_truncated_binary_fails_cleanly_or_matches_golden() -> None:
    import pandas as pd

    src = DATA / "nilspod_bin" / "NilsPodX-6F13_20210109_162824.bin"
    golden = pd.read_csv(src.with_name("NilsPodX-6F13_20210109_162824_data.csv"))
    data = src.read_bytes()
    for cut in (0, 1, 10, 60, 200, len(data) // 2, len(data) - 7):
        path = _write(data[:cut])
        try:
            s = read_sensor_file(path, format="nilspod")
        except KneetrackError:
            continue
        finally:
            path.unlink()
        n = len(s)
        np.testing.assert_allclose(s.acc_m_s2, golden[["acc_x", "acc_y", "acc_z"]].to_numpy()[:n])


def test_a_line_break_inside_a_number_invents_no_sample() -> None:
    """Found by the fuzz test above: a line break inserted into the last value of a row
    ("...,0.8365696" -> "...,0" / ".8365696") left a complete-looking row with a wrong value."""
    lines = SOURCES["ngimu"].splitlines(keepends=True)
    row = lines[3]
    cut = row.rstrip(b"\r\n").rfind(b".")
    lines[3] = row[:cut] + b"\n" + row[cut:]
    path = _write(b"".join(lines))
    try:
        s = read_sensor_file(path)
    finally:
        path.unlink()
    orig = _original("ngimu")
    assert not _rows(s.acc_m_s2) - orig["acc"] and not _rows(s.gyr_rad_s) - orig["gyr"]
    assert any("broken in two" in n for n in s.meta["cleaning"])
