"""The kneetrack CLI as a user runs it: exact command forms, outputs, one-line errors."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from kneetrack.io.native_csv import write_angle_csv, write_native_csv
from kneetrack.simulate import random_athlete, simulate_trial


def run(*args, ok=True):
    p = subprocess.run([sys.executable, "-m", "kneetrack", *map(str, args)], capture_output=True, text=True)
    if ok:
        assert p.returncode == 0, p.stderr
    return p


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    d = tmp_path_factory.mktemp("sess")
    ath = random_athlete(11, side="left")
    out = {}
    for motion, dur in (("still", 10.0), ("aa", 20.0), ("walking", 12.0)):
        tr = simulate_trial(motion, dur, sampling_rate_hz=200.0, athlete=ath, seed=11)
        write_native_csv(tr.recording, d / f"{motion}.csv")
        write_angle_csv(tr.t_s, tr.knee_flexion_deg, d / f"{motion}_truth.csv")
        out[motion] = tr
    return d, out


@pytest.mark.parametrize("method", ["paper", "fusion"])
def test_process_with_still_and_aa(session, method, tmp_path):
    d, trials = session
    out = tmp_path / "out.csv"
    p = run("process", d / "walking.csv", "--still", d / "still.csv", "--aa", d / "aa.csv", "--side", "left",
            "--method", method, "-o", out, "--json")
    summary = json.loads(p.stdout)
    df = pd.read_csv(out)
    assert list(df.columns) == ["t", "knee_flexion_deg"]
    assert len(df) == len(trials["walking"].t_s)
    err = df["knee_flexion_deg"].to_numpy() - trials["walking"].knee_flexion_deg
    assert np.sqrt(np.mean((err - np.median(err)) ** 2)) < 6.0
    assert summary["calibration_quality"]["aa"]["axis_consistency"] > 0.8
    assert summary["max_deg"] > 40


def test_fusion_refines_the_aa_axes_unless_told_to_keep_them(session, tmp_path):
    """Fusion with still + AA refines the calibration's flexion axes with the trial's motion (the
    summary says by how much); --aa-axes keeps them, and the paper method always does."""
    d, trials = session
    base = ["process", d / "walking.csv", "--still", d / "still.csv", "--aa", d / "aa.csv", "--side", "left", "--json"]
    runs = {name: json.loads(run(*base, *extra, "-o", tmp_path / f"{name}.csv").stdout)
            for name, extra in (("refined", []), ("kept", ["--aa-axes"]), ("paper", ["--method", "paper"]))}
    refined = runs["refined"]["calibration_quality"]["flexion_axes_refined"]
    assert 0.0 < refined["turned_deg"]["thigh"] < 25.0 and 0.0 < refined["turned_deg"]["shank"] < 25.0
    assert "flexion_axes_refined" not in runs["kept"]["calibration_quality"]
    assert "flexion_axes_refined" not in runs["paper"]["calibration_quality"]
    a, b = (pd.read_csv(tmp_path / f"{n}.csv")["knee_flexion_deg"].to_numpy() for n in ("refined", "kept"))
    assert 0.0 < np.max(np.abs(a - b)) < 3.0 and np.corrcoef(a, b)[0, 1] > 0.999


@pytest.mark.parametrize("method", ["paper", "fusion"])
def test_the_wrong_side_with_still_and_aa_is_told(session, method, tmp_path):
    """With still + AA the side sets the sign of flexion: a left leg processed as right comes out
    mirrored, and the user is told so and how to fix it; with the right side, no such warning."""
    d, _ = session
    for side, told in (("right", True), ("left", False)):
        p = run("process", d / "walking.csv", "--still", d / "still.csv", "--aa", d / "aa.csv", "--side", side,
                "--method", method, "-o", tmp_path / f"{side}.csv")
        assert ("bends the wrong way" in p.stderr and "--side left" in p.stderr) is told, p.stderr
        if told:
            assert pd.read_csv(tmp_path / f"{side}.csv")["knee_flexion_deg"].quantile(0.01) < -25


def test_one_sensor_given_for_both_segments_is_told(session, tmp_path):
    """The same samples for thigh and shank are refused; nearly the same (two sensors on one
    segment) give a knee that never bends, and a warning says why; a real trial gets none."""
    d, _ = session
    df = pd.read_csv(d / "walking.csv")
    for k in ("acc", "gyr"):
        for ax in "xyz":
            df[f"shank_{k}_{ax}"] = df[f"thigh_{k}_{ax}"]
    df.to_csv(tmp_path / "same.csv", index=False)
    for extra in ([], ["--still", d / "still.csv", "--aa", d / "aa.csv"]):
        p = run("process", tmp_path / "same.csv", *extra, "--side", "left", "-o", tmp_path / "out.csv", ok=False)
        assert p.returncode != 0 and "identical" in p.stderr and "--thigh" in p.stderr, p.stderr
    df["shank_gyr_x"] += 1e-3  # nearly the same: processed, with the warning
    df.to_csv(tmp_path / "nearly.csv", index=False)
    p = run("process", tmp_path / "nearly.csv", "--side", "left", "-o", tmp_path / "out.csv")
    assert "hardly changes" in p.stderr and "same segment" in p.stderr, p.stderr
    p = run("process", d / "walking.csv", "--side", "left", "-o", tmp_path / "ok.csv")
    assert "hardly changes" not in p.stderr


def test_process_calibration_free_and_evaluate(session, tmp_path):
    d, trials = session
    out = tmp_path / "out.csv"
    run("process", d / "walking.csv", "--side", "left", "-o", out)
    p = run("evaluate", out, d / "walking_truth.csv", "--json")
    res = json.loads(p.stdout)
    assert res["pearson_r"] > 0.99 and res["rmse_offset_aligned_deg"] < 3.0
    table = run("evaluate", out, d / "walking_truth.csv").stdout
    assert "RMSE (offset-aligned)" in table and "Pearson r" in table
    assert f"{res['gain']:8.3f}" in table and "limits of agreement" in table and 0.9 < res["gain"] < 1.1


def test_evaluate_tells_of_reference_gaps(tmp_path):
    t = np.arange(0, 20, 0.005)
    angle = 30 + 25 * np.sin(2 * np.pi * t)
    keep = (t < 6.0) | (t > 7.0)  # one second occluded in the mocap export
    write_angle_csv(t, angle, tmp_path / "est.csv")
    write_angle_csv(t[keep], angle[keep], tmp_path / "ref.csv")
    out = run("evaluate", tmp_path / "est.csv", tmp_path / "ref.csv").stdout
    assert "reference gaps                1" in out and "left out, not interpolated" in out
    res = json.loads(run("evaluate", tmp_path / "est.csv", tmp_path / "ref.csv", "--json").stdout)
    assert res["rmse_deg"] < 1e-6 and res["reference_gaps"]["count"] == 1
    bridged = json.loads(run("evaluate", tmp_path / "est.csv", tmp_path / "ref.csv", "--json", "--max-gap", "2").stdout)
    assert bridged["reference_gaps"]["count"] == 0 and bridged["rmse_deg"] > 1.0
    mot = tmp_path / "ik.mot"
    rows = "\n".join(f"{a:.3f}\t{b:.6f}\t{c:.6f}" for a, b, c in zip(t, np.radians(angle), np.radians(angle) / 2))
    mot.write_text(f"version=1\ninDegrees=no\nendheader\ntime\tknee_angle_r\tknee_angle_l\n{rows}\n")
    assert "say which" in run("evaluate", tmp_path / "est.csv", mot, ok=False).stderr
    res = json.loads(run("evaluate", tmp_path / "est.csv", mot, "--side", "right", "--json").stdout)
    assert res["rmse_deg"] < 1e-3


def test_process_shows_the_readers_warnings(tmp_path):
    """The reader's warnings (here: files named for the left leg processed as right; data rebuilt
    from a DOT's orientation) reach the user of ``kneetrack process``, not only of ``convert``."""
    dot = Path(__file__).parent / "data" / "xsens_dot_csv"
    p = run("process", "--thigh", dot / "LFemur_20210820_202113_831.csv", "--shank", dot / "LTibia_20210820_202113_811.csv",
            "--side", "right", "-o", tmp_path / "out.csv", "--json")
    assert "looks like a left-leg sensor" in p.stderr and p.stderr.count("rebuilt from the sensor's own orientation") == 2
    assert any("left-leg" in w for w in json.loads(p.stdout)["warnings"])


