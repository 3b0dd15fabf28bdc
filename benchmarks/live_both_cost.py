"""What both knees cost the live estimator step against one leg: ms of CPU per 20 ms packet of
1000 Hz samples (a simulated walk, each leg calibrated from its still + AA), one leg's estimator
against the two of a both-knees session (kneetrack.service.live.both_estimators: each packet's
rows cut per leg, then each leg's own StreamingKneeEstimator). Median of ``--rounds`` rounds;
other processes on the machine slow both alike, so compare the two figures of one run.

    python benchmarks/live_both_cost.py [--rounds 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from kneetrack.bilateral import LEGS, aa_of_leg
from kneetrack.calibration import calibrate
from kneetrack.estimators.fusion import StreamingKneeEstimator
from kneetrack.service.live.legs import leg_rows
from kneetrack.service.live.rows import T, sensor_arrays
from kneetrack.simulate.bilateral import simulate_bilateral_session


def _packets(walk_s: float) -> tuple[list[np.ndarray], dict]:
    tr = simulate_bilateral_session(seed=1, sampling_rate_hz=1000.0, durations={"walking": walk_s},
                                    motions=("still", "aa", "walking"))
    cals = {leg: calibrate(tr["still"].recording.leg(leg), aa_of_leg(tr["aa"].recording, leg), side=leg) for leg in LEGS}
    rec = tr["walking"].recording
    legs = [np.column_stack([r.thigh_acc_m_s2, r.thigh_gyr_rad_s, r.shank_acc_m_s2, r.shank_gyr_rad_s])
            for r in (rec.left, rec.right)]
    rows = np.column_stack([rec.t_s, *legs])  # the both-knees row layout (kneetrack.service.live.legs)
    return [rows[i:i + 20] for i in range(0, len(rows), 20)], cals


def _ms_per_packet(packets: list[np.ndarray], cals: dict, legs: tuple[str, ...]) -> float:
    ests = {leg: StreamingKneeEstimator(cals[leg], 1000.0) for leg in legs}
    t0 = time.perf_counter()
    for p in packets:
        for leg, est in ests.items():
            r = leg_rows(p, leg)
            est.step(*sensor_arrays(r), t_s=r[:, T])
    return (time.perf_counter() - t0) / len(packets) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--walk-s", type=float, default=20.0)
    args = ap.parse_args()
    packets, cals = _packets(args.walk_s)
    _ms_per_packet(packets[:50], cals, LEGS)  # compile
    one = [_ms_per_packet(packets, cals, ("left",)) for _ in range(args.rounds)]
    both = [_ms_per_packet(packets, cals, LEGS) for _ in range(args.rounds)]
    print(f"{len(packets)} packets of 20 samples at 1000 Hz: one leg {np.median(one):.3f} ms, "
          f"both knees {np.median(both):.3f} ms per packet (x{np.median(both) / np.median(one):.2f})")


if __name__ == "__main__":
    main()
