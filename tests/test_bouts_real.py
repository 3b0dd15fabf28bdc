"""Bouts on real walking recordings (../shared/data, not redistributable: these skip where it is
absent): the walk comes out as walking and the standing before and after it as standing."""

from __future__ import annotations

import pytest

from kneetrack import bouts
from kneetrack.io.loaders import read_recording
from kneetrack.pipeline import process

pytestmark = pytest.mark.realdata

S02 = "real/gaittoolbox-S02-walk/S02-Trial-Walk-1-000_{}.txt"
CASES = {
    # the README: standing still to 11.0-11.15 s, walking (straight, a turn, back), still from 21.5-22.0 s
    "S02 right": (S02.format("00B40C3C"), S02.format("00B40C35"), "right", [("standing", 0, 11.1),
                                                                           ("walking", 11.1, 21.7),
                                                                           ("standing", 21.7, 25.02)]),
    "S02 left": (S02.format("00B40C45"), S02.format("00B40BA5"), "left", [("standing", 0, 11.1),
                                                                         ("walking", 11.1, 21.7),
                                                                         ("standing", 21.7, 25.02)]),
    # still for the first ~2.5 s (thigh) / ~3.4 s (shank), walking to the end
    "scikit-kinematics": ("unlabelled/scikit-kinematics-walking/walking_xsens_upperLeg.txt",
                          "unlabelled/scikit-kinematics-walking/walking_xsens_lowerLeg.txt", "right",
                          [("standing", 0, 3.0), ("walking", 3.0, 29.25)]),
}


@pytest.mark.parametrize("name", list(CASES))
def test_real_walks_are_walking_and_their_standing_is_standing(shared_data, name):
    thigh, shank, side, expected = CASES[name]
    if not (shared_data / thigh).exists():
        pytest.skip(f"{thigh} is not present")
    rec, _ = read_recording(thigh=str(shared_data / thigh), shank=str(shared_data / shank), side=side)
    res = process(rec)
    found = bouts.find_bouts(bouts.from_recording(rec, res.t_s, res.knee_flexion_deg))
    assert [b["activity"] for b in found] == [e[0] for e in expected]
    for got, (_, t0, t1) in zip(found, expected):
        assert abs(got["t_start_s"] - t0) <= 1.5 and abs(got["t_end_s"] - t1) <= 1.5, got
    walk = next(b for b in found if b["activity"] == "walking")
    assert walk["n_cycles"] >= 3 and 70 <= walk["cadence_steps_per_min"] <= 110
    assert 45 <= walk["peak_swing_flexion_deg"] <= 80


def test_unlabelled_imt_recordings_contain_a_walk(shared_data):
    """imt knee_tracking: what the athlete did is not written down; they start seated or moving, and
    the long regular stretch of ~1.35 s strides is found as walking."""
    folder = shared_data / "unlabelled" / "imt-knee_tracking2"
    if not folder.is_dir():
        pytest.skip(f"{folder} is not present")
    rec, _ = read_recording(thigh=str(folder / "femur.csv"), shank=str(folder / "tibia.csv"), side="right")
    res = process(rec)
    found = bouts.find_bouts(bouts.from_recording(rec, res.t_s, res.knee_flexion_deg))
    walks = [b for b in found if b["activity"] == "walking"]
    assert walks and max(b["duration_s"] for b in walks) >= 20 and walks[0]["n_cycles"] >= 10
