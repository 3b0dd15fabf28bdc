"""kneetrack convert and the shared input options (add_input_arguments / load_input)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from kneetrack.cli import main
from kneetrack.cli.convert import add_calibration_range_arguments, add_input_arguments, load_input
from kneetrack.errors import InputError
from kneetrack.io.native_csv import read_native_csv

DATA = Path(__file__).parent / "data"
SK = DATA / "scikit_kinematics_walking"
THIGH, SHANK = str(SK / "walking_xsens_upperLeg.txt"), str(SK / "walking_xsens_lowerLeg.txt")


def test_convert_pair_writes_native_csv_and_summary(tmp_path: Path, capsys) -> None:
    out = tmp_path / "session.csv"
    assert main(["convert", "--thigh", THIGH, "--shank", SHANK, "--side", "left", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "sync: device_clock" in text and "3511 samples at 120 Hz" in text and "side left" in text
    rec = read_native_csv(out, side="left")
    assert len(rec) == 3511
    np.testing.assert_allclose(rec.thigh_acc_m_s2[0], [-9.617241, -1.890491, -0.826315], atol=1e-6)


def test_convert_json_report_and_rate(tmp_path: Path, capsys) -> None:
    out, rep = tmp_path / "s.csv", tmp_path / "r.json"
    assert main(["convert", "--thigh", THIGH, "--shank", SHANK, "--rate", "60", "-o", str(out), "--json",
                 "--report", str(rep)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report == json.loads(rep.read_text())
    assert report["rate_hz"] == 60 and report["resampling"]["anti_alias_lowpass"] == ["thigh", "shank"]
    assert abs(read_native_csv(out).sampling_rate_hz - 60) < 1e-3  # t is written with 9 digits


def test_convert_multi_sensor_file_with_columns(tmp_path: Path) -> None:
    out = tmp_path / "apdm.csv"
    assert main(["convert", str(DATA / "apdm_csv" / "imuData01.csv"), "--columns", "thigh=Upper,shank=Lower",
                 "-o", str(out)]) == 0
    assert len(read_native_csv(out)) == 1024


def test_convert_errors_are_one_line_and_exit_1(tmp_path: Path, capsys) -> None:
    assert main(["convert", "--thigh", THIGH, "-o", str(tmp_path / "x.csv")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--shank is missing" in err and "Traceback" not in err
    assert main(["convert", str(DATA / "xsens_dot_csv" / "LFemur_20210820_202113_831.csv"),
                 "-o", str(tmp_path / "y.csv")]) == 1
    assert "--thigh THIGH_FILE --shank SHANK_FILE" in capsys.readouterr().err
    assert not (tmp_path / "y.csv").exists()


def test_convert_find_calibration_reports_missing_aa(tmp_path: Path, capsys) -> None:
    assert main(["convert", "--thigh", THIGH, "--shank", SHANK, "-o", str(tmp_path / "z.csv"), "--json",
                 "--find-calibration"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert "no AA-rotation segment" in report["calibration_segments"]["error"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    p.add_argument("trial", nargs="?")
    p.add_argument("--side", default="right")
    add_input_arguments(p)
    add_input_arguments(p, "still")
    add_input_arguments(p, "aa")
    add_calibration_range_arguments(p)
    return p


def test_load_input_for_trial_still_and_aa_pairs(tmp_path: Path) -> None:
    native = tmp_path / "trial.csv"
    assert main(["convert", "--thigh", THIGH, "--shank", SHANK, "-o", str(native)]) == 0
    args = _parser().parse_args([str(native), "--still-thigh", THIGH, "--still-shank", SHANK,
                                 "--aa", str(native), "--still-range", "0:2"])
    trial, rep = load_input(args, "trial")
    still, still_rep = load_input(args, "still")
    aa, _ = load_input(args, "aa")
    assert len(trial) == len(still) == len(aa) == 3511
    assert rep["format"] == "native" and still_rep["sync"]["method"] == "device_clock"
    assert args.still_range == (0.0, 2.0)
    none_args = _parser().parse_args([str(native)])
    assert load_input(none_args, "still") == (None, None)
    with pytest.raises(InputError, match="--aa-shank is missing"):
        load_input(_parser().parse_args([str(native), "--aa-thigh", THIGH]), "aa")
    with pytest.raises(InputError, match="not both"):
        load_input(_parser().parse_args([str(native), "--thigh", THIGH, "--shank", SHANK]), "trial")
    with pytest.raises(SystemExit):
        _parser().parse_args([str(native), "--aa-range", "5:2"])


def test_convert_a_native_csv_and_process_reports_its_conversion(tmp_path: Path, capsys) -> None:
    """A native CSV goes through the same reading door as any file: ``convert`` prints its summary
    (it used to stop on the shortcut's report) and ``load_input`` gives the reader's report."""
    native, again = tmp_path / "trial.csv", tmp_path / "again.csv"
    assert main(["convert", "--thigh", THIGH, "--shank", SHANK, "-o", str(native)]) == 0
    capsys.readouterr()
    assert main(["convert", str(native), "-o", str(again)]) == 0
    assert "input: " in capsys.readouterr().out and len(read_native_csv(again)) == 3511
    rec, report = load_input(_parser().parse_args([str(native), "--side", "left"]), "trial")
    assert rec.side == "left" and report["format"] == "native" and report["n_samples"] == 3511


def test_process_a_recording_of_three_samples_is_the_users_error(tmp_path: Path, capsys) -> None:
    """A real APDM export holding three samples (tests/data/apdm_csv): processed from the motion it
    has too little knee motion, said as such (it was an internal error: the quiet periods' 0.2 s
    window was longer than the recording)."""
    out = tmp_path / "angle.csv"
    code = main(["process", str(DATA / "apdm_csv" / "apdm_format7.csv"), "--columns",
                 "thigh=Right Ankle,shank=Right Foot", "-o", str(out)])
    err = capsys.readouterr().err
    assert code != 0 and "too little knee motion" in err and "internal error" not in err, err
    assert not out.exists()
