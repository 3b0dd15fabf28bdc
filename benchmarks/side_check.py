"""How often the wrong-side warning fires (docs/method.md, "The wrong leg"): simulated athletes
calibrated with still + AA once with their own side and once with the other, all five motions,
both methods. It should fire on every wrong-side run and on no right-side run.

    python benchmarks/side_check.py [--athletes 10] [--first-seed 101]
"""

from __future__ import annotations

import argparse

from kneetrack.calibration import calibrate
from kneetrack.pipeline import process
from kneetrack.simulate import random_athlete, simulate_session

MOTIONS = ("walking", "jogging", "running", "squats", "jumps")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--athletes", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=101)
    args = ap.parse_args()
    fired: dict[tuple[str, str, str], list[bool]] = {}
    for i in range(args.athletes):
        seed = args.first_seed + i
        ath = random_athlete(seed, side="right" if i % 2 == 0 else "left")
        ses = simulate_session(ath, seed=seed)
        other = "left" if ath.side == "right" else "right"
        cals = {"own side": calibrate(ses["still"].recording, ses["aa"].recording, side=ath.side),
                "other side": calibrate(ses["still"].recording, ses["aa"].recording, side=other)}
        for m in MOTIONS:
            for method in ("fusion", "paper"):
                for label, cal in cals.items():
                    res = process(ses[m].recording, calibration=cal, method=method)
                    fired.setdefault((method, label, m), []).append(
                        any("bends the wrong way" in w for w in res.warnings))
    print(f"Wrong-side warning: {args.athletes} athletes (seeds {args.first_seed}..{args.first_seed + args.athletes - 1}), "
          "still + AA calibration with the athlete's own side and with the other.\n")
    print("| method | calibrated with | " + " | ".join(MOTIONS) + " | all |")
    print("|---|---|" + "---|" * (len(MOTIONS) + 1))
    for method in ("fusion", "paper"):
        for label in ("own side", "other side"):
            cells = [f"{sum(fired[(method, label, m)])}/{len(fired[(method, label, m)])}" for m in MOTIONS]
            total = [x for m in MOTIONS for x in fired[(method, label, m)]]
            print(f"| {method} | {label} | " + " | ".join(cells) + f" | {sum(total)}/{len(total)} |")


if __name__ == "__main__":
    main()
