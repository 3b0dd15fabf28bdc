"""How much of the error at low sampling rates is the samples' timing: the simulator's gyroscope
values are the angular rate at each sample time, and the filters integrate each interval with the
trapezoid of its two rates (docs/method.md, step 1; before that they used the rate at the
interval's end, and the angle led by half a sample). This prints, per rate, the fusion method's
RMSE (still + AA, offset removed by the median) against the truth at the same instant and against
the truth shifted by the best fraction of a sample: a best shift away from 0 is a timing error.

    python benchmarks/sample_timing.py [--athletes 5] [--rates 60,100,1000] [--motion running]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from kneetrack.calibration import calibrate
from kneetrack.io.loaders import read_recording
from kneetrack.io.native_csv import write_native_csv
from kneetrack.pipeline import process
from kneetrack.simulate import as_interval_means, random_athlete, simulate_session

SHIFTS = np.linspace(-1.0, 1.0, 41)  # of a sample: the truth at t + shift / rate


def rmse_by_shift(t_s: np.ndarray, truth_deg: np.ndarray, est_deg: np.ndarray, rate_hz: float) -> np.ndarray:
    out = []
    for frac in SHIFTS:
        e = (est_deg - np.interp(t_s + frac / rate_hz, t_s, truth_deg))[5:-5]
        out.append(np.sqrt(np.mean((e - np.median(e)) ** 2)))
    return np.array(out)


def _row(label: str, curves: list[np.ndarray], best: list[float]) -> str:
    mean = np.mean(curves, axis=0)
    zero = mean[np.argmin(np.abs(SHIFTS))]
    return (f"| {label} | {zero:.2f} | {SHIFTS[np.argmin(mean)]:+.2f} ({min(best):+.2f} to {max(best):+.2f}) | "
            f"{mean.min():.2f} |")


def _athlete_session(i: int, first_seed: int, motion: str, rate_hz: float):
    seed = first_seed + i
    ath = random_athlete(seed, side="right" if i % 2 == 0 else "left")
    ses = simulate_session(ath, seed=seed, durations={motion: 30.0}, sampling_rate_hz=rate_hz)
    return ses, calibrate(ses["still"].recording, ses["aa"].recording, side=ath.side)


def interval_mean_rows(args, tmp: Path) -> list[str]:
    """Xsens-like sensors: the 1000 Hz simulation exported at 50 and 100 Hz as interval means
    (kneetrack.simulate.as_interval_means), written as a native CSV and read through
    ``read_recording`` with ``--columns timing=interval``, and (wrongly) as samples."""
    rates = (50, 100)
    out = {(rate, timing): ([], []) for rate in rates for timing in ("interval", "samples")}
    for i in range(args.athletes):
        ses, cal = _athlete_session(i, args.first_seed, args.motion, 1000.0)  # once per athlete, both rates
        tr = ses[args.motion]
        for rate in rates:
            coarse = as_interval_means(tr.recording, 1000 // rate)
            path = tmp / f"interval_means_{rate}_{i}.csv"
            write_native_csv(coarse, path)
            truth = np.interp(coarse.t_s, tr.t_s, tr.knee_flexion_deg)
            for timing in ("interval", "samples"):
                rec, _ = read_recording(path, columns=f"timing={timing}")
                c = rmse_by_shift(coarse.t_s, truth, process(rec, calibration=cal).knee_flexion_deg, rate)
                curves, best = out[(rate, timing)]
                curves.append(c)
                best.append(SHIFTS[np.argmin(c)])
    return [_row(f"{rate}, read as {timing}", *out[(rate, timing)]) for rate, timing in out]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--athletes", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=101)
    ap.add_argument("--rates", default="60,100,1000")
    ap.add_argument("--motion", default="running")
    args = ap.parse_args()
    print(f"Fusion with still + AA, {args.motion}, {args.athletes} simulated athletes (seeds {args.first_seed}.."
          f"{args.first_seed + args.athletes - 1}), 30 s; RMSE with the offset (median) removed, against the truth at "
          "the sample time and at the best shift (mean over the athletes).\n")
    print("| rate Hz | RMSE° at the sample time | best shift, samples (range) | RMSE° at that shift |")
    print("|---|---|---|---|")
    for rate in (float(r) for r in args.rates.split(",")):
        curves, best = [], []
        for i in range(args.athletes):
            ses, cal = _athlete_session(i, args.first_seed, args.motion, rate)
            tr = ses[args.motion]
            c = rmse_by_shift(tr.t_s, tr.knee_flexion_deg, process(tr.recording, calibration=cal).knee_flexion_deg, rate)
            curves.append(c)
            best.append(SHIFTS[np.argmin(c)])
        print(_row(f"{rate:g}", curves, best))
    print("\nXsens-like sensors (each value the mean over the interval before its time stamp): the same 1000 Hz\n"
          "simulations exported at 50 and 100 Hz as interval means, written as native CSV files and read with\n"
          "--columns timing=interval, and as samples (the mistake that marking Xsens files avoids: the angle then\n"
          "runs half a sample late; the filters' trapezoid suits samples only).\n")
    print("| rate Hz, reading | RMSE° at the sample time | best shift, samples (range) | RMSE° at that shift |")
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="kt-timing-") as tmp:
        print("\n".join(interval_mean_rows(args, Path(tmp))))


if __name__ == "__main__":
    main()
