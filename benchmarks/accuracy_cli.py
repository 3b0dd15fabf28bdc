"""Accuracy through the command line, as a user runs it: ``kneetrack simulate --session`` writes
each athlete's files, ``kneetrack process`` computes every trial's angle (with ``--still``/``--aa``,
and from the motion alone), and the written CSVs are scored against the written truth, as in
``accuracy_simulated.py`` (RMSE after the paper's offset alignment and r over 10 s windows,
absolute RMSE over the trial). It also counts the runs that printed a warning: these are
correct inputs, so every warning is a false alarm.

    python benchmarks/accuracy_cli.py [--athletes 10] [--first-seed 601] [--mounting arbitrary] [--rate 1000]
                                      [--tissue-rotation SCALE]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from kneetrack.io.native_csv import read_angle_csv

sys.path.insert(0, str(Path(__file__).parent))
from accuracy_simulated import MOTIONS, score

KT = [sys.executable, "-m", "kneetrack.cli"]
METHODS = ("fusion", "fusion-motion")


def athlete(seed: int, side: str, mounting: str, rate: float, root: Path, tissue: float = 0.0) -> dict:
    d = root / f"athlete-{seed}"
    subprocess.run(KT + ["simulate", "--session", str(d), "--seed", str(seed), "--side", side, "--mounting", mounting,
                         "--rate", f"{rate:g}", "--tissue-rotation", f"{tissue:g}"], check=True, capture_output=True)
    out = {}
    for m in MOTIONS:
        runs = {"fusion": ["--still", str(d / "still.csv"), "--aa", str(d / "aa.csv"), "--side", side],
                "fusion-motion": []}
        for k, extra in runs.items():
            res = subprocess.run(KT + ["process", str(d / f"{m}.csv"), *extra, "-o", str(d / f"{m}_{k}.csv")],
                                 capture_output=True, text=True)
            if res.returncode != 0:
                raise SystemExit(f"kneetrack process failed on {d / m}.csv ({k}):\n{res.stderr}")
            t, est = read_angle_csv(d / f"{m}_{k}.csv")
            _, truth = read_angle_csv(d / f"{m}_truth.csv")
            out[(m, k)] = (*score(t, truth, est), "warning:" in res.stderr)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--athletes", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=601)
    ap.add_argument("--mounting", choices=["default", "aligned", "arbitrary"], default="arbitrary")
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--tissue-rotation", type=float, default=0.0, metavar="SCALE",
                    help="rotational soft-tissue artefacts (kneetrack simulate --tissue-rotation; default 0: none)")
    args = ap.parse_args()
    seeds = range(args.first_seed, args.first_seed + args.athletes)
    with tempfile.TemporaryDirectory(prefix="kt-cli-") as tmp, ThreadPoolExecutor(2) as pool:
        per_athlete = list(pool.map(lambda i_s: athlete(i_s[1], "right" if i_s[0] % 2 == 0 else "left", args.mounting,
                                                        args.rate, Path(tmp), args.tissue_rotation), enumerate(seeds)))
    print(f"Through the CLI: {args.athletes} simulated athletes (seeds {seeds[0]}..{seeds[-1]}, alternating right/left "
          f"legs, {args.mounting} sensor orientations), {args.rate:.0f} Hz, 30 s trials"
          + (f", rotational soft-tissue artefacts at scale {args.tissue_rotation:g}" if args.tissue_rotation else "")
          + "; RMSE offset-aligned and r over "
          "10 s windows, absolute RMSE over the trial; warnings: runs that printed one (false alarms: the inputs are "
          "correct).\n")
    print("| motion | " + " | ".join(f"{k} RMSE° | {k} r | {k} abs° | {k} warnings" for k in METHODS) + " |")
    print("|" + "---|" * (1 + 4 * len(METHODS)))
    means: dict[str, list] = {k: [] for k in METHODS}
    for m in MOTIONS:
        cells = []
        for k in METHODS:
            v = np.array([a[(m, k)] for a in per_athlete], dtype=float)
            means[k].append(v.mean(0))
            cells.append(f"{v[:, 0].mean():.2f} | {v[:, 1].mean():.4f} | {v[:, 2].mean():.2f} | {int(v[:, 3].sum())}"
                         f"/{len(v)}")
        print(f"| {m} | " + " | ".join(cells) + " |")
    cells = []
    for k in METHODS:
        v = np.array(means[k])
        warned = sum(a[(m, k)][3] for a in per_athlete for m in MOTIONS)
        cells.append(f"**{v[:, 0].mean():.2f}** | **{v[:, 1].mean():.4f}** | **{v[:, 2].mean():.2f}** | "
                     f"**{warned}/{len(MOTIONS) * args.athletes}**")
    print("| **mean** | " + " | ".join(cells) + " |")
    worst = {k: max(np.mean([a[(m, k)][0] for a in per_athlete]) for m in MOTIONS) for k in METHODS}
    print("\nworst motion, offset-aligned RMSE: " + ", ".join(f"{k} {v:.2f}°" for k, v in worst.items()))


if __name__ == "__main__":
    main()
