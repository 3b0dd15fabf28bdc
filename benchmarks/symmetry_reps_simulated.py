"""The symmetry of squats and jumps on simulated bilateral athletes (``kneetrack.simulate.bilateral``):
even athletes and athletes whose right knee squats ``--depth-deg`` shallower and lands that much less
bent (``simulate --both --limp right --limp-depth-deg``), each leg calibrated from the motion.

    python benchmarks/symmetry_reps_simulated.py [--athletes 4] [--first-seed 801] [--rate 200] [--depth-deg 15]

Per recording and path (``repetitions``: the whole recording analysed as the motion, ``analysis=motion``;
``bouts``: the repetitions of each leg's squat or jump bouts, what ``kneetrack process --side both`` and
the service compare): the repetition pairs, the estimate's right - left of the metric that carries the
asymmetry (squats: peak flexion; jumps: peak landing flexion) against the truth's (the same metric on
the true angle in the same repetition windows), its symmetry index and whether it is flagged (10 %).
Seeds 801 on were not looked at while building this.
"""

from __future__ import annotations

import argparse

import numpy as np

from kneetrack.bilateral_pipeline import process_bilateral
from kneetrack.simulate.bilateral import simulate_bilateral_session
from kneetrack.symmetry_reps import landing_flexion_deg


def _truth_diff(trial, pairs, reps, motion: str) -> float:
    """Mean over the pairs of the truth's right - left in the estimate's repetition windows."""
    out = []
    for q in pairs:
        vals = {}
        for leg, key in (("left", "left_index"), ("right", "right_index")):
            it = reps[leg][q[key]]
            t, a = trial.t_s, trial.knee_flexion_deg[leg]
            if motion == "squats":
                m = (t >= it["t_start_s"]) & (t <= it["t_end_s"])
                vals[leg] = float(a[m].max())
            else:
                vals[leg] = landing_flexion_deg(t, a, it["t_start_s"], it["t_end_s"] + 1.2)
        if None not in vals.values():
            out.append(vals["right"] - vals["left"])
    return float(np.mean(out)) if out else float("nan")


def _pos(items, pair, leg: str) -> int:
    """The position in the leg's time-ordered repetitions of the pair's repetition (a bout's index restarts)."""
    t0 = pair["t_start_s"]
    return int(np.argmin([abs(it["t_start_s"] - t0) for it in items]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--athletes", type=int, default=4)
    ap.add_argument("--first-seed", type=int, default=801)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--depth-deg", type=float, default=15.0)
    args = ap.parse_args()
    print(f"Simulated bilateral athletes (seeds {args.first_seed}-{args.first_seed + args.athletes - 1}, {args.rate:g} Hz, "
          f"30 s per motion, calibrated from the motion); shallower: the right knee {args.depth_deg:g} deg less.\n")
    print("| athlete | shallower | motion | path | pairs (reps L/R) | metric | diff est ° | diff truth ° | SI est % | flagged |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for k in range(args.athletes):
        seed = args.first_seed + k
        for limp in (False, True):
            s = simulate_bilateral_session(seed, args.rate, limp_side="right" if limp else None,
                                           limp_depth_deg=args.depth_deg if limp else 0.0, motions=("squats", "jumps"))
            for (motion, trial), path in ((mt, p) for mt in s.items() for p in ("repetitions", "bouts")):
                res = process_bilateral(trial.recording, analysis=motion if path == "repetitions" else "gait")
                rs = res.repetition_symmetry
                metric = "peak_flexion_deg" if motion == "squats" else "peak_landing_flexion_deg"
                head = f"| {seed} | {'yes' if limp else 'no'} | {motion} | {path} |"
                if not rs or motion not in rs["activities"] or metric not in rs["activities"][motion]["metrics"]:
                    print(f"{head} none | {metric} | – | – | – | – |")
                    continue
                if path == "repetitions":
                    reps = {leg: res.strides[leg]["items"] for leg in ("left", "right")}
                else:
                    reps = {leg: [it for b in res.bouts[leg] if b.get("cycle_kind") == "repetition"
                                  for it in b.get("items") or []] for leg in ("left", "right")}
                    reps = {leg: sorted(v, key=lambda it: it["t_start_s"]) for leg, v in reps.items()}
                    rs = dict(rs, pairs=[dict(q, left_index=_pos(reps["left"], q, "left"),
                                              right_index=_pos(reps["right"], q, "right")) for q in rs["pairs"]])
                v = rs["activities"][motion]["metrics"][metric]
                n = rs["repetitions"]
                print(f"{head} {n['paired']} ({n['left']}/{n['right']}) | {metric} | "
                      f"{v['difference']:+.1f} | {_truth_diff(trial, rs['pairs'], reps, motion):+.1f} | "
                      f"{v['si_pct']:+.1f} | {'yes' if v['flagged'] else 'no'} |")


if __name__ == "__main__":
    main()