HEAVY_IMPORTS = ("scipy", "pandas", "numba")  # each costs 0.3-0.6 s of start-up


@pytest.mark.parametrize("calibration", ["motion", "still+aa"])
def test_process_imports_nothing_heavy(session, tmp_path, calibration):
    """``kneetrack process`` (fusion, a native CSV) must not import scipy, pandas or numba: the
    speed target counts the whole process, and one stray ``import scipy.signal`` made it 1.6x the
    baseline (benchmarks/process_speed.py)."""
    d, _ = session
    extra = [] if calibration == "motion" else ["--still", str(d / "still.csv"), "--aa", str(d / "aa.csv"),
                                                "--side", "left"]
    code = ("import sys; from kneetrack.cli import main; "
            f"sys.argv = ['kneetrack', 'process', {str(d / 'walking.csv')!r}, '-o', {str(tmp_path / 'o.csv')!r}, "
            f"*{extra!r}]\n"
            "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY_IMPORTS!r})))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "[]", p.stdout


def test_simulate_writes_truth(tmp_path):
    run("simulate", "--motion", "walking", "--duration", "5", "--seed", "3", "--rate", "100",
        "-o", tmp_path / "w.csv", "--truth", tmp_path / "t.csv")
    assert len(pd.read_csv(tmp_path / "w.csv")) == len(pd.read_csv(tmp_path / "t.csv")) == 500


def test_simulate_with_soft_tissue_rotation(tmp_path):
    """--tissue-rotation changes the sensors' signals, says so in athlete.json, and a bad scale
    is one readable line."""
    run("simulate", "--session", tmp_path / "s", "--seed", "3", "--rate", "100", "--duration", "4",
        "--tissue-rotation", "1")
    info = json.loads((tmp_path / "s" / "athlete.json").read_text())
    assert set(info["athlete"]["soft_tissue_rotation"]) == {"thigh", "shank"}
    run("simulate", "--motion", "walking", "--duration", "4", "--seed", "3", "--rate", "100", "-o", tmp_path / "p.csv")
    plain, turned = pd.read_csv(tmp_path / "p.csv"), pd.read_csv(tmp_path / "s" / "walking.csv")
    assert not np.allclose(plain["thigh_gyr_x"], turned["thigh_gyr_x"])
    msg = one_line_error(run("simulate", "--motion", "walking", "-o", tmp_path / "x.csv", "--tissue-rotation", "-1",
                             ok=False))
    assert "--tissue-rotation" in msg


def one_line_error(p):
    assert p.returncode != 0
    assert "Traceback" not in p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, p.stderr
    return lines[0]


def test_errors_are_one_readable_line(session, tmp_path):
    d, trials = session
    msg = one_line_error(run("process", tmp_path / "missing.csv", "-o", tmp_path / "o.csv", ok=False))
    assert "missing.csv" in msg
    bad = tmp_path / "g.csv"
    df = pd.read_csv(d / "walking.csv")
    for c in [c for c in df.columns if "_acc_" in c]:
        df[c] = df[c] / 9.81
    df.to_csv(bad, index=False)
    assert "units of g" in one_line_error(run("process", bad, "-o", tmp_path / "o.csv", ok=False))
    assert "needs the still-standing" in one_line_error(
        run("process", d / "walking.csv", "--method", "paper", "-o", tmp_path / "o.csv", ok=False))
    assert "missing" in one_line_error(
        run("process", d / "walking.csv", "--still", d / "still.csv", "-o", tmp_path / "o.csv", ok=False))
    moved = one_line_error(run("process", d / "walking.csv", "--still", d / "walking.csv", "--aa", d / "aa.csv",
                               "-o", tmp_path / "o.csv", ok=False))
    assert "moved during still standing" in moved
    assert "AA-rotation" in one_line_error(run("process", d / "walking.csv", "--still", d / "still.csv", "--aa",
                                               d / "still.csv", "-o", tmp_path / "o.csv", ok=False))


def test_process_refuses_a_missing_output_folder_before_the_work(tmp_path):
    p = run("process", "--thigh", "x.txt", "--shank", "y.txt", "-o", tmp_path / "no" / "out.csv", ok=False)
    assert p.returncode == 1 and "output folder" in p.stderr and "does not exist" in p.stderr
