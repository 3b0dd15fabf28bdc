"""``kneetrack simulate``: simulated thigh/shank IMU recordings with the true knee angle.

    kneetrack simulate --motion walking --duration 30 [--seed N] [--rate 1000] [--side right]
                       [--athlete-seed K] [--mounting default] [--tissue-rotation 1] -o walk.csv
                       [--truth walk_truth.csv]
    kneetrack simulate --session DIR [--seed N] [--rate R]     # all seven motions + athlete.json
    kneetrack simulate --continuous -o session.csv [--truth truth.csv] [--segments segments.json]
    kneetrack simulate --treadmill -o session.csv [--truth truth.csv] [--segments bouts.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from kneetrack.errors import InputError
from kneetrack.io.native_csv import write_angle_csv, write_native_csv
from kneetrack.simulate import (
    DRILLS,
    MOTIONS,
    SimulatedTrial,
    random_athlete,
    simulate_continuous,
    simulate_trial,
    with_soft_tissue_rotation,
)
from kneetrack.simulate.athlete import MAX_TISSUE_ROTATION_SCALE, MOUNTINGS
from kneetrack.simulate.session import DEFAULT_DURATIONS_S


def register(sub: Any) -> None:
    p = sub.add_parser(
        "simulate", help="write simulated IMU recordings with the true knee angle",
        description="Simulate a thigh and a shank IMU (native CSV) with the true knee flexion angle. "
                    "Every trial starts and ends with ~1 s of quiet standing.",
    )
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--motion", choices=MOTIONS + DRILLS,
                      help="one trial of this motion (needs -o); beyond the session's seven, the drills "
                           "figure_eight, high_knees, jumping_jacks and side_hops (30 s by default)")
    what.add_argument("--session", metavar="DIR", help="write all seven motions, their truth and athlete.json to DIR")
    what.add_argument("--continuous", action="store_true",
                      help="one recording: still, AA, then walking, jogging, running, squats, jumps (needs -o)")
    what.add_argument("--treadmill", action="store_true",
                      help="a coach's treadmill session as one recording: still, AA, then walking, jogging, running, "
                           "squats and jumps with standing pauses; its true bouts go to --segments (needs -o)")
    p.add_argument("--duration", type=float, default=None,
                   help="trial duration in s (default: still 10, aa 20, others 30; with --session or "
                        "--continuous: the duration of each motion other than still and aa)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the trial (default 0)")
    p.add_argument("--athlete-seed", type=int, default=None, help="seed of the simulated athlete (default: --seed)")
    p.add_argument("--rate", type=float, default=1000.0, help="sampling rate in Hz (default 1000)")
    p.add_argument("--side", choices=["left", "right"], default="right", help="measured leg (default right)")
    p.add_argument("--mounting", choices=MOUNTINGS, default="default",
                   help="sensor orientation on the segment: default (axis-aligned + up to 20 deg), aligned, arbitrary")
    p.add_argument("--tissue-rotation", type=float, default=0.0, metavar="SCALE",
                   help="rotational soft-tissue artefacts: the sensors turn relative to the bones with the knee "
                        "and wobble after foot strikes; 1 is the simulator's assumed typical amount (up to "
                        "2.4 deg on the thigh at 60 deg of flexion, ~1 deg wobble at a walking heel strike), "
                        "0 none (default). The truth stays the bones' angle")
    p.add_argument("--both", action="store_true",
                   help="both legs (four sensors): a native bilateral CSV and the truth of both knees "
                        "(t,knee_flexion_left_deg,knee_flexion_right_deg); with --motion or --session")
    p.add_argument("--limp", choices=["left", "right"], default=None,
                   help="--both: this knee flexes less in swing (by --limp-deg)")
    p.add_argument("--limp-deg", type=float, default=15.0, metavar="DEG",
                   help="--both --limp: how much less the limping knee flexes at its swing peak (default 15)")
    p.add_argument("--limp-depth-deg", type=float, default=0.0, metavar="DEG",
                   help="--both --limp: the limping knee also squats DEG shallower and bends DEG less on "
                        "landing from a jump (default 0: squats and jumps alike on both legs)")
    p.add_argument("-o", "--output", help="output native CSV (--motion, --continuous)")
    p.add_argument("--truth", help="also write the true angle as CSV t,knee_flexion_deg")
    p.add_argument("--segments", help="--continuous: where to write the parts' time ranges (default: segments.json "
                                      "beside the output); --treadmill: the true bouts (default: bouts.json)")
    p.set_defaults(func=run)


def _athlete(args: argparse.Namespace):
    seed = args.seed if args.athlete_seed is None else args.athlete_seed
    if seed < 0 or args.seed < 0:
        raise InputError("--seed and --athlete-seed must be non-negative integers.")
    if not 0 <= args.tissue_rotation <= MAX_TISSUE_ROTATION_SCALE:
        raise InputError(f"--tissue-rotation must be a scale between 0 (none) and {MAX_TISSUE_ROTATION_SCALE:g} "
                         f"(1: typical), got {args.tissue_rotation}.")
    return with_soft_tissue_rotation(random_athlete(seed, side=args.side, mounting=args.mounting), seed,
                                     args.tissue_rotation)


def _write_trial(trial: SimulatedTrial, path: Path, truth: Path | None) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_native_csv(trial.recording, path)
    if truth is not None:
        truth.parent.mkdir(parents=True, exist_ok=True)
        write_angle_csv(trial.t_s, trial.knee_flexion_deg, truth)
    print(f"wrote {path} ({trial.motion}, {len(trial.recording)} samples at {trial.sampling_rate_hz:g} Hz, "
          f"knee {trial.knee_flexion_deg.min():.1f}..{trial.knee_flexion_deg.max():.1f} deg)")


def _events_json(trial: SimulatedTrial) -> dict[str, Any]:
    return {k: [list(v) if isinstance(v, tuple) else v for v in items] for k, items in trial.events.items()}


def _require_output(args: argparse.Namespace) -> Path:
    if not args.output:
        raise InputError("give the output file with -o/--output (e.g. -o walk.csv).")
    return Path(args.output)


def run(args: argparse.Namespace) -> int:
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration must be a positive number of seconds, got {args.duration}.")
    if not 0 < args.rate <= 20000:
        raise InputError(f"--rate must be a sampling rate in Hz between 0 and 20000, got {args.rate}.")
    if args.both or args.limp or args.limp_depth_deg:
        from kneetrack.cli.simulate_bilateral import run_both

        return run_both(args)
    athlete = _athlete(args)
    truth = Path(args.truth) if args.truth else None
    if args.motion:
        out = _require_output(args)
        duration = args.duration or DEFAULT_DURATIONS_S.get(args.motion, 30.0)
        _write_trial(simulate_trial(args.motion, duration, args.rate, athlete, args.seed), out, truth)
        return 0
    if args.continuous:
        out = _require_output(args)
        kw = {"motion_s": args.duration} if args.duration else {}
        trial = simulate_continuous(athlete, args.seed, sampling_rate_hz=args.rate, **kw)
        _write_trial(trial, out, truth)
        seg_path = Path(args.segments) if args.segments else out.parent / "segments.json"
        seg_path.write_text(json.dumps({
            "recording": out.name,
            "segments": [{"label": s[0], "t0_s": s[1], "t1_s": s[2]} for s in trial.segments],
            "events": _events_json(trial),
        }, indent=1))
        print(f"wrote {seg_path}")
        return 0
    if args.treadmill:
        return _treadmill(args, athlete, truth)
    write_session(Path(args.session), athlete, args.seed, args.rate, args.duration)
    return 0


def _treadmill(args: argparse.Namespace, athlete, truth: Path | None) -> int:
    from dataclasses import asdict

    from kneetrack.simulate.treadmill import simulate_treadmill_session

    out = _require_output(args)
    trial, bouts = simulate_treadmill_session(athlete, args.seed, sampling_rate_hz=args.rate)
    _write_trial(trial, out, truth)
    path = Path(args.segments) if args.segments else out.parent / "bouts.json"
    path.write_text(json.dumps({"recording": out.name, "bouts": [asdict(b) for b in bouts]}, indent=1))
    print(f"wrote {path}")
    return 0


def write_session(folder: Path, athlete, seed: int, rate_hz: float, duration_s: float | None = None,
                  durations: dict[str, float] | None = None) -> None:
    """Write <motion>.csv, <motion>_truth.csv for all seven motions, athlete.json and events.json."""
    folder.mkdir(parents=True, exist_ok=True)
    events = {}
    for motion in MOTIONS:
        dur = (durations or {}).get(motion) or duration_s or DEFAULT_DURATIONS_S[motion]
        if duration_s and motion in ("still", "aa") and not (durations or {}).get(motion):
            dur = DEFAULT_DURATIONS_S[motion]
        trial = simulate_trial(motion, dur, rate_hz, athlete, seed)
        _write_trial(trial, folder / f"{motion}.csv", folder / f"{motion}_truth.csv")
        events[motion] = _events_json(trial)
    info = {"generator": "kneetrack simulate (simulated data, not a real recording)", "seed": seed,
            "sampling_rate_hz": rate_hz, "athlete": athlete.summary()}
    (folder / "athlete.json").write_text(json.dumps(info, indent=1))
    (folder / "events.json").write_text(json.dumps(events, indent=1))
    print(f"wrote {folder / 'athlete.json'} and {folder / 'events.json'}")
