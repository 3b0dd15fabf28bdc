"""``kneetrack simulate --both``: bilateral recordings (four sensors) with the truth of both knees.

    kneetrack simulate --both --motion walking [--duration 30] [--limp left --limp-deg 15] -o walk.csv
                       [--truth walk_truth.csv]
    kneetrack simulate --both --session DIR [--limp right]   # still, aa (each leg in turn), the five motions
    kneetrack simulate --both --motion squats --limp right --limp-depth-deg 15 -o squats.csv  # shallower squats
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from kneetrack.errors import InputError
from kneetrack.io.bilateral import write_bilateral_angle_csv, write_bilateral_csv
from kneetrack.simulate.bilateral import BilateralTrial, bilateral_athletes, limp_info, simulate_bilateral_trial
from kneetrack.simulate.session import DEFAULT_DURATIONS_S, MOTIONS


def _write(trial: BilateralTrial, path: Path, truth: Path | None) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bilateral_csv(trial.recording, path)
    if truth is not None:
        truth.parent.mkdir(parents=True, exist_ok=True)
        write_bilateral_angle_csv(trial.t_s, trial.knee_flexion_deg["left"], trial.knee_flexion_deg["right"], truth)
    k = trial.knee_flexion_deg
    print(f"wrote {path} ({trial.motion}, both legs, {len(trial.t_s)} samples at {trial.sampling_rate_hz:g} Hz, "
          f"left knee {k['left'].min():.1f}..{k['left'].max():.1f} deg, right {k['right'].min():.1f}..{k['right'].max():.1f} deg)")


def _events_json(trial: BilateralTrial) -> dict:
    return {leg: {k: [list(v) if isinstance(v, tuple) else v for v in items] for k, items in ev.items()}
            for leg, ev in trial.events.items()}


def run_both(args: argparse.Namespace) -> int:
    if args.continuous:
        raise InputError("--both makes single trials (--motion) or sessions (--session); --continuous is one leg's.")
    if args.motion not in (None, *MOTIONS):
        raise InputError(f"--both simulates the session's motions ({', '.join(MOTIONS)}); {args.motion} is one leg's.")
    if args.tissue_rotation or args.side != "right":
        raise InputError("--both simulates both legs: drop --side and --tissue-rotation.")
    if args.limp and not args.both:
        raise InputError("--limp is for both legs: add --both.")
    seed = args.seed if args.athlete_seed is None else args.athlete_seed
    if seed < 0 or args.seed < 0:
        raise InputError("--seed and --athlete-seed must be non-negative integers.")
    depth = float(getattr(args, "limp_depth_deg", 0.0) or 0.0)
    if depth and not args.limp:
        raise InputError("--limp-depth-deg is how much shallower the limping knee squats: add --limp left or right.")
    athletes = bilateral_athletes(seed, args.mounting, args.limp, args.limp_deg, depth)
    limp = limp_info(args.limp, args.limp_deg, depth)
    if args.motion:
        if not args.output:
            raise InputError("give the output file with -o/--output (e.g. -o walk.csv).")
        duration = args.duration or DEFAULT_DURATIONS_S[args.motion]
        trial = simulate_bilateral_trial(args.motion, duration, args.rate, athletes, args.seed, limp)
        _write(trial, Path(args.output), Path(args.truth) if args.truth else None)
        return 0
    folder = Path(args.session)
    folder.mkdir(parents=True, exist_ok=True)
    events = {}
    for motion in MOTIONS:
        dur = DEFAULT_DURATIONS_S[motion] if motion in ("still", "aa") or not args.duration else args.duration
        trial = simulate_bilateral_trial(motion, dur, args.rate, athletes, args.seed, limp)
        _write(trial, folder / f"{motion}.csv", folder / f"{motion}_truth.csv")
        events[motion] = _events_json(trial)
    info = {"generator": "kneetrack simulate --both (simulated data, not a real recording)", "seed": args.seed,
            "sampling_rate_hz": args.rate, "side": "both", "limp": limp,
            "athletes": {leg: a.summary() for leg, a in athletes.items()}}
    (folder / "athlete.json").write_text(json.dumps(info, indent=1))
    (folder / "events.json").write_text(json.dumps(events, indent=1))
    print(f"wrote {folder / 'athlete.json'} and {folder / 'events.json'}")
    return 0
