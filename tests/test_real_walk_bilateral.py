"""Both knees of the real gaittoolbox S02 walk (Xsens MTw on both legs, one Awinda clock, Vicon
reference for both knees; not redistributable, so these skip where ../shared is absent).

Guards, not the targets: benchmarks/accuracy_bilateral_real.py reports the numbers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from kneetrack.bilateral_pipeline import process_bilateral
from kneetrack.io.bilateral import load_bilateral
from kneetrack.io.loaders import read_recording
from kneetrack.pipeline import process
from kneetrack.symmetry import window_metrics

pytestmark = pytest.mark.realdata

THIGH = {"right": "00B40C3C", "left": "00B40C45"}
SHANK = {"right": "00B40C35", "left": "00B40BA5"}  # mid-shank sensors


@pytest.fixture(scope="module")
def walk(shared_data):
    folder = shared_data / "real" / "gaittoolbox-S02-walk"
    if not folder.is_dir():
        pytest.skip(f"{folder} is not present")
    return folder


def _f(folder, sensor: str) -> str:
    return str(folder / f"S02-Trial-Walk-1-000_{sensor}.txt")


def test_both_legs_as_one_leg_each_and_the_left_right_difference(walk):
    files = {f"{leg}_{seg}": _f(walk, (THIGH if seg == "thigh" else SHANK)[leg])
             for leg in ("left", "right") for seg in ("thigh", "shank")}
    both, report = load_bilateral(files)
    assert report["legs_sync"]["method"] == "device_clock"  # one Awinda station: PacketCounter shared
    res = process_bilateral(both)
    for leg in ("left", "right"):
        one_rec, _ = read_recording(thigh=_f(walk, THIGH[leg]), shank=_f(walk, SHANK[leg]), side=leg)
        one = process(one_rec)
        assert len(one.knee_flexion_deg) == len(res.leg(leg).knee_flexion_deg)
        assert np.array_equal(one.knee_flexion_deg, res.leg(leg).knee_flexion_deg)
    ref = pd.read_csv(walk / "reference.csv")
    pairs = [q for q in res.symmetry["pairs"] if q["t_start_s"] >= ref["t_s"].iloc[0]
             and q["t_end_s"] <= ref["t_s"].iloc[-1]]
    assert len(pairs) >= 3
    err = []
    for q in pairs:
        peaks = {}
        for leg, t0, t1 in (("left", q["t_start_s"], q["left_t_end_s"]),
                            ("right", q["right_t_start_s"],
                             q["right_t_start_s"] + q["metrics"]["stride_time_s"]["right"])):
            # the reference by the definition of the estimate's stride metrics, in the same window
            est_m = window_metrics(res.t_s, res.leg(leg).knee_flexion_deg, t0, t1)
            assert est_m["peak_swing_flexion_deg"] == pytest.approx(q["metrics"]["peak_swing_flexion_deg"][leg])
            peaks[leg] = window_metrics(ref["t_s"].to_numpy(), ref[f"knee_flexion_{leg}_deg"].to_numpy(),
                                        t0, t1)["peak_swing_flexion_deg"]
        est = q["metrics"]["peak_swing_flexion_deg"]
        err.append((est["right"] - est["left"]) - (peaks["right"] - peaks["left"]))
    assert abs(float(np.mean(err))) < 2.0  # the target on the mid-shank sensors (benchmark: -0.77)


def test_legs_taken_as_if_on_separate_clocks_are_aligned_by_the_turn(walk):
    from kneetrack.io.options import ReadOptions

    files = {f"{leg}_{seg}": _f(walk, (THIGH if seg == "thigh" else SHANK)[leg])
             for leg in ("left", "right") for seg in ("thigh", "shank")}
    _, report = load_bilateral(files, ReadOptions(sync="xcorr"))  # ignore the shared PacketCounter
    sync = report["legs_sync"]
    assert sync["method"] == "heading_turns" and sync["turns"]["r"] > 0.9
    assert abs(sync["right_offset_s"]) < 0.1  # the shared clock says 0 (the benchmark: 49 ms)
