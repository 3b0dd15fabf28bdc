"""The relative sign of the calibration from the motion under rotational soft tissue: how often the
angle from the motion comes out with the wrong relative sign of the two flexion axes (RMSE after the
paper's offset alignment, as in accuracy_simulated.py, above 10 deg: the wrong sign gives 12-36 deg, soft tissue alone at most ~8 deg here), how
many of those are warned as uncertain, and how many right angles get that warning for nothing.

    python benchmarks/sign_test_simulated.py [--athletes 20] [--first-seed 401] [--scales 1,2,3]

Uses only ``process`` and its warnings, so it runs on older commits too (to compare a change).
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from kneetrack.pipeline import process
from kneetrack.simulate import random_athlete, simulate_session, with_soft_tissue_rotation

sys.path.insert(0, str(Path(__file__).parent))
from accuracy_simulated import score

MOTIONS = ("walking", "jogging", "running", "squats", "jumps")
WRONG_DEG = 10.0


def athlete(args: tuple[int, float]) -> list[tuple[str, float, bool]]:
    seed, scale = args
    ath = with_soft_tissue_rotation(random_athlete(seed, side="right" if seed % 2 == 0 else "left"), seed, scale)
    ses = simulate_session(ath, seed=seed, durations={m: 30.0 for m in MOTIONS})
    out = []
    for m in MOTIONS:
        res = process(ses[m].recording)
        rmse = score(ses[m].t_s, ses[m].knee_flexion_deg, res.knee_flexion_deg)[0]
        out.append((m, float(rmse), any("uncertain" in w for w in res.warnings)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--athletes", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=401)
    ap.add_argument("--scales", default="1,2,3", help="soft-tissue scales, comma-separated (default 1,2,3)")
    args = ap.parse_args()
    scales = [float(s) for s in args.scales.split(",")]
    seeds = range(args.first_seed, args.first_seed + args.athletes)
    t0 = time.time()
    with ProcessPoolExecutor(2) as pool:
        runs = dict(zip([(s, c) for c in scales for s in seeds], pool.map(athlete, [(s, c) for c in scales for s in seeds])))
    print(f"Calibration from the motion, {args.athletes} simulated athletes (seeds {seeds[0]}..{seeds[-1]}, alternating "
          f"left/right), the five motions, 30 s at 1000 Hz, rotational soft tissue at each scale; wrong: offset-aligned "
          f"RMSE > {WRONG_DEG:g} deg (relative sign wrong). ({time.time() - t0:.0f} s)\n")
    print("| soft-tissue scale | runs | wrong | wrong, warned | wrong, unwarned | right but warned | mean RMSE° | "
          "squats RMSE° | jumps RMSE° |")
    print("|---|---|---|---|---|---|---|---|---|")
    for c in scales:
        rows = [r for s in seeds for r in runs[s, c]]
        wrong = [r for r in rows if r[1] > WRONG_DEG]
        by = {m: np.mean([r[1] for r in rows if r[0] == m]) for m in ("squats", "jumps")}
        print(f"| {c:g} | {len(rows)} | {len(wrong)} | {sum(r[2] for r in wrong)} | {sum(not r[2] for r in wrong)} | "
              f"{sum(r[2] for r in rows if r[1] <= WRONG_DEG)} | {np.mean([r[1] for r in rows]):.2f} | {by['squats']:.2f} | "
              f"{by['jumps']:.2f} |")


if __name__ == "__main__":
    main()
