"""The live angle under packet loss (docs/gateway.md, docs/method.md "Holes in a stream").

Two simulated sensors (thigh 100 Hz, shank 200 Hz, clocks +150/-120 ppm) through the gateway's
aligner (kneetrack.gateway.aligner, arrival = true time + 0.2 ms + |N(0, 1 ms)|), each sample lost
with probability LOSS; the aligned 200 Hz stream (holes left out) is processed offline with the
calibration from the motion, and compared with the truth. With --no-spans the filters integrate
each hole as one sample period (how they ran before holes were integrated over their length).

    python benchmarks/gateway_holes.py --loss 0.01 [--no-spans]
"""

from __future__ import annotations

import argparse

import numpy as np

from kneetrack import simulate as sim
from kneetrack.estimators.fusion import verticals
from kneetrack.gateway.aligner import Aligner
from kneetrack.pipeline import process
from kneetrack.recording import Recording


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--loss", type=float, default=0.01)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-spans", action="store_true")
    args = ap.parse_args()
    if args.no_spans:
        verticals.interval_spans = lambda *a: None
    trial = sim.simulate_continuous(seed=4, motions=("walking",), sampling_rate_hz=1000.0, motion_s=14.0)
    seg = {label: (t0, t1) for label, t0, t1 in trial.segments}
    keep = trial.recording.t_s >= seg["aa"][1] + 0.2
    rec, truth = trial.recording.slice_time(seg["aa"][1] + 0.2, 1e9), trial.knee_flexion_deg[keep]
    rng = np.random.default_rng(args.seed)
    events = []
    for role, rate, off, drift, acc, gyr in (("thigh", 100.0, 3.21, 150e-6, rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s),
                                             ("shank", 200.0, -41.7, -120e-6, rec.shank_acc_m_s2, rec.shank_gyr_rad_s)):
        d = np.arange(np.ceil((off + (1 + drift) * rec.t_s[0]) * rate), np.floor((off + (1 + drift) * rec.t_s[-1]) * rate)) / rate
        tt = (d - off) / (1 + drift)
        a = np.column_stack([np.interp(tt, rec.t_s, acc[:, j]) for j in range(3)])
        g = np.column_stack([np.interp(tt, rec.t_s, gyr[:, j]) for j in range(3)])
        for k in range(len(d)):
            if rng.random() >= args.loss:
                events.append((tt[k] + 0.0002 + abs(rng.normal(0, 0.001)), role, d[k], a[k], g[k]))
    events.sort(key=lambda e: e[0])
    al, packets = Aligner(), []
    for arrival, role, d, a, g in events:
        al.add(role, d, a, g, arrival)
        packets += al.tick(arrival)
    packets += al.finish()
    t = np.concatenate([p.t_s for p in packets])
    v = np.concatenate([p.values for p in packets])
    out = Recording(t_s=t, thigh_acc_m_s2=v[:, 0:3], thigh_gyr_rad_s=v[:, 3:6], shank_acc_m_s2=v[:, 6:9],
                    shank_gyr_rad_s=v[:, 9:12])
    true_t = (t - 3.21) / (1 + 150e-6)  # the stamps are the thigh's device clock
    err = process(out).knee_flexion_deg - np.interp(true_t, rec.t_s, truth)
    print(f"loss {args.loss:.3f}  spans {'off' if args.no_spans else 'on'}  samples {len(t)}  grid samples missing "
          f"{al.n_missing_grid}  gaps {al.n_gaps}  RMSE offset-aligned {np.sqrt(np.mean((err - err.mean()) ** 2)):.2f} deg  "
          f"raw {np.sqrt(np.mean(err ** 2)):.2f} deg")


if __name__ == "__main__":
    main()
