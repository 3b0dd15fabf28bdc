"""Bouts found by themselves (kneetrack.bouts) against the truth: the simulator's continuous
treadmill session (still, AA, walking, jogging, running, squats, jumps, with pauses; fusion
calibrated from the still + AA inside it) for several athletes, and the real walks in
../shared/data where present. Deterministic: prints markdown tables (docs/accuracy.md, "Bouts").

    python benchmarks/bouts_simulator.py [--athletes 10] [--first-seed 0] [--rate 100] [--hard]

--hard: athletes whose sensors turn on the skin (soft-tissue rotation, scale 1) and whose gyro
biases moved since the calibration and drift (with_gyro_bias_drift's defaults).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "backend"))

from kneetrack import bouts  # noqa: E402
from kneetrack.pipeline import process  # noqa: E402
from kneetrack.simulate.treadmill import simulate_treadmill_session  # noqa: E402


def simulated(n: int, first: int, rate_hz: float, hard: bool = False) -> None:
    from kneetrack.simulate import random_athlete, with_gyro_bias_drift, with_soft_tissue_rotation

    errors: dict[str, list[float]] = {}
    right = total = sessions_right = 0
    for seed in range(first, first + n):
        athlete = random_athlete(seed)
        if hard:
            athlete = with_gyro_bias_drift(with_soft_tissue_rotation(athlete, seed, 1.0), seed)
        trial, truth = simulate_treadmill_session(athlete=athlete, seed=seed, sampling_rate_hz=rate_hz)
        res = process(trial.recording, params={"calibration": "auto"})
        found = bouts.find_bouts(bouts.from_recording(trial.recording, res.t_s, res.knee_flexion_deg))
        labels_ok = [(b["activity"], b["pace"]) for b in found] == [(b.activity, b.pace) for b in truth]
        sessions_right += labels_ok
        total += len(truth)
        if not labels_ok:
            continue
        right += len(truth)
        for got, want in zip(found, truth):
            if want.motion in ("still",):
                continue
            key = want.motion if want.activity != "standing" else "standing"
            errors.setdefault(key, []).extend([abs(got["t_start_s"] - want.t_start_s), abs(got["t_end_s"] - want.t_end_s)])
    what = ", soft-tissue rotation and moving gyro biases" if hard else ""
    print(f"Simulator{what}, {n} athletes (seeds {first}-{first + n - 1}), {rate_hz:g} Hz: {sessions_right}/{n} sessions with "
          f"every bout's activity right ({right}/{total} bouts)\n")
    print("| bout | boundaries | mean error (s) | worst (s) |")
    print("|---|---|---|---|")
    for key in ("aa", "walking", "jogging", "running", "squats", "jumps", "standing"):
        e = np.asarray(errors.get(key, []))
        if len(e):
            print(f"| {key} | {len(e)} | {e.mean():.2f} | {e.max():.2f} |")
    allerr = np.concatenate([np.asarray(v) for v in errors.values()]) if errors else np.zeros(0)
    if len(allerr):
        print(f"| all | {len(allerr)} | {allerr.mean():.2f} | {allerr.max():.2f} |")


def real() -> None:
    from kneetrack.io.loaders import read_recording

    base = next((Path(p) / "data" for p in (REPO.parent / "shared", Path("/work/shared")) if (Path(p) / "data").is_dir()),
                None)
    if base is None:
        print("\n(../shared/data is not present: no real recordings)")
        return
    s02 = "real/gaittoolbox-S02-walk/S02-Trial-Walk-1-000_{}.txt"
    cases = {"gaittoolbox S02, right": (s02.format("00B40C3C"), s02.format("00B40C35"), "right"),
             "gaittoolbox S02, left": (s02.format("00B40C45"), s02.format("00B40BA5"), "left"),
             "scikit-kinematics walking": ("unlabelled/scikit-kinematics-walking/walking_xsens_upperLeg.txt",
                                           "unlabelled/scikit-kinematics-walking/walking_xsens_lowerLeg.txt", "right"),
             "imt knee_tracking1": ("unlabelled/imt-knee_tracking1/femur.csv", "unlabelled/imt-knee_tracking1/tibia.csv",
                                    "right"),
             "imt knee_tracking2": ("unlabelled/imt-knee_tracking2/femur.csv", "unlabelled/imt-knee_tracking2/tibia.csv",
                                    "right")}
    print("\n| real recording | bouts found (activity start-end s, strides) |")
    print("|---|---|")
    for name, (thigh, shank, side) in cases.items():
        rec, _ = read_recording(thigh=str(base / thigh), shank=str(base / shank), side=side)
        res = process(rec)
        found = bouts.find_bouts(bouts.from_recording(rec, res.t_s, res.knee_flexion_deg))
        text = ", ".join(f"{b['activity']} {b['t_start_s']:.1f}-{b['t_end_s']:.1f}"
                         + (f" ({b['n_cycles']})" if b["n_cycles"] else "") for b in found)
        print(f"| {name} | {text} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--athletes", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--hard", action="store_true", help="soft-tissue rotation and moving gyro biases")
    args = ap.parse_args()
    simulated(args.athletes, args.first_seed, args.rate, args.hard)
    if not args.hard:
        real()


if __name__ == "__main__":
    main()
