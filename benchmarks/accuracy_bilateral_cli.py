"""Both knees through the command line, as the issue's judge runs it: ``kneetrack simulate --both
--session`` writes each athlete (even, and with a limp on one knee), ``kneetrack process FILE --side
both --json`` processes every gait trial calibrated from the motion and with ``--still``/``--aa`` (one
still standing, each leg's AA in turn), and the written symmetry is checked against the truth: a
limping athlete must have the swing flexion flagged, and an even athlete no metric flagged at all.
A run that fails, or finds no stride pair, counts as a miss.

    python benchmarks/accuracy_bilateral_cli.py [--athletes 4] [--first-seed 901] [--rates 100,200,1000]
                                                [--mounting arbitrary] [--limp-deg 15] [--rows]

Seeds 901 on were not looked at while building the symmetry. Per rate, calibration and motion: the
limping runs with the swing flagged and the least |swing SI| among them (Robinson et al. 1987, the
recording's value; threshold 10 %), the even runs with nothing flagged, their largest |swing SI| and
the metrics flagged on any (the truth's SI is taken in the estimate's stride windows by the same
definition, kneetrack.symmetry.window_metrics: a limp near the threshold may be below it in the truth too), the worst per-leg RMSE of the written angle against the written truth
(nothing removed), and the runs that failed or printed a warning (these are correct inputs).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from kneetrack.symmetry import symmetry_index_pct, window_metrics

KT = [sys.executable, "-m", "kneetrack.cli"]
MOTIONS = ("walking", "jogging", "running")
SWING = "peak_swing_flexion_deg"


def _athlete(seed: int, rate: float, limp: str | None, args: argparse.Namespace, root: Path) -> list[tuple]:
    d = root / f"a{seed}-{rate:g}-{limp or 'even'}"
    cmd = KT + ["simulate", "--both", "--session", str(d), "--seed", str(seed), "--rate", f"{rate:g}",
                "--mounting", args.mounting, "--duration", "20"]
    if limp:
        cmd += ["--limp", limp, "--limp-deg", f"{args.limp_deg:g}"]
    subprocess.run(cmd, check=True, capture_output=True)
    rows = []
    for motion in MOTIONS:
        truth = pd.read_csv(d / f"{motion}_truth.csv")
        for cal, extra in (("motion", []), ("still + AA", ["--still", str(d / "still.csv"), "--aa", str(d / "aa.csv")])):
            out = d / f"{motion}_{'motion' if not extra else 'still_aa'}.csv"
            res = subprocess.run(KT + ["process", str(d / f"{motion}.csv"), "--side", "both", *extra, "-o", str(out),
                                       "--json"], capture_output=True, text=True)
            if res.returncode != 0:
                rows.append((seed, rate, limp, motion, cal, None, res.stderr.strip().splitlines()[-1:]))
                continue
            est = pd.read_csv(out)
            rmse = [float(np.sqrt(np.mean((est[f"knee_flexion_{leg}_deg"] - truth[f"knee_flexion_{leg}_deg"]) ** 2)))
                    for leg in ("left", "right")]
            sym = json.loads(res.stdout)["symmetry"]
            warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")]
            if sym is None or sym["overall"] is None:
                rows.append((seed, rate, limp, motion, cal, None, ["no stride pair found", *warnings]))
                continue
            sym["truth_swing_si_pct"] = _truth_swing_si(truth, sym["pairs"])
            rows.append((seed, rate, limp, motion, cal, (rmse, sym), warnings))
    return rows


def _truth_swing_si(truth: pd.DataFrame, pairs: list[dict]) -> float:
    """The truth's swing SI in the estimate's stride windows (the same definition: window_metrics)."""
    t = truth["t"].to_numpy()
    peaks = {"left": [], "right": []}
    for q in pairs:
        for leg, w in (("left", (q["t_start_s"], q["left_t_end_s"])),
                       ("right", (q["right_t_start_s"], q["right_t_start_s"] + q["metrics"]["stride_time_s"]["right"]))):
            m = window_metrics(t, truth[f"knee_flexion_{leg}_deg"].to_numpy(), *w)
            if m:
                peaks[leg].append(m[SWING])
    return symmetry_index_pct(float(np.mean(peaks["left"])), float(np.mean(peaks["right"])))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--athletes", type=int, default=4)
    ap.add_argument("--first-seed", type=int, default=901)
    ap.add_argument("--rates", default="100,200,1000")
    ap.add_argument("--mounting", choices=["default", "aligned", "arbitrary"], default="arbitrary")
    ap.add_argument("--limp-deg", type=float, default=15.0)
    ap.add_argument("--rows", action="store_true", help="also print every run")
    args = ap.parse_args()
    rates = [float(r) for r in args.rates.split(",")]
    jobs = [(seed, rate, limp) for rate in rates for k, seed in enumerate(range(args.first_seed,
                                                                               args.first_seed + args.athletes))
            for limp in (None, "left" if k % 2 == 0 else "right")]
    with tempfile.TemporaryDirectory(prefix="kt-bilateral-cli-") as tmp, ThreadPoolExecutor(2) as pool:
        results = list(pool.map(lambda j: _athlete(*j, args, Path(tmp)), jobs))
    print(f"Simulated bilateral athletes through the CLI (seeds {args.first_seed}-{args.first_seed + args.athletes - 1}, "
          f"each even and with a limp of {args.limp_deg:g} deg less swing flexion, alternately left and right; "
          f"mounting {args.mounting}, 20 s per motion).\n")
    rows = [r for rows in results for r in rows]
    if args.rows:
        _print_rows(rows)
    print("| Hz | calibration | motion | limp: swing flagged | limp: least swing SI % (truth) | limp: flag as the truth's | "
          "even: nothing flagged | even: largest swing SI % | even: flagged | RMSE° (worst leg) | failed | "
          "runs with warnings |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    total = {"limp": [0, 0], "as_truth": [0, 0], "even": [0, 0]}
    for rate in rates:
        for cal in ("motion", "still + AA"):
            for motion in MOTIONS:
                cells, counts = _summary([r for r in rows if r[1] == rate and r[4] == cal and r[3] == motion])
                for k, (n, of) in counts.items():
                    total[k][0] += n
                    total[k][1] += of
                print(f"| {rate:g} | {cal} | {motion} | " + " | ".join(cells) + " |")
    print(f"\nLimping athletes with the swing flagged: {total['limp'][0]}/{total['limp'][1]} (as the truth's "
          f"{total['as_truth'][0]}/{total['as_truth'][1]}); even athletes with nothing flagged: "
          f"{total['even'][0]}/{total['even'][1]}.")


def _summary(sel: list[tuple]) -> tuple[list[str], dict[str, tuple[int, int]]]:
    """The summary cells of one rate, calibration and motion, and its counts (hits, runs)."""
    ok = [r for r in sel if r[5] is not None]
    limp, even = [r for r in ok if r[2]], [r for r in ok if not r[2]]
    n_limp, n_even = sum(1 for r in sel if r[2]), sum(1 for r in sel if not r[2])
    sym = {id(r): r[5][1] for r in ok}
    si = {k: abs(v["overall"]["metrics"][SWING]["si_pct"]) for k, v in sym.items()}
    flagged = {k: SWING in v["overall"]["flagged"] for k, v in sym.items()}
    truth_flag = {k: abs(v["truth_swing_si_pct"]) > v["params"]["threshold_pct"] for k, v in sym.items()}
    hits = sum(flagged[id(r)] for r in limp)
    as_truth = sum(flagged[id(r)] == truth_flag[id(r)] for r in limp)
    clean = sum(not sym[id(r)]["overall"]["flagged"] for r in even)
    least = min(limp, key=lambda r: si[id(r)], default=None)
    even_flags = sorted({m for r in even for m in sym[id(r)]["overall"]["flagged"]})
    cells = [f"{hits}/{n_limp}",
             f"{si[id(least)]:.1f} ({abs(sym[id(least)]['truth_swing_si_pct']):.1f})" if least else "-",
             f"{as_truth}/{n_limp}", f"{clean}/{n_even}",
             f"{max((si[id(r)] for r in even), default=float('nan')):.1f}", ", ".join(even_flags) or "-",
             f"{max((max(r[5][0]) for r in ok), default=float('nan')):.2f}", f"{len(sel) - len(ok)}",
             f"{sum(bool(r[6]) for r in ok)}"]
    return cells, {"limp": (hits, n_limp), "as_truth": (as_truth, n_limp), "even": (clean, n_even)}


def _print_rows(rows: list[tuple]) -> None:
    print("| athlete | Hz | limp | motion | calibration | RMSE left° | RMSE right° | pairs | swing SI % | flagged | "
          "warnings |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for seed, rate, limp, motion, cal, res, warnings in rows:
        if res is None:
            print(f"| {seed} | {rate:g} | {limp or '-'} | {motion} | {cal} | failed: {' '.join(warnings)} |")
            continue
        (rl, rr), sym = res
        ov = sym["overall"]
        print(f"| {seed} | {rate:g} | {limp or '-'} | {motion} | {cal} | {rl:.2f} | {rr:.2f} | {sym['strides']['paired']} "
              f"| {ov['metrics'][SWING]['si_pct']:+.1f} | {', '.join(ov['flagged']) or '-'} | {len(warnings)} |")
    print()


if __name__ == "__main__":
    main()
