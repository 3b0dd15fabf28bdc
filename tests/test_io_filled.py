"""Filled-in samples (lost packets) of a synchronised pair: known answers on a stream with known
holes, and the real Xsens DOT pair whose thigh lost 157 of 352 samples, said in the CLI; and the CLI's
warning of a file cut mid-line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from kneetrack.io.filled import filled_intervals_s, filled_mask, filled_report, filled_warning

DOT = Path(__file__).resolve().parent / "data" / "xsens_dot_csv"


def test_known_holes_are_found_and_nothing_else():
    grid = np.arange(100) / 100.0
    t = np.delete(grid, [20, 21, 22, 50])
    mask = filled_mask(grid, t, 100.0)
    assert np.flatnonzero(mask).tolist() == [20, 21, 22, 50]
    assert filled_intervals_s(mask, grid, 100.0) == [[0.195, 0.225], [0.495, 0.505]]


def test_a_sensor_resampled_at_another_rate_is_not_filled_in():
    grid = np.arange(0, 2, 1 / 100.0)
    t = np.arange(0, 2.0001, 1 / 60.0)  # every grid time is within half a 60 Hz interval of a sample
    assert not filled_mask(grid, t, 60.0).any()


def test_stretches_close_together_are_one_and_the_warning_says_how_many():
    grid = np.arange(200) / 100.0
    lost = [10, 12, 14, 16, 100]  # every other sample lost, then one more far away
    t = np.delete(grid, lost)
    report = filled_report(grid, 0.0, 100.0, {"thigh": (t, 100.0), "shank": (grid, 100.0)})
    assert report["n_filled"] == 5 and report["per_segment"] == {"thigh": 5, "shank": 0}
    assert report["intervals_s"] == [[0.095, 0.165], [0.995, 1.005]]
    assert filled_warning(report) == ("5 of 200 samples (2 %) were not measured (lost packets: thigh 5) and were "
                                      "filled in from the samples around them, at 0.10-0.17 s, 0.99-1.00 s.")
    assert filled_warning({**report, "n_filled": 0}) is None


def test_real_dot_pair_counts_its_filled_samples_and_the_cli_says_so(tmp_path):
    from kneetrack.io.loaders import read_recording

    thigh, shank = DOT / "LFemur_20210820_202113_831.csv", DOT / "LTibia_20210820_202113_811.csv"
    rec, report = read_recording(thigh=thigh, shank=shank, side="left")
    assert report["interpolated_samples"] == {"n_filled": 157, "n_samples": 352, "per_segment": {"thigh": 157, "shank": 0},
                                              "n_stretches": 1}
    spans = report["interpolated_intervals_s"]
    assert spans and all(0 <= a < b <= rec.t_s[-1] + 1e-9 for a, b in spans)
    out = subprocess.run([sys.executable, "-m", "kneetrack", "convert", "--thigh", str(thigh), "--shank", str(shank),
                          "--side", "left", "-o", str(tmp_path / "o.csv")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "warning: 157 of 352 samples (45 %) were not measured (lost packets: thigh 157)" in out.stdout + out.stderr


def test_cut_native_file_warns_in_the_cli(tmp_path):
    walk = tmp_path / "walk.csv"
    subprocess.run([sys.executable, "-m", "kneetrack", "simulate", "--motion", "walking", "--duration", "6",
                    "-o", str(walk)], check=True, capture_output=True, timeout=120)
    lines = walk.read_text().rstrip("\n").split("\n")
    t_cut = float(lines[-1].split(",")[0])
    (tmp_path / "cut.csv").write_text("\n".join(lines[:-1]) + "\n" + ",".join(lines[-1].split(",")[:4]))
    out = subprocess.run([sys.executable, "-m", "kneetrack", "process", str(tmp_path / "cut.csv"), "-o",
                          str(tmp_path / "angle.csv")], capture_output=True, text=True, timeout=200)
    assert out.returncode == 0, out.stderr
    assert (f"warning: The file ends mid-line at {t_cut:.2f} s (the logger may have stopped); the last partial "
            "sample was dropped.") in out.stderr
    assert len((tmp_path / "angle.csv").read_text().strip().split("\n")) == len(lines) - 1  # header + all but the cut


def test_many_stretches_are_capped_and_counted():
    grid = np.arange(20_000) / 100.0
    lost = np.arange(5, 20_000, 50)  # 400 single lost samples, far apart
    report = filled_report(grid, 0.0, 100.0, {"thigh": (np.delete(grid, lost), 100.0)})
    assert report["n_filled"] == 400 and report["n_stretches"] == 400 and len(report["intervals_s"]) == 200
    assert report["intervals_s"][:2] == [[0.045, 0.055], [0.545, 0.555]]
    assert filled_warning(report).endswith(" and 397 more.")
