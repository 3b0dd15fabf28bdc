"""Whole-process speed of ``kneetrack process`` on a 10-minute 1000 Hz native CSV, side by
side with the baseline the issue names: a Python process that reads the same file with
pandas and runs VQF's C++ filter on both segments.

    python benchmarks/process_speed.py [--minutes 10] [--repeats 3]

All are run as fresh processes (interpreter start-up and imports included), round by round
(the three back to back, in a rotating order); the median wall time of each is reported, and
its ratio to the baseline within each round (median and range over the rounds).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BASELINE = r"""
import sys, numpy as np, pandas as pd
from vqf import VQF
df = pd.read_csv(sys.argv[1])
for seg in ("thigh", "shank"):
    gyr = np.ascontiguousarray(df[[f"{seg}_gyr_x", f"{seg}_gyr_y", f"{seg}_gyr_z"]].to_numpy())
    acc = np.ascontiguousarray(df[[f"{seg}_acc_x", f"{seg}_acc_y", f"{seg}_acc_z"]].to_numpy())
    VQF(0.001).updateBatch(gyr, acc)
"""


def timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _bytecode_state() -> str:
    """Whether kneetrack's modules have up-to-date .pyc files: an editable install writes none,
    and with PYTHONDONTWRITEBYTECODE set every run compiles them again (scripts/_env.sh compiles them)."""
    import importlib.util
    import os

    import kneetrack

    root = Path(kneetrack.__file__).parent
    sources = list(root.rglob("*.py"))
    cached = sum(1 for f in sources if os.path.exists(importlib.util.cache_from_source(str(f)))
                 and os.path.getmtime(importlib.util.cache_from_source(str(f))) >= os.path.getmtime(f))
    return f"{cached} of {len(sources)} modules cached"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="kt-speed-"))
    trial = tmp / "trial.csv"
    print(f"simulating {args.minutes:g} min of running at 1000 Hz ...", flush=True)
    subprocess.run([sys.executable, "-m", "kneetrack.cli", "simulate", "--motion", "running", "--duration",
                    str(args.minutes * 60), "--seed", "7", "-o", str(trial)], check=True)
    print(f"file: {trial.stat().st_size / 1e6:.0f} MB")
    print(f"kneetrack's bytecode: {_bytecode_state()}")
    for motion in ("still", "aa"):  # the same athlete's calibration trials
        subprocess.run([sys.executable, "-m", "kneetrack.cli", "simulate", "--motion", motion, "--athlete-seed", "7",
                        "--seed", "8", "-o", str(tmp / f"{motion}.csv")], check=True, stdout=subprocess.DEVNULL)
    runs = {
        "kneetrack process, calibration from the motion": [
            sys.executable, "-m", "kneetrack.cli", "process", str(trial), "-o", str(tmp / "out.csv")],
        "kneetrack process --still --aa (10 s + 20 s files)": [
            sys.executable, "-m", "kneetrack.cli", "process", str(trial), "--still", str(tmp / "still.csv"),
            "--aa", str(tmp / "aa.csv"), "-o", str(tmp / "out2.csv")],
        "baseline: pandas read_csv + VQF C++ on both segments": [sys.executable, "-c", BASELINE, str(trial)],
    }
    for cmd in runs.values():  # warm the OS file cache
        timed(cmd)
    times = {k: [] for k in runs}
    base_key = "baseline: pandas read_csv + VQF C++ on both segments"
    for i in range(args.repeats):  # each round runs all three back to back, in a rotating order
        keys = list(runs)
        for k in keys[i % 3:] + keys[: i % 3]:
            times[k].append(timed(runs[k]))
    med = {k: statistics.median(v) for k, v in times.items()}
    # the ratio within each round, so a machine that speeds up or slows down over the minutes
    # of the benchmark does not bias it; its median, and its range over the rounds
    ratios = {k: sorted(t / b for t, b in zip(v, times[base_key])) for k, v in times.items()}
    print(f"| run (whole process, median of {args.repeats}) | wall s | ratio to baseline (median of rounds) | range |")
    print("|---|---|---|---|")
    for k, v in med.items():
        r = ratios[k]
        print(f"| {k} | {v:.2f} | {statistics.median(r):.2f} | {r[0]:.2f}–{r[-1]:.2f} |")

if __name__ == "__main__":
    main()
