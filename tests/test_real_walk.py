"""The fusion method, calibrated from the motion, on the real gaittoolbox S02 walk (Xsens MTw
100 Hz, Vicon reference; not redistributable, so these skip where ../shared is absent).

Guards, not the targets: the benchmark (benchmarks/accuracy_real.py) reports the numbers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from kneetrack.evaluation import compare
from kneetrack.io.loaders import read_recording
from kneetrack.pipeline import process

THIGH = {"right": "00B40C3C", "left": "00B40C45"}
SHANK = {"right": "00B40C35", "left": "00B40BA5"}  # mid-shank sensors


@pytest.fixture(scope="module")
def walk(shared_data):
    folder = shared_data / "real" / "gaittoolbox-S02-walk"
    if not folder.is_dir():
        pytest.skip(f"{folder} is not present")
    return folder


def _pair(folder, thigh: str, shank: str, side: str):
    rec, _ = read_recording(thigh=str(folder / f"S02-Trial-Walk-1-000_{thigh}.txt"),
                            shank=str(folder / f"S02-Trial-Walk-1-000_{shank}.txt"), side=side)
    return rec


@pytest.mark.parametrize("side", ["right", "left"])
def test_real_walk_follows_the_optical_reference(walk, side):
    res = process(_pair(walk, THIGH[side], SHANK[side], side))
    ref = pd.read_csv(walk / "reference.csv")
    m = compare(res.t_s, res.knee_flexion_deg, ref["t_s"].to_numpy(), ref[f"knee_flexion_{side}_deg"].to_numpy())
    assert m["pearson_r"] > 0.98
    assert m["rmse_offset_aligned_deg"] < 6.0
    assert res.calibration.quality["confidence_label"] in ("medium", "high")
    assert not any("uncertain" in w for w in res.warnings)


@pytest.mark.parametrize("thigh,shank", [(THIGH["right"], SHANK["left"]), (THIGH["left"], SHANK["right"]),
                                         (SHANK["right"], "00B40C44")])
def test_sensors_that_no_knee_joins_get_low_confidence(walk, thigh, shank):
    """A thigh with the other leg's shank, or the two shanks: the fit and the sign test say so."""
    res = process(_pair(walk, thigh, shank, "right"))
    assert res.calibration.quality["confidence_label"] == "low"
    assert any("uncertain" in w for w in res.warnings)


def test_confidence_does_not_depend_on_which_sensor_is_called_the_thigh(walk):
    a = process(_pair(walk, THIGH["right"], SHANK["right"], "right")).calibration.quality
    b = process(_pair(walk, SHANK["right"], THIGH["right"], "right")).calibration.quality
    assert a["confidence"] == pytest.approx(b["confidence"], abs=0.02)


def test_stream_of_the_real_walk_equals_its_batch(walk):
    from kneetrack.estimators.fusion import StreamingKneeEstimator

    rec = _pair(walk, THIGH["left"], SHANK["left"], "left")
    cal = process(rec).calibration
    batch = StreamingKneeEstimator(cal, rec.sampling_rate_hz).batch(rec)
    est = StreamingKneeEstimator(cal, rec.sampling_rate_hz)
    cuts = [0, 1, 97, 1000, 1001, 2400, len(rec)]
    parts = [est.step(rec.thigh_acc_m_s2[a:b], rec.thigh_gyr_rad_s[a:b], rec.shank_acc_m_s2[a:b],
                      rec.shank_gyr_rad_s[a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
    assert np.array_equal(np.concatenate(parts), batch)
