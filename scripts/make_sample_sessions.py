#!/usr/bin/env python3
"""Regenerate sample_sessions/athlete-01/: one simulated athlete doing all seven motions at
500 Hz (still 10 s, aa 20 s, the other motions 20 s each), with the true knee angle.

    python scripts/make_sample_sessions.py [--out sample_sessions] [--seed 1]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from kneetrack.cli.simulate import write_session
from kneetrack.simulate import random_athlete

RATE_HZ = 500.0
DURATIONS_S = {"still": 10.0, "aa": 20.0, "walking": 20.0, "jogging": 20.0, "running": 20.0,
               "squats": 20.0, "jumps": 20.0}

README = """# Sample session: athlete-01 (SIMULATED)

These files are **simulated**, not a real recording. They were produced by kneetrack's
ground-truth simulator (`kneetrack.simulate`) for one simulated athlete (seed {seed},
{side} leg) with a thigh and a shank IMU, at {rate:g} Hz:

| file | motion | duration |
|---|---|---|
{rows}

* `<motion>.csv`: native kneetrack CSV (t in s; acc in m/s^2, specific force including gravity;
  gyr in rad/s; each in its sensor's own frame; each sensor mounted in a random axis-aligned
  orientation plus up to 20 deg misalignment, with bias, noise and soft-tissue vibration).
* `<motion>_truth.csv`: the true knee flexion angle `t,knee_flexion_deg` (flexion positive).
* `athlete.json`: the simulated athlete (segment lengths, sensor mounting, IMU errors).
* `events.json`: true events per motion (initial contacts, repetitions, flight phases).

Every trial starts and ends with about 1 s of quiet standing; the motion is ramped in and
out over about one cycle. `still` and `aa` are the calibration trials of Jakob et al. 2013.

Try: `kneetrack process walking.csv --still still.csv --aa aa.csv -o est.csv` and compare
`est.csv` with `walking_truth.csv` (`kneetrack evaluate`).

Regenerate (deterministic): `python scripts/make_sample_sessions.py` (from the repository root).
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "sample_sessions"))
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    folder = Path(args.out) / "athlete-01"
    athlete = random_athlete(args.seed, side="right")
    write_session(folder, athlete, args.seed, RATE_HZ, durations=DURATIONS_S)
    rows = "\n".join(f"| `{m}.csv` | {m} | {d:g} s |" for m, d in DURATIONS_S.items())
    (folder / "README.md").write_text(README.format(seed=args.seed, side=athlete.side, rate=RATE_HZ, rows=rows))
    total = sum(f.stat().st_size for f in folder.iterdir())
    print(f"{folder}: {total / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
