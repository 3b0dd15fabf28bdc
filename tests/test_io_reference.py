"""Reference angles from motion capture: kneetrack CSV, a named CSV column, OpenSim .mot/.sto."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kneetrack.errors import FormatError, KneetrackError
from kneetrack.evaluation import compare
from kneetrack.io.native_csv import read_angle_csv, write_angle_csv
from kneetrack.io.reference import read_reference

T = np.arange(0, 2, 0.01)
RIGHT = 30 + 25 * np.sin(2 * np.pi * T)
LEFT = 30 + 25 * np.cos(2 * np.pi * T)


def _mot(path, in_degrees=True, columns=("knee_angle_r", "knee_angle_l")):
    values = {"knee_angle_r": RIGHT, "knee_angle_l": LEFT, "hip_flexion_r": RIGHT / 2}
    scale = 1.0 if in_degrees else np.pi / 180
    head = ["Coordinates", "version=1", f"nRows={len(T)}", f"nColumns={len(columns) + 1}",
            f"inDegrees={'yes' if in_degrees else 'no'}", "", "Units are S.I. units (second, meters, Newtons, ...)",
            "endheader", "\t".join(("time",) + tuple(columns))]
    rows = ["\t".join([f"{t:.5f}"] + [f"{values[c][i] * scale:.8f}" for c in columns]) for i, t in enumerate(T)]
    path.write_text("\n".join(head + rows) + "\n")
    return path


def test_kneetrack_csv_reads_as_before(tmp_path):
    write_angle_csv(T, RIGHT, tmp_path / "ref.csv")
    t, a, info = read_reference(tmp_path / "ref.csv")
    t0, a0 = read_angle_csv(tmp_path / "ref.csv")
    np.testing.assert_array_equal(t, t0)
    np.testing.assert_array_equal(a, a0)
    assert info["format"] == "csv" and info["column"] == "knee_flexion_deg"


def test_a_named_column_with_a_time_column_and_blanks(tmp_path):
    lines = ["Time;RKneeFlex;LKneeFlex"] + [f"{t:.3f};{'' if i == 7 else f'{r:.4f}'};{l:.4f}"
                                           for i, (t, r, l) in enumerate(zip(T, RIGHT, LEFT))]
    (tmp_path / "vicon.csv").write_text("\n".join(lines) + "\n")
    t, a, info = read_reference(tmp_path / "vicon.csv", column="RKneeFlex")
    assert len(t) == len(T) - 1 and info["rows_without_value"] == 1  # the occluded row is a gap, not a zero
    np.testing.assert_allclose(a, np.delete(RIGHT, 7), atol=1e-4)
    with pytest.raises(FormatError, match="no column 'knee_flexion_deg'.*RKneeFlex.*--column"):
        read_reference(tmp_path / "vicon.csv")


def test_opensim_mot_in_radians_picks_the_leg(tmp_path):
    path = _mot(tmp_path / "ik.mot", in_degrees=False)
    t, a, info = read_reference(path, side="left")
    np.testing.assert_allclose(t, T, atol=1e-5)
    np.testing.assert_allclose(a, LEFT, atol=1e-5)
    assert info == {"format": "opensim", "column": "knee_angle_l", "unit": "rad", "rows_without_value": 0}
    _, a, _ = read_reference(path, column="knee_angle_r")
    np.testing.assert_allclose(a, RIGHT, atol=1e-5)
    with pytest.raises(FormatError, match="knee_angle_r, knee_angle_l; say which"):
        read_reference(path)


def test_opensim_with_one_knee_needs_no_choice(tmp_path):
    path = _mot(tmp_path / "ik.sto", columns=("hip_flexion_r", "knee_angle_r"))
    _, a, info = read_reference(path)
    np.testing.assert_allclose(a, RIGHT, atol=1e-6)
    assert info["unit"] == "deg" and info["column"] == "knee_angle_r"


def test_truncated_and_unsorted_files_are_told(tmp_path):
    (tmp_path / "cut.mot").write_text("version=1\ninDegrees=yes\nendheader\n")
    with pytest.raises(FormatError, match="truncated"):
        read_reference(tmp_path / "cut.mot")
    (tmp_path / "back.csv").write_text("t,knee_flexion_deg\n0,1\n0.02,2\n0.01,3\n")
    with pytest.raises(FormatError, match="not strictly increasing"):
        read_reference(tmp_path / "back.csv")
    (tmp_path / "notime.csv").write_text("frame,knee_flexion_deg\n0,1\n1,2\n")
    with pytest.raises(FormatError, match="no time column"):
        read_reference(tmp_path / "notime.csv")


def test_a_knee_flexion_column_is_found_by_its_name(tmp_path):
    lines = ["time,RKneeFlexion,LKneeFlexion,RHipFlexion"] + [f"{t:.3f},{r:.4f},{l:.4f},0" for t, r, l in zip(T, RIGHT, LEFT)]
    (tmp_path / "mocap.csv").write_text("\n".join(lines) + "\n")
    _, a, info = read_reference(tmp_path / "mocap.csv", side="left")
    assert info["column"] == "LKneeFlexion"
    np.testing.assert_allclose(a, LEFT, atol=1e-4)
    with pytest.raises(FormatError, match="Rename the knee angle's column to knee_flexion_deg"):
        read_reference(tmp_path / "mocap.csv")  # two knees and no side: which one is not guessed


def test_an_empty_reference_is_named_as_such(tmp_path):
    (tmp_path / "ref.csv").write_text("")
    with pytest.raises(FormatError, match=r"empty; expected a reference angle \(t,knee_flexion_deg\)"):
        read_reference(tmp_path / "ref.csv")


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_damaged_references_fail_cleanly(tmp_path_factory, data):
    """Cut, garbled or reordered reference files (CSV and OpenSim) give a kneetrack error, or a
    clean series (increasing time, finite angles) that the comparison scores or refuses with a
    kneetrack error: never another exception."""
    tmp = tmp_path_factory.mktemp("ref")
    kind = data.draw(st.sampled_from(["csv", "mot"]))
    if kind == "csv":
        write_angle_csv(T, RIGHT, tmp / "ref.csv")
        path = tmp / "ref.csv"
    else:
        path = _mot(tmp / "ref.mot")
    raw = bytearray(path.read_bytes())
    for _ in range(data.draw(st.integers(1, 3))):
        op = data.draw(st.sampled_from(["cut", "insert", "delete_line", "swap_lines"]))
        lines = bytes(raw).splitlines(keepends=True)
        if op == "cut":
            raw = raw[: data.draw(st.integers(0, len(raw)))]
        elif op == "insert":
            pos = data.draw(st.integers(0, len(raw)))
            raw[pos:pos] = data.draw(st.sampled_from([b"x", b"\n", b",", b"\t", b"nan", b"\xff", b"-"]))
        elif lines:
            i = data.draw(st.integers(0, len(lines) - 1))
            j = data.draw(st.integers(0, len(lines) - 1))
            if op == "delete_line":
                del lines[i]
            else:
                lines[i], lines[j] = lines[j], lines[i]
            raw = bytearray(b"".join(lines))
    path.write_bytes(bytes(raw))
    try:
        t, a, _ = read_reference(path, side="right")
    except KneetrackError as exc:
        assert str(exc)
        return
    assert np.all(np.diff(t) > 0) and np.all(np.isfinite(a))
    t_est = np.arange(0, 2, 0.001)
    try:
        compare(t_est, np.interp(t_est, T, RIGHT), t, a)
    except KneetrackError as exc:
        assert str(exc)


def test_plug_in_gait_knee_angles_x_is_flexion(tmp_path):
    lines = ["Time,LKneeAngles_X,LKneeAngles_Y,LKneeAngles_Z,RKneeAngles_X,RKneeAngles_Y,RKneeAngles_Z"] + [
        f"{t:.3f},{l:.4f},1,2,{r:.4f},3,4" for t, r, l in zip(T, RIGHT, LEFT)]
    (tmp_path / "pig.csv").write_text("\n".join(lines) + "\n")
    _, a, info = read_reference(tmp_path / "pig.csv", side="right")
    assert info["column"] == "RKneeAngles_X"
    np.testing.assert_allclose(a, RIGHT, atol=1e-4)
