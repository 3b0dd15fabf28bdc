"""Throughput of the compiled per-sample filter loops (one core, one segment).

    python benchmarks/ekf_speed.py [--samples 5000000]

The paper's EKF (numba kernel) and the fusion estimator's per-segment filter (VQF C++),
timed after a warm-up call, best of 3.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from kneetrack.estimators.paper.ekf import run_paper_ekf


def best_of(fn, n=3):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=5_000_000)
    n = ap.parse_args().samples
    rng = np.random.default_rng(0)
    acc = rng.standard_normal((n, 3)) + [0, 0, 9.81]
    gyr = 0.5 * rng.standard_normal((n, 3))
    t = np.arange(n) / 1000.0
    run_paper_ekf(acc[:100], gyr[:100], t[:100])  # compile / load from cache
    dt = best_of(lambda: run_paper_ekf(acc, gyr, t))
    print(f"paper EKF (numba, 8 states): {n / dt / 1e6:6.2f} M samples/s per segment ({dt:.3f} s for {n} samples)")
    from vqf import VQF

    def vqf_run():
        VQF(0.001, magDistRejectionEnabled=False).updateBatch(gyr, acc)

    dt = best_of(vqf_run)
    print(f"fusion per-segment filter (VQF C++): {n / dt / 1e6:6.2f} M samples/s per segment")


if __name__ == "__main__":
    main()
