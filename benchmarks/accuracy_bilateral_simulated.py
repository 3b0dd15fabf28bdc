"""Both knees on simulated bilateral athletes (``kneetrack.simulate.bilateral``): even athletes and
athletes with a limp (one knee flexing ``--limp-deg`` less in swing), walking and running, each leg
calibrated from the motion and with still + AA (one still standing, each leg's AA in turn in one
recording).

    python benchmarks/accuracy_bilateral_simulated.py [--athletes 3] [--first-seed 701] [--rate 200]

Per leg: RMSE against the truth (the bilateral pipeline runs the one-leg pipeline on each leg, so
these are one-leg figures). Symmetry (Robinson et al. 1987, right - left): the recording's SI of the
peak swing flexion from the estimate and from the truth in the same stride windows, and whether
the estimate flags it (threshold 10 %). Seeds 701 on were not looked at while building this.
"""

from __future__ import annotations

import argparse

import numpy as np

from kneetrack.bilateral_pipeline import process_bilateral
from kneetrack.simulate.bilateral import simulate_bilateral_session
from kneetrack.symmetry import symmetry_index_pct, window_metrics


def _truth_peak(t: np.ndarray, a: np.ndarray, t0: float, t1: float) -> float:
    """The truth's peak swing flexion in a stride window, by the estimate's definition."""
    return window_metrics(t, a, t0, t1)["peak_swing_flexion_deg"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--athletes", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=701)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--limp-deg", type=float, default=15.0)
    args = ap.parse_args()
    print(f"Simulated bilateral athletes (seeds {args.first_seed}-{args.first_seed + args.athletes - 1}, "
          f"{args.rate:g} Hz, 30 s per motion); a limp: {args.limp_deg:g} deg less swing flexion.\n")
    print("| athlete | limp | motion | calibration | RMSE left° | RMSE right° | pairs (strides L/R) | swing SI est % | "
          "swing SI truth % | flagged est | flagged truth | other metrics flagged |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    hits = {"limp": [0, 0], "even": [0, 0]}
    for k in range(args.athletes):
        seed = args.first_seed + k
        for limp in (None, "left" if k % 2 == 0 else "right"):
            s = simulate_bilateral_session(seed, args.rate, limp_side=limp, limp_swing_deg=args.limp_deg,
                                           motions=("still", "aa", "walking", "running"))
            for motion in ("walking", "running"):
                trial = s[motion]
                for cal_name, cal in (("motion", (None, None)), ("still + AA", (s["still"].recording, s["aa"].recording))):
                    res = process_bilateral(trial.recording, *cal)
                    rmse = [float(np.sqrt(np.mean((res.leg(leg).knee_flexion_deg - trial.knee_flexion_deg[leg]) ** 2)))
                            for leg in ("left", "right")]
                    sym = res.symmetry
                    sw = sym["overall"]["metrics"]["peak_swing_flexion_deg"]
                    tl = [_truth_peak(trial.t_s, trial.knee_flexion_deg["left"], q["t_start_s"], q["left_t_end_s"])
                          for q in sym["pairs"]]
                    tr = [_truth_peak(trial.t_s, trial.knee_flexion_deg["right"], q["right_t_start_s"],
                                      q["right_t_start_s"] + q["metrics"]["stride_time_s"]["right"]) for q in sym["pairs"]]
                    si_truth = symmetry_index_pct(float(np.mean(tl)), float(np.mean(tr)))
                    flag_truth = abs(si_truth) > sym["params"]["threshold_pct"]
                    others = [m for m in sym["overall"]["flagged"] if m != "peak_swing_flexion_deg"]
                    key = "limp" if limp else "even"
                    hits[key][0] += int(sw["flagged"] == flag_truth)
                    hits[key][1] += 1
                    n = sym["strides"]
                    print(f"| {seed} | {limp or '-'} | {motion} | {cal_name} | {rmse[0]:.2f} | {rmse[1]:.2f} | "
                          f"{n['paired']} ({n['left']}/{n['right']}) | {sw['si_pct']:+.1f} | {si_truth:+.1f} | "
                          f"{'yes' if sw['flagged'] else 'no'} | {'yes' if flag_truth else 'no'} | "
                          f"{', '.join(others) or '-'} |")
    print(f"\nSwing flag as the truth's: limping athletes {hits['limp'][0]}/{hits['limp'][1]}, "
          f"even athletes {hits['even'][0]}/{hits['even'][1]}.")


if __name__ == "__main__":
    main()
