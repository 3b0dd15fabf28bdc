"""Accuracy on the simulator: per motion RMSE and Pearson r against the true knee angle.

    python benchmarks/accuracy_simulated.py [--athletes 5] [--rate 1000] [--duration 30] [--start-in-motion S]
                                            [--bias-drift OFFSET DRIFT] [--table S] [--tissue-rotation SCALE]
                                            [--fusion-param NAME=VALUE ...] [--drills]

For each simulated athlete (seeds 101, 102, ...) it simulates still (10 s), AA (20 s) and the
five motions, then scores three estimators: the paper's method with still+AA calibration,
the fusion method with still+AA calibration, and the fusion method calibrated from the
motion alone. Scores as in the paper (section 3.4): RMSE after the offset alignment (mean
of the minima) and Pearson r over consecutive 10 s windows, averaged; plus the absolute
RMSE (no offset removed) over the whole trial. Prints a Markdown table (the README's).
``--drills``: the simulator's drills (figures of eight, high knees, jumping jacks, side hops)
instead of the five motions, with the same still and AA calibration trials.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict

import numpy as np

from kneetrack.calibration import calibrate
from kneetrack.estimators.fusion import FusionParams
from kneetrack.evaluation import compare, windowed
from kneetrack.pipeline import process
from kneetrack.simulate import (
    DRILLS,
    random_athlete,
    simulate_session,
    simulate_trial,
    with_gyro_bias_drift,
    with_soft_tissue_rotation,
    with_table_end,
    with_table_start,
)

MOTIONS = ("walking", "jogging", "running", "squats", "jumps")
METHODS = ("paper", "fusion", "fusion-motion")
TABLE_STRAP_S = 2.0  # --table: seconds of strapping the sensors on (and of taking them off)


def score(t_s, truth_deg, est_deg):
    w = windowed(t_s, est_deg, t_s, truth_deg, window_s=10.0, align_time=False)
    whole = compare(t_s, est_deg, t_s, truth_deg, align_time=False)
    return (np.mean([x["rmse_offset_aligned_deg"] for x in w]), np.mean([x["pearson_r"] for x in w]),
            whole["rmse_deg"])


def _fusion_params(items: list[str]) -> dict:
    """["name=value", ...] -> FusionParams overrides, typed like the field's default."""
    defaults = asdict(FusionParams())
    out = {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in defaults:
            raise SystemExit(f"--fusion-param: no FusionParams field {name!r}; fields: {', '.join(defaults)}")
        kind = type(defaults[name])
        out[name] = value.strip().lower() in ("1", "true", "yes") if kind is bool else kind(value)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--athletes", type=int, default=5)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--first-seed", type=int, default=101)
    ap.add_argument("--start-in-motion", type=float, default=0.0, metavar="S",
                    help="drop each trial's first S seconds, so that it starts mid-motion (default 0)")
    ap.add_argument("--bias-drift", type=float, nargs=2, default=None, metavar=("OFFSET", "DRIFT"),
                    help="gyro biases of the motion trials moved by up to OFFSET deg/s since the calibration "
                         "trials and drifting by up to DRIFT deg/s per minute (default: constant biases)")
    ap.add_argument("--table", type=float, default=0.0, metavar="S",
                    help="each motion trial recorded from S seconds of the sensors lying on a table and 2 s of "
                         "strapping them on, to 2 s of taking them off and S s on the table again (scored while "
                         "they are on the leg; default 0: none)")
    ap.add_argument("--tissue-rotation", type=float, default=0.0, metavar="SCALE",
                    help="rotational soft-tissue artefacts of the simulator (kneetrack simulate --tissue-rotation): "
                         "1 typical, 0 none (default)")
    ap.add_argument("--fusion-param", action="append", default=[], metavar="NAME=VALUE",
                    help="a kneetrack.estimators.fusion.FusionParams field for both fusion runs, e.g. "
                         "motion_bias_with_known_bias=false (repeatable)")
    ap.add_argument("--drills", action="store_true",
                    help="score the drills (figure_eight, high_knees, jumping_jacks, side_hops) instead of the five motions")
    args = ap.parse_args()
    motions = DRILLS if args.drills else MOTIONS
    if args.table and args.start_in_motion:
        ap.error("--table and --start-in-motion describe different recordings; give one of them.")
    fusion = {"fusion": _fusion_params(args.fusion_param)} if args.fusion_param else None
    res = {(m, k): [] for m in motions for k in METHODS}
    t0 = time.time()
    for i in range(args.athletes):
        seed = args.first_seed + i
        ath = with_soft_tissue_rotation(random_athlete(seed, side="right" if i % 2 == 0 else "left"), seed,
                                        args.tissue_rotation)
        durations = {m: args.duration for m in motions} | {"still": 10.0, "aa": 20.0}
        if args.drills:  # the session's still and AA trials (the same seeds), then the drills
            ses = {m: simulate_trial(m, durations[m], args.rate, ath, seed) for m in ("still", "aa") + motions}
        else:
            ses = simulate_session(ath, seed=seed, durations=durations, sampling_rate_hz=args.rate)
        cal = calibrate(ses["still"].recording, ses["aa"].recording, side=ath.side)
        trials = ses
        if args.bias_drift:  # the motion trials again, later in the session, with moved biases
            later = with_gyro_bias_drift(ath, seed, *args.bias_drift)
            trials = {m: simulate_trial(m, durations[m], args.rate, later, seed) for m in motions}
        for m in motions:
            tr = trials[m]
            keep = tr.t_s >= args.start_in_motion  # from then on: a logger started while the athlete moved
            rec = tr.recording.take(keep)
            t, truth = tr.t_s[keep], tr.knee_flexion_deg[keep]
            on = slice(None)
            if args.table:  # the whole file is processed; scored while the sensors are on the leg
                tr = with_table_end(with_table_start(tr, args.table, TABLE_STRAP_S, seed), args.table, TABLE_STRAP_S, seed)
                rec, on = tr.recording, ~np.isnan(tr.knee_flexion_deg)
                t, truth = tr.t_s[on], tr.knee_flexion_deg[on]
            for k, kw in (("paper", {"calibration": cal, "method": "paper"}), ("fusion", {"calibration": cal, "params": fusion}),
                          ("fusion-motion", {"params": fusion})):
                res[(m, k)].append(score(t, truth, process(rec, **kw).knee_flexion_deg[on]))
    print(("Simulator drills: " if args.drills else "Simulator: ") + f"{args.athletes} athletes (seeds {args.first_seed}..{args.first_seed + args.athletes - 1}, "
          f"alternating right/left legs), {args.rate:.0f} Hz, {args.duration:.0f} s trials"
          + (f" from {args.start_in_motion:g} s on (starting mid-motion)" if args.start_in_motion else "")
          + (f", gyro biases moved by up to {args.bias_drift[0]:g} deg/s since calibration and drifting up to "
             f"{args.bias_drift[1]:g} deg/s per minute" if args.bias_drift else "")
          + (f", {args.table:g} s of the sensors on a table and {TABLE_STRAP_S:g} s of strapping them on before "
             "each trial, and the same backwards after it" if args.table else "")
          + (f", rotational soft-tissue artefacts at scale {args.tissue_rotation:g}" if args.tissue_rotation else "")
          + (f", fusion parameters {', '.join(args.fusion_param)}" if args.fusion_param else "") + "; "
          f"RMSE offset-aligned and r over 10 s windows, absolute RMSE over the trial. ({time.time() - t0:.0f} s)\n")
    head = "| motion | " + " | ".join(f"{k} RMSE° | {k} r | {k} abs° " for k in METHODS) + "|"
    print(head)
    print("|" + "---|" * (1 + 3 * len(METHODS)))
    means = {k: [] for k in METHODS}
    for m in motions:
        cells = []
        for k in METHODS:
            a = np.array(res[(m, k)])
            means[k].append(a.mean(0))
            cells.append(f"{a[:, 0].mean():.2f} | {a[:, 1].mean():.4f} | {a[:, 2].mean():.2f}")
        print(f"| {m} | " + " | ".join(cells) + " |")
    cells = []
    for k in METHODS:
        a = np.array(means[k])
        cells.append(f"**{a[:, 0].mean():.2f}** | **{a[:, 1].mean():.4f}** | **{a[:, 2].mean():.2f}**")
    print("| **mean** | " + " | ".join(cells) + " |")
    worst = {k: max(np.array(res[(m, k)])[:, 0].mean() for m in motions) for k in METHODS}
    print("\nworst motion, offset-aligned RMSE: " + ", ".join(f"{k} {v:.2f}°" for k, v in worst.items()))


if __name__ == "__main__":
    main()
