"""Bouts of activity found by themselves (kneetrack.bouts) on the simulator's continuous treadmill
session, whose true bout boundaries are known; the statistics per bout, pooling and the coach's
corrections on known answers."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack import bouts
from kneetrack.bouts import edit
from kneetrack.bouts.detect import Span, _label_runs, tile
from kneetrack.errors import InputError
from kneetrack.pipeline import process
from kneetrack.simulate.treadmill import simulate_treadmill_session, true_bouts

TOLERANCE_S = 1.5


def _session(seed: int, rate_hz: float = 100.0):
    trial, truth = simulate_treadmill_session(seed=seed, sampling_rate_hz=rate_hz)
    res = process(trial.recording, params={"calibration": "auto"})
    sig = bouts.from_recording(trial.recording, res.t_s, res.knee_flexion_deg)
    return trial, truth, sig


@pytest.fixture(scope="module")
def session():
    return _session(3)


@pytest.mark.parametrize("seed", [0, 1, 2, 5])
def test_treadmill_session_bouts_match_the_truth(seed):
    trial, truth, sig = _session(seed)
    found = bouts.find_bouts(sig)
    assert [(b["activity"], b["pace"]) for b in found] == [(b.activity, b.pace) for b in truth]
    for got, want in zip(found, truth):
        assert abs(got["t_start_s"] - want.t_start_s) <= TOLERANCE_S, (got, want)
        assert abs(got["t_end_s"] - want.t_end_s) <= TOLERANCE_S, (got, want)
    assert found[0]["t_start_s"] == trial.t_s[0] and found[-1]["t_end_s"] == trial.t_s[-1]
    assert all(a["t_end_s"] == b["t_start_s"] for a, b in zip(found, found[1:]))  # they tile the recording


def test_the_truth_has_every_activity_and_pauses():
    trial, truth = simulate_treadmill_session(seed=4, sampling_rate_hz=50.0)
    motions = [b.motion for b in truth]
    assert motions[:2] == ["still", "aa"]
    assert [m for m in motions if m not in ("still", "standing", "aa")] == [
        "walking", "jogging", "running", "squats", "jumps"]
    assert all(b.activity == "standing" for b in truth[2::2])  # a pause between every two bouts
    assert truth[-1].t_end_s == pytest.approx(trial.t_s[-1], abs=0.05)


def test_each_bout_carries_its_own_strides_and_cycle(session):
    trial, truth, sig = session
    found = bouts.find_bouts(sig)
    walk = next(b for b in found if b["activity"] == "walking")
    true_walk = next(b for b in truth if b.motion == "walking")
    ics = [t for t in trial.events["initial_contact_s"] if true_walk.t_start_s <= t <= true_walk.t_end_s]
    assert walk["cycle_kind"] == "stride"
    assert abs(walk["n_cycles"] - (len(ics) - 1)) <= 2
    assert walk["n_cycles"] == len(walk["items"])
    stride_s = trial.athlete.gaits["walking"].stride_s
    assert walk["cadence_steps_per_min"] == pytest.approx(120.0 / stride_s, rel=0.05)
    assert walk["peak_swing_flexion_deg"] == pytest.approx(trial.athlete.gaits["walking"].knee_swing_peak_deg, abs=6)
    assert len(walk["cycle"]["mean_deg"]) == 101
    assert all(walk["t_start_s"] - 1.0 <= it["t_start_s"] and it["t_end_s"] <= walk["t_end_s"] + 1.0
               for it in walk["items"])
    squats = next(b for b in found if b["activity"] == "squats")
    true_reps = [r for r in trial.events["repetitions"] if squats["t_start_s"] - 1 <= r[0] <= squats["t_end_s"]]
    assert squats["cycle_kind"] == "repetition" and squats["n_cycles"] == len(true_reps)
    assert squats["peak_flexion_deg"] == pytest.approx(trial.athlete.exercise.squat_knee_deg, abs=8)
    run = next(b for b in found if b["pace"] == "running")
    assert run["cadence_steps_per_min"] == pytest.approx(120.0 / trial.athlete.gaits["running"].stride_s, rel=0.05)
    standing = found[0]
    assert standing["cycle_kind"] is None and standing["n_cycles"] == 0 and standing["items"] == []


def test_pooling_puts_jogging_and_running_under_running(session):
    _, _, sig = session
    found = bouts.find_bouts(sig)
    pooled = bouts.pool(found)
    runs = [b for b in found if b["activity"] == "running"]
    assert pooled["running"]["n_bouts"] == 2 == len(runs)
    assert pooled["running"]["n_cycles"] == sum(b["n_cycles"] for b in runs)
    means = np.mean([c for b in runs for c in b["cycle"]["curves_deg"]], axis=0)
    assert np.allclose(pooled["running"]["cycle"]["mean_deg"], means)


def test_a_treadmill_that_speeds_up_without_a_pause_is_split_walking_then_running():
    trial, truth = simulate_treadmill_session(seed=6, parts=(("walking", 16.0), ("running", 16.0)),
                                              pauses_s=(3.0, 0.0))
    res = process(trial.recording, params={"calibration": "auto"})
    found = bouts.find_bouts(bouts.from_recording(trial.recording, res.t_s, res.knee_flexion_deg))
    moving = [b for b in found if b["activity"] in ("walking", "running")]
    assert [b["activity"] for b in moving] == ["walking", "running"]
    true_run = next(b for b in truth if b.motion == "running")
    # the parts meet in quiet standing of ~2 s (each part ends and starts at rest): the boundary lies in it
    assert true_run.t_start_s - 3.0 <= moving[1]["t_start_s"] <= true_run.t_start_s + TOLERANCE_S


def test_label_runs_fold_short_runs_into_their_neighbours():
    runs = _label_runs(list("wwwwwrwwwwrrrrrr"), 4)
    assert runs == [("w", 0, 9), ("r", 10, 15)]
    assert _label_runs(list("wwr"), 4) == [("w", 0, 2)]


def test_tile_fills_standing_and_shares_short_gaps():
    spans = [Span("walking", 2.0, 10.0), Span("running", 10.4, 20.0)]
    out = tile(spans, 0.0, 25.0, 1.0)
    assert [(s.activity, s.t_start_s, s.t_end_s) for s in out] == [
        ("standing", 0.0, 2.0), ("walking", 2.0, 10.2), ("running", 10.2, 20.0), ("standing", 20.0, 25.0)]


def _ramp_signals():
    """60 s at 100 Hz: standing, then squats of 60 deg every 3 s from 10 to 40 s (known answer)."""
    t = np.arange(0, 60, 0.01)
    knee = np.zeros_like(t)
    reps = np.arange(10.0, 40.0, 3.0)
    for t0 in reps:
        m = (t >= t0) & (t < t0 + 2.0)
        knee[m] = 60.0 * np.sin(np.pi * (t[m] - t0) / 2.0) ** 2
    return bouts.BoutSignals(t, knee, None, None, None, None, None), reps


def test_bout_statistics_of_known_repetitions():
    sig, reps = _ramp_signals()
    b = bouts.bout_stats(sig, 0, "squats", 9.5, 39.5)
    assert b["n_cycles"] == len(reps) and b["cycle_kind"] == "repetition"
    assert b["peak_flexion_deg"] == pytest.approx(60.0, abs=0.5)
    assert b["repetitions_per_min"] == pytest.approx(20.0, rel=0.01)
    assert b["cadence_steps_per_min"] is None and b["source"] == "auto"
    assert b["cycle"]["mean_deg"][50] == pytest.approx(60.0, abs=5.0)


def test_corrections_relabel_split_merge_trim_and_the_statistics_follow():
    sig, reps = _ramp_signals()
    spans = [Span("standing", 0.0, 9.5), Span("other", 9.5, 39.5), Span("standing", 39.5, 59.99)]
    corr = {"trim": {"t_start_s": 5.0, "t_end_s": 50.0},
            "edits": [edit.check_edit({"op": "relabel", "t_s": 20.0, "activity": "squats"}),
                      edit.check_edit({"op": "split", "t_s": 24.5}),
                      edit.check_edit({"op": "merge", "t_s": 30.0})]}
    out, skipped = edit.apply_corrections(spans, corr)
    assert not skipped
    assert [(s.activity, s.t_start_s, s.t_end_s, s.source) for s in out] == [
        ("standing", 5.0, 9.5, "auto"), ("squats", 9.5, 24.5, "coach"), ("squats", 24.5, 50.0, "coach")]
    stats = bouts.analyse_spans(sig, out)
    assert [b["n_cycles"] for b in stats] == [0, 5, 5]
    assert stats[-1]["t_end_s"] == 50.0


def test_corrections_that_no_longer_fit_are_reported_not_applied():
    spans = [Span("standing", 0.0, 10.0), Span("walking", 10.0, 20.0)]
    out, skipped = edit.apply_corrections(spans, {"trim": {"t_start_s": 0.0, "t_end_s": 12.0},
                                                  "edits": [{"op": "relabel", "t_s": 15.0, "activity": "running"}]})
    assert [s.activity for s in out] == ["standing", "walking"] and len(skipped) == 1
    with pytest.raises(InputError, match="at least 0.5 s"):
        edit.apply_edit(spans, {"op": "split", "t_s": 10.2})
    with pytest.raises(InputError, match="no next bout"):
        edit.apply_edit(spans, {"op": "merge", "t_s": 15.0})
    with pytest.raises(InputError, match="unknown activity"):
        edit.check_edit({"op": "relabel", "t_s": 1.0, "activity": "swimming"})
    with pytest.raises(InputError, match="at least 1 s"):
        edit.check_trim(5.0, 5.5, 0.0, 20.0)
    assert edit.check_trim(2.0, 20.04, 0.0, 19.99) == {"t_start_s": 2.0, "t_end_s": 19.99}  # a rounded end
    assert edit.check_trim(-1.0, None, 0.0, 19.99) is None


def test_signals_round_trip_through_storage(session):
    _, _, sig = session
    back = bouts.BoutSignals.from_array(sig.to_array())
    assert np.array_equal(back.t_s, sig.t_s) and np.array_equal(back.shank_rate_rad_s, sig.shank_rate_rad_s)
    angle_only = bouts.BoutSignals(sig.t_s, sig.knee_flexion_deg, None, None, None, None, None)
    assert bouts.BoutSignals.from_array(angle_only.to_array()).shank_rate_rad_s is None


def test_true_bouts_merge_neighbouring_standing():
    out = true_bouts([("still", 0, 10), ("standing", 10, 12), ("aa", 12, 20), ("standing", 20, 21)])
    assert [(b.activity, b.t_start_s, b.t_end_s) for b in out] == [
        ("standing", 0, 12), ("other", 12, 20), ("standing", 20, 21)]


def test_the_command_line_writes_the_treadmill_session_and_its_bouts(tmp_path):
    import json

    from kneetrack.cli import main
    from kneetrack.io.native_csv import read_native_csv

    try:
        main(["simulate", "--treadmill", "--rate", "50", "--seed", "4", "-o", str(tmp_path / "s.csv")])
    except SystemExit as exc:
        assert not exc.code
    info = json.loads((tmp_path / "bouts.json").read_text())
    _, truth = simulate_treadmill_session(seed=4, sampling_rate_hz=50.0)
    assert [b["activity"] for b in info["bouts"]] == [b.activity for b in truth]
    assert info["bouts"][-1]["t_end_s"] == pytest.approx(read_native_csv(tmp_path / "s.csv").t_s[-1], abs=0.05)
