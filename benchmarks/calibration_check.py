"""How often the calibration-mismatch warning fires (docs/method.md, item 7, "A calibration of
other sensors"): simulated athletes' trials processed with their own still + AA calibration, with
the previous athlete's (other sensors, other mountings), with thigh and shank swapped in the trial
only, and with the shank sensor turned round (180 deg about the leg) after the calibration. It
should fire on none of the own-calibration runs and, with the wrong-side and out-of-range
warnings, on every mismatched run whose angle is wrong.

    python benchmarks/calibration_check.py [--athletes 10] [--first-seed 101]
"""

from __future__ import annotations

import argparse

import numpy as np

from kneetrack.calibration import calibrate
from kneetrack.evaluation import compare
from kneetrack.pipeline import process
from kneetrack.recording import Recording
from kneetrack.simulate import random_athlete, simulate_session

MOTIONS = ("walking", "jogging", "running", "squats", "jumps")
CASES = ("own calibration", "another athlete's", "thigh and shank swapped", "shank sensor turned round")


def swapped(rec: Recording) -> Recording:
    return Recording(rec.t_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s, rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s,
                     side=rec.side, meta=rec.meta)


def shank_turned_round(rec: Recording, cal) -> Recording:
    """The shank sensor strapped on facing the other way: turned 180 deg about the segment's long
    axis (the still trial's vertical in its frame), which it then measures in turned coordinates."""
    from scipy.spatial.transform import Rotation

    flip = Rotation.from_rotvec(np.pi * cal.R_jcs_shank[2]).as_matrix()
    return Recording(rec.t_s, rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2 @ flip,
                     rec.shank_gyr_rad_s @ flip, side=rec.side, meta=rec.meta)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--athletes", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=101)
    args = ap.parse_args()
    fired: dict[tuple[str, str], list[bool]] = {}
    rmse: dict[tuple[str, bool], list[float]] = {}
    either: dict[str, list[bool]] = {}
    previous = None
    for i in range(args.athletes):
        seed = args.first_seed + i
        ath = random_athlete(seed, side="right" if i % 2 == 0 else "left")
        ses = simulate_session(ath, seed=seed)
        own = calibrate(ses["still"].recording, ses["aa"].recording, side=ath.side)
        if previous is None:  # the last athlete's calibration for the first
            last = random_athlete(args.first_seed + args.athletes - 1, side="right" if i % 2 == 0 else "left")
            ls = simulate_session(last, seed=args.first_seed + args.athletes - 1)
            previous = calibrate(ls["still"].recording, ls["aa"].recording, side=ath.side)
        other = previous
        for m in MOTIONS:
            tr = ses[m]
            for case, rec, cal in ((CASES[0], tr.recording, own), (CASES[1], tr.recording, other),
                                   (CASES[2], swapped(tr.recording), own),
                                   (CASES[3], shank_turned_round(tr.recording, own), own)):
                res = process(rec, calibration=cal)
                hit = any("does not fit this trial" in w for w in res.warnings)
                told = hit or any(k in w for w in res.warnings for k in ("bends the wrong way", "where no knee goes"))
                fired.setdefault((case, m), []).append(hit)
                either.setdefault(case, []).append(told)
                err = compare(tr.t_s, res.knee_flexion_deg, tr.t_s, tr.knee_flexion_deg, align_time=False)
                rmse.setdefault((case, told), []).append(err["rmse_offset_aligned_deg"])
        previous = own
    print(f"Calibration-mismatch warning: {args.athletes} athletes (seeds {args.first_seed}.."
          f"{args.first_seed + args.athletes - 1}), still + AA calibration: the athlete's own, the previous "
          "athlete's, and the own one with thigh and shank swapped in the trial or the shank sensor turned round.\n")
    print("Mismatch warnings per motion; then the runs told by it or by the wrong-side or out-of-range warning, and the "
          "offset-aligned RMSE of the runs told and not told (median, max).\n")
    print("| trial processed with | " + " | ".join(MOTIONS) + " | all | told by any check | RMSE° told | RMSE° not told |")
    print("|---|" + "---|" * (len(MOTIONS) + 4))
    for case in CASES:
        cells = [f"{sum(fired[(case, m)])}/{len(fired[(case, m)])}" for m in MOTIONS]
        total = [x for m in MOTIONS for x in fired[(case, m)]]
        warned, quiet = rmse.get((case, True), []), rmse.get((case, False), [])
        fmt = lambda v: f"{np.median(v):.1f} (max {np.max(v):.1f})" if v else "–"
        print(f"| {case} | " + " | ".join(cells) + f" | {sum(total)}/{len(total)} | "
              f"{sum(either[case])}/{len(either[case])} | {fmt(warned)} | {fmt(quiet)} |")


if __name__ == "__main__":
    main()
