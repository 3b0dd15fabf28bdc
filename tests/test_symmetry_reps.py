"""Known answers of the squat and jump symmetry (kneetrack.symmetry_reps): synthetic knee-angle
curves with a known left-right depth difference, through kneetrack.strides.repetitions."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack import strides
from kneetrack.errors import InputError
from kneetrack.symmetry import SymmetryParams, symmetry_index_pct
from kneetrack.symmetry_reps import bout_repetitions, landing_flexion_deg, pair_repetitions, repetition_symmetry

FS_HZ = 100.0
BASE_DEG = 5.0


def _squats(depths_deg, starts_s, rep_s=2.0, total_s=None):
    total_s = total_s or starts_s[-1] + rep_s + 2.0
    t = np.arange(0.0, total_s, 1.0 / FS_HZ)
    a = np.full_like(t, BASE_DEG)
    for d, t0 in zip(depths_deg, starts_s):
        m = (t >= t0) & (t <= t0 + rep_s)
        a[m] += (d - BASE_DEG) * 0.5 * (1 - np.cos(2 * np.pi * (t[m] - t0) / rep_s))
    return t, a


def test_a_knee_15_deg_shallower_is_flagged_with_robinsons_index():
    starts = [2.0, 5.0, 8.0, 11.0, 14.0]
    t, left = _squats([90.0] * 5, starts)
    _, right = _squats([75.0] * 5, starts)
    res = repetition_symmetry(strides.repetitions(t, left)["items"], strides.repetitions(t, right)["items"])
    assert res["repetitions"] == {"left": 5, "right": 5, "paired": 5, "unpaired_left": 0, "unpaired_right": 0}
    peak = res["activities"]["repetitions"]["metrics"]["peak_flexion_deg"]
    assert peak["left"] == pytest.approx(90.0, abs=0.05) and peak["right"] == pytest.approx(75.0, abs=0.05)
    assert peak["difference"] == pytest.approx(-15.0, abs=0.05)
    assert peak["si_pct"] == pytest.approx(100 * -15 / 82.5, abs=0.1)
    assert peak["flagged"]
    # the same shape scaled about the baseline: the hysteresis spans are the same, so is the duration
    dur = res["activities"]["repetitions"]["metrics"]["duration_s"]
    assert dur["si_pct"] == pytest.approx(0.0, abs=1.5) and not dur["flagged"]
    assert len(res["bouts"]) == 1 and res["bouts"][0]["n_pairs"] == 5
    assert all("peak_flexion_deg" in q["flagged"] for q in res["pairs"])


def test_symmetric_squats_are_not_flagged_and_the_threshold_is_the_coachs():
    starts = [2.0, 5.0, 8.0]
    t, left = _squats([90.0] * 3, starts)
    _, right = _squats([86.0] * 3, starts)
    args = strides.repetitions(t, left)["items"], strides.repetitions(t, right)["items"]
    peak = repetition_symmetry(*args)["activities"]["repetitions"]["metrics"]["peak_flexion_deg"]
    assert peak["si_pct"] == pytest.approx(symmetry_index_pct(90.0, 86.0), abs=0.1) and not peak["flagged"]
    strict = repetition_symmetry(*args, SymmetryParams(threshold_pct=3.0))
    assert strict["activities"]["repetitions"]["metrics"]["peak_flexion_deg"]["flagged"]


def test_pairs_by_overlap_not_index_a_missed_rep_stays_unpaired():
    left = [{"t_start_s": a, "t_end_s": a + 2.0, "peak_flexion_deg": 90.0, "range_of_motion_deg": 80.0}
            for a in (0.0, 3.0, 6.0, 9.0)]
    right = [{"t_start_s": a + 0.1, "t_end_s": a + 2.1, "peak_flexion_deg": 80.0 + k, "range_of_motion_deg": 70.0}
             for k, a in enumerate((0.0, 6.0, 9.0))]  # the second left rep has no partner
    assert [(i, j) for i, j, _ in pair_repetitions(left, right)] == [(0, 0), (2, 1), (3, 2)]
    res = repetition_symmetry(left, right)
    assert res["repetitions"]["unpaired_left"] == 1 and res["repetitions"]["unpaired_right"] == 0
    assert [q["metrics"]["peak_flexion_deg"]["right"] for q in res["pairs"]] == [80.0, 81.0, 82.0]
    # a right rep overlapping two left reps goes to the one it overlaps most, once
    one = [{"t_start_s": 2.5, "t_end_s": 4.6, "peak_flexion_deg": 80.0, "range_of_motion_deg": 70.0}]
    assert [(i, j) for i, j, _ in pair_repetitions(left, one)] == [(1, 0)]
    far = [{"t_start_s": 20.0, "t_end_s": 22.0, "peak_flexion_deg": 80.0, "range_of_motion_deg": 70.0}]
    assert repetition_symmetry(left, far)["pairs"] == []


def test_bouts_follow_the_left_bouts_and_activities_are_kept_apart():
    t, left = _squats([90.0] * 4, [2.0, 5.0, 20.0, 23.0])
    _, right = _squats([70.0, 70.0, 88.0, 88.0], [2.0, 5.0, 20.0, 23.0])
    bouts_l = [{"index": 0, "activity": "squats", "cycle_kind": "repetition",
                "items": strides.repetitions(t[t < 12], left[t < 12])["items"]},
               {"index": 1, "activity": "walking", "cycle_kind": "stride", "items": [{"t_start_s": 12.0}]},
               {"index": 2, "activity": "jumps", "cycle_kind": "repetition",
                "items": strides.repetitions(t[t >= 15], left[t >= 15])["items"]}]
    bouts_r = [dict(b) for b in bouts_l]
    bouts_r[0]["items"] = strides.repetitions(t[t < 12], right[t < 12])["items"]
    bouts_r[2]["items"] = strides.repetitions(t[t >= 15], right[t >= 15])["items"]
    res = repetition_symmetry(bout_repetitions(bouts_l), bout_repetitions(bouts_r))
    assert [(b["activity"], b["bout_index"], b["n_pairs"]) for b in res["bouts"]] == [("squats", 0, 2), ("jumps", 2, 2)]
    assert res["activities"]["squats"]["flagged"] == ["peak_flexion_deg", "range_of_motion_deg"]
    assert res["activities"]["jumps"]["metrics"]["peak_flexion_deg"]["difference"] == pytest.approx(-2.0, abs=0.05)
    assert not res["activities"]["jumps"]["flagged"]


def test_landing_flexion_of_a_jump_and_none_for_one_bend():
    t = np.arange(0.0, 3.0, 0.01)
    a = np.full_like(t, 5.0)
    cm, land = (t >= 0.5) & (t <= 1.3), (t >= 1.7) & (t <= 2.5)
    a[cm] += 75.0 * np.sin(np.pi * (t[cm] - 0.5) / 0.8)   # countermovement to 80 deg
    a[land] += 45.0 * np.sin(np.pi * (t[land] - 1.7) / 0.8)  # flight, then landing to 50 deg
    assert landing_flexion_deg(t, a, 0.4, 2.6) == pytest.approx(50.0, abs=0.05)
    assert landing_flexion_deg(t, a, 0.4, 1.4) is None


def test_bad_items_get_a_clear_error():
    with pytest.raises(InputError, match="lacks peak_flexion_deg"):
        repetition_symmetry([{"t_start_s": 0.0, "t_end_s": 1.0, "range_of_motion_deg": 1.0}], [])


def test_cli_simulated_shallower_squats_and_landings_are_flagged(tmp_path, capsys):
    import json

    import pandas as pd

    from kneetrack.cli import main

    for motion in ("squats", "jumps"):
        f, ft = tmp_path / f"{motion}.csv", tmp_path / f"{motion}_truth.csv"
        assert main(["simulate", "--both", "--motion", motion, "--duration", "20", "--rate", "200", "--seed", "4",
                     "--limp", "right", "--limp-depth-deg", "15", "-o", str(f), "--truth", str(ft)]) == 0
        truth = pd.read_csv(ft)
        capsys.readouterr()
        assert main(["process", str(f), "--side", "both", "-o", str(tmp_path / "out.csv"), "--json"]) == 0
        rs = json.loads(capsys.readouterr().out)["repetition_symmetry"]
        act = rs["activities"][motion]
        assert rs["repetitions"]["paired"] >= 3 and rs["repetitions"]["unpaired_left"] == 0
        metric = "peak_flexion_deg" if motion == "squats" else "peak_landing_flexion_deg"
        assert metric in act["flagged"] and act["metrics"][metric]["si_pct"] < -10.0
        if motion == "squats":  # the truth's depth difference, within 2 deg
            true_diff = truth["knee_flexion_right_deg"].max() - truth["knee_flexion_left_deg"].max()
            assert true_diff == pytest.approx(-15.0, abs=0.01)
            assert act["metrics"][metric]["difference"] == pytest.approx(true_diff, abs=2.0)
        else:  # the countermovement is unchanged: the deepest bend stays symmetric
            assert not act["metrics"]["peak_flexion_deg"]["flagged"]
    # the even athlete's squats are not flagged; the depth loss needs a limping leg
    f = tmp_path / "even.csv"
    assert main(["simulate", "--both", "--motion", "squats", "--duration", "20", "--rate", "200", "--seed", "4",
                 "-o", str(f)]) == 0
    capsys.readouterr()
    assert main(["process", str(f), "--side", "both", "-o", str(tmp_path / "out.csv"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["repetition_symmetry"]["activities"]["squats"]["flagged"] == []
    assert main(["simulate", "--both", "--motion", "squats", "--limp-depth-deg", "15", "-o", str(f)]) == 1
    assert "add --limp left or right" in capsys.readouterr().err


def test_pipeline_squats_analysis_names_the_activity():
    from kneetrack.bilateral_pipeline import process_bilateral
    from kneetrack.simulate.bilateral import simulate_bilateral_session

    trial = simulate_bilateral_session(4, 100.0, limp_side="left", limp_depth_deg=12.0, motions=("squats",),
                                       durations={"squats": 15.0})["squats"]
    for analysis in ("squats", "gait"):  # the whole recording's repetitions, or those of its squat bouts
        rs = process_bilateral(trial.recording, analysis=analysis).repetition_symmetry
        depth = rs["activities"]["squats"]["metrics"]["peak_flexion_deg"]
        assert depth["difference"] == pytest.approx(12.0, abs=2.0) and depth["flagged"]  # right - left: left shallower
    assert process_bilateral(trial.recording, analysis="none").repetition_symmetry is None
