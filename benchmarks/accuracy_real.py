"""Accuracy on the real recording ../shared/data/real/gaittoolbox-S02-walk (Xsens MTw, 100 Hz,
11 s standing then walking; Vicon reference over 9.5 s). Not redistributable: run where
../shared is present.

    python benchmarks/accuracy_real.py [--shared ../shared]

For each leg and each of its two shank sensors, ``kneetrack process --thigh --shank --side``
runs as a user would (fusion, calibration from the motion: the data have no still/AA trial),
and is scored against reference.csv with `kneetrack.evaluation.compare` (time offset by
cross-correlation, ~2 samples here, see the data README). Beside it: the paper's EKF and
eq. 15 run on the same motion-derived calibration (the paper's own calibration needs an
AA-rotation, which this recording lacks).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from kneetrack.estimators.fusion.motion_calibration import calibrate_from_motion
from kneetrack.evaluation import compare
from kneetrack.io.loaders import read_recording, read_sensor_file
from kneetrack.pipeline import process

PAIRS = (  # leg, thigh sensor, shank sensor, shank placement
    ("right", "00B40C3C", "00B40C35", "mid-shank"),
    ("right", "00B40C3C", "00B40C47", "near ankle"),
    ("left", "00B40C45", "00B40BA5", "mid-shank"),
    ("left", "00B40C45", "00B40C44", "near ankle"),
)


def main() -> None:
    ap = argparse.ArgumentParser()
    here = Path(__file__).resolve().parents[1]
    ap.add_argument("--shared", default=str(here.parent / "shared"))
    d = Path(ap.parse_args().shared) / "data" / "real" / "gaittoolbox-S02-walk"
    if not d.is_dir():
        sys.exit(f"{d} not found: this benchmark needs the (non-redistributable) validation data.")
    ref = pd.read_csv(d / "reference.csv")
    tmp = Path(tempfile.mkdtemp(prefix="kt-real-"))
    rows = []
    for side, th, sh, where in PAIRS:
        f_th, f_sh = d / f"S02-Trial-Walk-1-000_{th}.txt", d / f"S02-Trial-Walk-1-000_{sh}.txt"
        out = tmp / f"{side}_{sh}.csv"
        subprocess.run([sys.executable, "-m", "kneetrack.cli", "process", "--thigh", str(f_th), "--shank", str(f_sh),
                        "--side", side, "-o", str(out)], check=True)
        est = pd.read_csv(out)
        col = f"knee_flexion_{side}_deg"
        m_f = compare(est["t"].to_numpy(), est["knee_flexion_deg"].to_numpy(), ref["t_s"].to_numpy(), ref[col].to_numpy())
        rec, _ = read_recording(thigh=str(f_th), shank=str(f_sh), side=side)
        cal = calibrate_from_motion(rec)
        paper = process(rec, calibration=cal, method="paper")
        m_p = compare(paper.t_s, paper.knee_flexion_deg, ref["t_s"].to_numpy(), ref[col].to_numpy())
        rows.append((side, where, m_f, m_p, cal.quality["confidence"]))
    print("Real data: gaittoolbox S02 walking (Xsens MTw 100 Hz), Vicon reference, 9.5 s, calibration from the motion.\n")
    print("| leg | shank sensor | fusion RMSE° | fusion offset-aligned RMSE° | fusion r | paper EKF RMSE° | paper offset-aligned° | paper r | lag ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for side, where, f, p, _conf in rows:
        print(f"| {side} | {where} | {f['rmse_deg']:.2f} | {f['rmse_offset_aligned_deg']:.2f} | {f['pearson_r']:.4f} | "
              f"{p['rmse_deg']:.2f} | {p['rmse_offset_aligned_deg']:.2f} | {p['pearson_r']:.4f} | {1000 * f['time_offset_s']:.0f} |")
    f = np.array([[r[2]["rmse_deg"], r[2]["rmse_offset_aligned_deg"], r[2]["pearson_r"]] for r in rows]).mean(0)
    p = np.array([[r[3]["rmse_deg"], r[3]["rmse_offset_aligned_deg"], r[3]["pearson_r"]] for r in rows]).mean(0)
    print(f"| **mean** | | **{f[0]:.2f}** | **{f[1]:.2f}** | **{f[2]:.4f}** | **{p[0]:.2f}** | **{p[1]:.2f}** | **{p[2]:.4f}** | |")
    print("\nAgreement (kneetrack.evaluation.agreement, same alignment in time): bias, limits of agreement "
          "(Bland & Altman), RMSE with the mean difference removed, gain (slope on the reference), "
          "peak flexion error.\n")
    print("| leg | shank sensor | method | bias° | limits of agreement° | RMSE bias removed° | gain | range° (ref) | "
          "peak error° (mean abs) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for side, where, f, p, _ in rows:
        for name, m in (("fusion", f), ("paper", p)):
            lo, hi = m["limits_of_agreement_deg"]
            print(f"| {side} | {where} | {name} | {m['bias_deg']:+.2f} | {lo:+.1f} to {hi:+.1f} | "
                  f"{m['rmse_bias_removed_deg']:.2f} | {m['gain']:.3f} | {m['range_est_deg']:.1f} ({m['range_ref_deg']:.1f}) | "
                  f"{m['peak_error_deg']:+.2f} ({m['peak_abs_error_deg']:.2f}) |")
    for name, k in (("fusion", 2), ("paper", 3)):
        a = np.array([[r[k]["rmse_bias_removed_deg"], r[k]["gain"], r[k]["peak_abs_error_deg"]] for r in rows]).mean(0)
        print(f"| **mean** | | {name} | | | **{a[0]:.2f}** | **{a[1]:.3f}** | | ({a[2]:.2f}) |")
    # how far a sensor's vertical moves between two standings of one session (the threshold of
    # checks.standing_vertical_warning): the 10 s before the walk against the last 2.4 s after it
    moved = []
    for sensor in sorted({x for _, th, sh, _ in PAIRS for x in (th, sh)}):
        one = read_sensor_file(d / f"S02-Trial-Walk-1-000_{sensor}.txt")
        t = one.t_s - one.t_s[0]
        before, after = (one.acc_m_s2[m].mean(0) for m in ((t > 0.5) & (t < 10.0), (t > 22.5) & (t < 24.9)))
        moved.append(np.degrees(np.arccos(before @ after / np.linalg.norm(before) / np.linalg.norm(after))))
    print(f"\nStanding before and after the walk: each sensor's vertical {min(moved):.1f}-{max(moved):.1f} deg apart "
          f"(the standing-vertical check of a still + AA calibration warns above 10 deg).")


if __name__ == "__main__":
    main()
