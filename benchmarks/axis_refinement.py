"""What the refinement of the still + AA flexion axes with the trial's own hinge fit does
(docs/method.md, item 8): the fusion method with the AA axes kept (``refine_axes`` False, CLI
``--aa-axes``) and refined, on separate trials (still, AA and each motion in its own file) and
on continuous recordings (still, AA, then the five motions in one file, ``--calibration auto``),
scored per motion as in ``accuracy_simulated.py`` (RMSE after the paper's offset alignment over
10 s windows; absolute RMSE).

    python benchmarks/axis_refinement.py [--athletes 5] [--first-seed 101] [--rate 1000]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from kneetrack.calibration import calibrate
from kneetrack.pipeline import process
from kneetrack.simulate import random_athlete, simulate_session
from kneetrack.simulate.session import simulate_continuous

sys.path.insert(0, str(Path(__file__).parent))
from accuracy_simulated import MOTIONS, score


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--athletes", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=101)
    ap.add_argument("--rate", type=float, default=1000.0)
    args = ap.parse_args()
    res: dict[tuple[str, str, bool], list[tuple[float, float]]] = {}
    for i in range(args.athletes):
        seed = args.first_seed + i
        ath = random_athlete(seed, side="right" if i % 2 == 0 else "left")
        ses = simulate_session(ath, seed=seed, sampling_rate_hz=args.rate)
        cal = calibrate(ses["still"].recording, ses["aa"].recording, side=ath.side)
        cont = simulate_continuous(ath, seed=seed, sampling_rate_hz=args.rate)
        for refine in (False, True):
            for m in MOTIONS:
                tr = ses[m]
                est = process(tr.recording, calibration=cal, params={"refine_axes": refine}).knee_flexion_deg
                res.setdefault(("separate trials", m, refine), []).append(score(tr.t_s, tr.knee_flexion_deg, est)[::2])
            est = process(cont.recording, params={"calibration": "auto", "refine_axes": refine}).knee_flexion_deg
            for label, t0, t1 in cont.segments:
                if label in MOTIONS:
                    on = (cont.t_s >= t0) & (cont.t_s < t1)
                    res.setdefault(("one recording", label, refine), []).append(
                        score(cont.t_s[on], cont.knee_flexion_deg[on], est[on])[::2])
    print(f"Flexion axes from the AA-rotation, kept or refined with the trial's hinge fit: {args.athletes} athletes "
          f"(seeds {args.first_seed}..{args.first_seed + args.athletes - 1}), {args.rate:.0f} Hz; separate trials "
          "(still + AA files), and one recording per athlete with --calibration auto (still, AA, then the five "
          "motions), scored per motion.\n")
    print("| recording | motion | AA axes RMSE° | refined RMSE° | AA axes abs° | refined abs° |")
    print("|---|---|---|---|---|---|")
    for kind in ("separate trials", "one recording"):
        means = []
        for m in MOTIONS:
            kept, refined = (np.mean(res[(kind, m, r)], axis=0) for r in (False, True))
            means.append((kept, refined))
            print(f"| {kind} | {m} | {kept[0]:.2f} | {refined[0]:.2f} | {kept[1]:.2f} | {refined[1]:.2f} |")
        kept, refined = (np.mean([x[k] for x in means], axis=0) for k in (0, 1))
        print(f"| {kind} | **mean** | **{kept[0]:.2f}** | **{refined[0]:.2f}** | **{kept[1]:.2f}** | "
              f"**{refined[1]:.2f}** |")


if __name__ == "__main__":
    main()
