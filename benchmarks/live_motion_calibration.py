"""Live without still/AA: how soon the calibration from the first seconds of motion is found,
and what it costs in accuracy against calibrating from the whole trial.

    python benchmarks/live_motion_calibration.py [--athletes 5] [--rate 1000] [--shared ../shared]

As the live session does (phase ``motion``): from the start of each trial, one attempt per
second of stream (``kneetrack.estimators.fusion.early_calibration.try_early_calibration``) until one is
accepted; the whole trial is then processed with that calibration (what a live viewer sees,
from the request on). Beside it: the same trial calibrated from all of its motion afterwards
(``kneetrack process`` with no calibration files). Simulator: the athletes of
accuracy_simulated.py (seeds 101, ...), 30 s trials, scored as there (offset-aligned RMSE over
10 s windows, absolute RMSE over the trial). Real: the gaittoolbox S02 walk, where ../shared
is present, scored as accuracy_real.py scores it; and the real pairs without a reference, as
the difference from the whole-trial calibration.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from kneetrack.estimators.fusion.early_calibration import EarlyCalibrationLimits, try_early_calibration
from kneetrack.evaluation import compare, windowed
from kneetrack.pipeline import process
from kneetrack.recording import Recording
from kneetrack.simulate import random_athlete, simulate_trial

MOTIONS = ("walking", "jogging", "running", "squats", "jumps")
ATTEMPT_EVERY_S = 1.0  # as the live session (MOTION_ATTEMPT_INTERVAL_S)


def early(rec: Recording):
    """-> (calibration, stream seconds until it was accepted), or (None, None)."""
    t0, limits, previous = float(rec.t_s[0]), EarlyCalibrationLimits(), None
    for t_end in np.arange(t0 + ATTEMPT_EVERY_S, float(rec.t_s[-1]) + 1e-9, ATTEMPT_EVERY_S):
        status = try_early_calibration(rec.take(rec.t_s <= t_end), limits, previous)
        if status.calibration is not None:
            return status.calibration, float(t_end - t0)
        if status.give_up:
            break
        previous = status.reference_for_next(previous, limits)
    return None, None


def score_sim(t_s, truth_deg, est_deg) -> tuple[float, float]:
    w = windowed(t_s, est_deg, t_s, truth_deg, window_s=10.0, align_time=False)
    return (float(np.mean([x["rmse_offset_aligned_deg"] for x in w])),
            compare(t_s, est_deg, t_s, truth_deg, align_time=False)["rmse_deg"])


def simulator(n_athletes: int, rate_hz: float, first_seed: int) -> None:
    rows = {m: [] for m in MOTIONS}
    for seed in range(first_seed, first_seed + n_athletes):
        athlete = random_athlete(seed)
        for motion in MOTIONS:
            trial = simulate_trial(motion, 30.0, rate_hz, athlete, seed)
            rec, truth = trial.recording, trial.knee_flexion_deg
            cal, after_s = early(rec)
            whole = score_sim(rec.t_s, truth, process(rec).knee_flexion_deg)
            if cal is None:
                rows[motion].append((np.nan, np.nan, np.nan, *whole))
                continue
            live = score_sim(rec.t_s, truth, process(rec, calibration=cal).knee_flexion_deg)
            rows[motion].append((after_s, *live, *whole))
    print(f"Simulator: {n_athletes} athletes (seeds {first_seed}-{first_seed + n_athletes - 1}), 30 s trials at "
          f"{rate_hz:g} Hz, calibrated live from the first seconds of motion vs from the whole trial.\n")
    print("| motion | live: calibrated after (s, mean / max) | not calibrated | live offset-aligned RMSE° | "
          "live absolute RMSE° | whole-trial offset-aligned RMSE° | whole-trial absolute RMSE° |")
    print("|---|---|---|---|---|---|---|")
    allrows = []
    for motion in MOTIONS:
        a = np.array(rows[motion], float)
        allrows.append(a)
        ok = ~np.isnan(a[:, 0])
        print(f"| {motion} | {np.mean(a[ok, 0]):.1f} / {np.max(a[ok, 0]):.0f} | {int((~ok).sum())} | "
              f"{np.mean(a[ok, 1]):.2f} | {np.mean(a[ok, 2]):.2f} | {np.mean(a[:, 3]):.2f} | {np.mean(a[:, 4]):.2f} |")
    a = np.vstack(allrows)
    ok = ~np.isnan(a[:, 0])
    print(f"| **mean** | **{np.mean(a[ok, 0]):.1f} / {np.max(a[ok, 0]):.0f}** | **{int((~ok).sum())}** | "
          f"**{np.mean(a[ok, 1]):.2f}** | **{np.mean(a[ok, 2]):.2f}** | **{np.mean(a[:, 3]):.2f}** | "
          f"**{np.mean(a[:, 4]):.2f}** |")


def real(shared: Path) -> None:
    import pandas as pd

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from accuracy_real import PAIRS
    from kneetrack.io.loaders import read_recording

    d = shared / "data" / "real" / "gaittoolbox-S02-walk"
    if not d.is_dir():
        print(f"\n(real data: {d} not found, skipped)")
        return
    ref = pd.read_csv(d / "reference.csv")
    print("\nReal: gaittoolbox S02 walk (11 s standing, then walking), Vicon reference.\n")
    print("| leg | shank sensor | live: calibrated after (s of stream) | live offset-aligned RMSE° | live r | "
          "whole-trial offset-aligned RMSE° |")
    print("|---|---|---|---|---|---|")
    for side, th, sh, where in PAIRS:
        rec, _ = read_recording(thigh=str(d / f"S02-Trial-Walk-1-000_{th}.txt"),
                                shank=str(d / f"S02-Trial-Walk-1-000_{sh}.txt"), side=side)
        col = ref[f"knee_flexion_{side}_deg"].to_numpy()
        cal, after_s = early(rec)
        whole = process(rec)
        m_w = compare(whole.t_s, whole.knee_flexion_deg, ref["t_s"].to_numpy(), col)
        if cal is None:
            print(f"| {side} | {where} | not calibrated | | | {m_w['rmse_offset_aligned_deg']:.2f} |")
            continue
        live = process(rec, calibration=cal)
        m = compare(live.t_s, live.knee_flexion_deg, ref["t_s"].to_numpy(), col)
        print(f"| {side} | {where} | {after_s:.0f} | {m['rmse_offset_aligned_deg']:.2f} | {m['pearson_r']:.4f} | "
              f"{m_w['rmse_offset_aligned_deg']:.2f} |")


UNLABELLED = (  # name, thigh, shank (paths under ../shared/data)
    ("scikit-kinematics walk (Xsens, 120 Hz)", "unlabelled/scikit-kinematics-walking/walking_xsens_upperLeg.txt",
     "unlabelled/scikit-kinematics-walking/walking_xsens_lowerLeg.txt"),
    ("imt knee_tracking1 (Movella DOT, 60 Hz)", "unlabelled/imt-knee_tracking1/femur.csv",
     "unlabelled/imt-knee_tracking1/tibia.csv"),
    ("imt knee_tracking2 (Movella DOT, 60 Hz)", "unlabelled/imt-knee_tracking2/femur.csv",
     "unlabelled/imt-knee_tracking2/tibia.csv"),
    ("opensim MTw pair (placement undocumented)", "formats/xsens_mtmanager_txt/MT_012005D6_031-000_00B4227B.txt",
     "formats/xsens_mtmanager_txt/MT_012005D6_031-000_00B421AF.txt"),
)


def unlabelled(shared: Path) -> None:
    """Real pairs without a reference: how far the live angle is from the whole-trial one."""
    from kneetrack.io.loaders import read_recording

    d = shared / "data"
    if not (d / "unlabelled").is_dir():
        return
    print("\nReal, no reference: the live angle minus the whole-trial-calibrated angle.\n")
    print("| recording | length s | live: calibrated after (s of stream) | difference SD° (mean removed) | "
          "max \\|difference − mean\\|° |")
    print("|---|---|---|---|---|")
    for name, th, sh in UNLABELLED:
        rec, _ = read_recording(thigh=str(d / th), shank=str(d / sh), side="right")
        cal, after_s = early(rec)
        length = float(rec.t_s[-1] - rec.t_s[0])
        if cal is None:
            print(f"| {name} | {length:.0f} | not calibrated (asks for still/AA) | | |")
            continue
        diff = process(rec, calibration=cal).knee_flexion_deg - process(rec).knee_flexion_deg
        diff -= diff.mean()
        print(f"| {name} | {length:.0f} | {after_s:.0f} | {diff.std():.2f} | {np.abs(diff).max():.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parents[1]
    ap.add_argument("--athletes", type=int, default=5)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--first-seed", type=int, default=101)
    ap.add_argument("--shared", default=str(here.parent / "shared"))
    args = ap.parse_args()
    simulator(args.athletes, args.rate, args.first_seed)
    real(Path(args.shared))
    unlabelled(Path(args.shared))


if __name__ == "__main__":
    main()
