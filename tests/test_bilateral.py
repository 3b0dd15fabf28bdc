"""Both knees at once: the bilateral recording and its files, each leg through the one-leg
pipeline, each leg's AA found in one file, the simulator's bilateral athletes (a limp) and
``kneetrack process --side both`` / ``kneetrack simulate --both``."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from kneetrack.bilateral import BilateralRecording, leg_aa_windows
from kneetrack.bilateral_pipeline import process_bilateral
from kneetrack.cli import main
from kneetrack.columns import BILATERAL_COLUMNS
from kneetrack.errors import CalibrationError, FormatError, InputError
from kneetrack.io.bilateral import load_bilateral, read_bilateral_csv, write_bilateral_csv
from kneetrack.pipeline import process
from kneetrack.recording import Recording
from kneetrack.simulate.bilateral import simulate_bilateral_session, simulate_bilateral_trial
from kneetrack.vocab import Side

RATE_HZ = 200.0


@pytest.fixture(scope="module")
def limp_session():
    return simulate_bilateral_session(3, RATE_HZ, limp_side="left", motions=("still", "aa", "walking"),
                                      durations={"walking": 25.0})


@pytest.fixture(scope="module")
def even_session():
    return simulate_bilateral_session(4, RATE_HZ, motions=("still", "aa", "walking"), durations={"walking": 25.0})


@pytest.fixture(scope="module")
def short_walk():
    """A short walk at 100 Hz for the tests that read it back from files (the pairs' sync is the cost)."""
    return simulate_bilateral_trial("walking", 12.0, 100.0, seed=4)


def _rmse(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def test_side_both_is_a_word_of_the_vocabulary():
    assert Side("both").is_bilateral and not Side.LEFT.is_bilateral


def test_bilateral_columns_are_exact():
    assert BILATERAL_COLUMNS[:3] == ("t", "left_thigh_acc_x", "left_thigh_acc_y")
    assert BILATERAL_COLUMNS[12] == "left_shank_gyr_z" and BILATERAL_COLUMNS[13] == "right_thigh_acc_x"
    assert BILATERAL_COLUMNS[-1] == "right_shank_gyr_z" and len(BILATERAL_COLUMNS) == 25


def test_bilateral_csv_round_trip_is_exact(tmp_path, limp_session):
    rec = limp_session["still"].recording
    path = tmp_path / "still.csv"
    write_bilateral_csv(rec, path)
    assert path.read_text().splitlines()[0] == ",".join(BILATERAL_COLUMNS)
    back = read_bilateral_csv(path)
    for leg in ("left", "right"):
        for name in ("thigh_acc_m_s2", "thigh_gyr_rad_s", "shank_acc_m_s2", "shank_gyr_rad_s"):
            assert np.array_equal(getattr(back.leg(leg), name), getattr(rec.leg(leg), name))
    assert np.array_equal(back.t_s, rec.t_s)


def test_a_one_leg_file_is_not_read_as_bilateral(tmp_path):
    path = tmp_path / "one.csv"
    path.write_text("t,thigh_acc_x\n0,1\n")
    with pytest.raises(FormatError, match="left_thigh_acc_x"):
        read_bilateral_csv(path)


def test_the_legs_must_share_one_time_base(limp_session):
    rec = limp_session["still"].recording
    with pytest.raises(InputError, match="one time base"):
        BilateralRecording(rec.left.take(np.arange(10)), rec.right.take(np.arange(1, 11)))


def test_the_simulated_right_leg_trails_by_half_a_stride(limp_session):
    trial = limp_session["walking"]
    ic_l = np.array(trial.events["left"]["initial_contact_s"])
    ic_r = np.array(trial.events["right"]["initial_contact_s"])
    stride = np.median(np.diff(ic_l))
    assert np.median(ic_r - ic_l) == pytest.approx(0.5 * stride, rel=0.05)
    peak_l = trial.knee_flexion_deg["left"].max()
    peak_r = trial.knee_flexion_deg["right"].max()
    assert peak_r - peak_l > 10.0  # the left knee limps: it flexes less in swing


def test_each_leg_is_processed_as_the_one_leg_pipeline_does(limp_session):
    trial = limp_session["walking"]
    res = process_bilateral(trial.recording)
    for leg in ("left", "right"):
        one = process(trial.recording.leg(leg))
        assert np.array_equal(res.leg(leg).knee_flexion_deg, one.knee_flexion_deg)
        assert _rmse(res.leg(leg).knee_flexion_deg, trial.knee_flexion_deg[leg]) < 2.0


def test_each_legs_aa_is_found_in_one_file(limp_session):
    aa = limp_session["aa"]
    windows = leg_aa_windows(aa.recording)
    half = aa.t_s[-1] / 2
    assert windows["left"][1] <= half + 1.0 and windows["right"][0] >= half - 1.0
    reps_l = [r for r in aa.events["left"]["repetitions"]]
    reps_r = [r for r in aa.events["right"]["repetitions"]]
    assert windows["left"][0] <= reps_l[0][0] + 0.6 and windows["left"][1] >= reps_l[-1][1] - 0.6
    assert windows["right"][0] <= reps_r[0][0] + 0.6 and windows["right"][1] >= reps_r[-1][1] - 0.6


def test_each_legs_aa_is_found_in_either_order_and_calibrates_as_before(limp_session):
    """The right leg's AA first, then the left's (the two halves of the file swapped): the windows swap,
    and each leg's angle with still + AA is what the original order gives."""
    aa = limp_session["aa"].recording
    w = leg_aa_windows(aa)
    cut = 0.5 * (w["left"][1] + w["right"][0])
    t = aa.t_s
    order = np.r_[np.flatnonzero(t >= cut), np.flatnonzero(t < cut)]
    dt = float(np.median(np.diff(t)))

    def swapped(rec):
        return Recording(t_s=t[0] + dt * np.arange(len(order)), side=rec.side, meta=rec.meta,
                         **{f"{seg}_{q}": getattr(rec, f"{seg}_{q}")[order]
                            for seg in ("thigh", "shank") for q in ("acc_m_s2", "gyr_rad_s")})

    other = BilateralRecording(swapped(aa.left), swapped(aa.right))
    w2 = leg_aa_windows(other)
    assert w2["right"][1] <= w2["left"][0]  # the right leg's AA now comes first
    assert w2["right"][1] - w2["right"][0] == pytest.approx(w["right"][1] - w["right"][0], abs=0.6)
    trial, still = limp_session["walking"].recording, limp_session["still"].recording
    a, b = process_bilateral(trial, still, aa, analysis="none"), process_bilateral(trial, still, other, analysis="none")
    for leg in ("left", "right"):
        assert _rmse(a.leg(leg).knee_flexion_deg, b.leg(leg).knee_flexion_deg) < 0.1


def test_an_aa_file_without_one_legs_aa_is_refused(limp_session):
    still = limp_session["still"].recording
    with pytest.raises(CalibrationError, match="no AA rotation of the left leg"):
        leg_aa_windows(still)


@pytest.mark.parametrize("calibrated", [False, True])
def test_the_limp_is_found_and_the_even_athlete_is_not_flagged(limp_session, even_session, calibrated):
    for session, limping in ((limp_session, True), (even_session, False)):
        trial = session["walking"]
        cal = (session["still"].recording, session["aa"].recording) if calibrated else (None, None)
        res = process_bilateral(trial.recording, *cal)
        if calibrated:
            assert res.left.calibration.source == res.right.calibration.source != "motion"
        for leg in ("left", "right"):
            assert _rmse(res.leg(leg).knee_flexion_deg, trial.knee_flexion_deg[leg]) < 2.0
        overall = res.symmetry["overall"]
        assert res.symmetry["strides"]["paired"] >= 15
        assert 45.0 < overall["right_phase_pct"] < 55.0  # the right leg half a stride behind
        swing = overall["metrics"]["peak_swing_flexion_deg"]
        if limping:
            assert swing["flagged"] and swing["si_pct"] > 20.0 and swing["left"] < swing["right"]
            assert "peak_swing_flexion_deg" in overall["flagged"]
        else:
            assert overall["flagged"] == [] and abs(swing["si_pct"]) < 3.0


def test_four_sensor_files_are_put_on_one_time_base(tmp_path, short_walk):
    rec = short_walk.recording
    files = {}
    for leg in ("left", "right"):
        for seg in ("thigh", "shank"):
            r = rec.leg(leg)
            df = pd.DataFrame(np.column_stack([r.t_s, r.acc(seg), r.gyr(seg)]),
                              columns=["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"])
            files[f"{leg}_{seg}"] = tmp_path / f"{leg}_{seg}.csv"
            df.to_csv(files[f"{leg}_{seg}"], index=False)
    both, report = load_bilateral(files)
    # separate files: no shared clock, and a treadmill walk has no turn to align the legs by
    assert report["legs_sync"]["method"] in ("device_times", "aligned_starts")
    assert any("do not share a clock" in w and "no turn" in w for w in report["warnings"])
    res = process_bilateral(both)
    truth = short_walk.knee_flexion_deg
    for leg in ("left", "right"):
        est = np.interp(rec.t_s, both.t_s + report["legs_sync"]["trimmed_start_s"], res.leg(leg).knee_flexion_deg)
        assert _rmse(est[100:-100], truth[leg][100:-100]) < 2.5
    with pytest.raises(InputError, match="--right-shank is missing"):
        load_bilateral({k: v for k, v in files.items() if k != "right_shank"})


def test_cli_process_both_and_simulate_both(tmp_path, capsys):
    w, wt = tmp_path / "walk.csv", tmp_path / "walk_truth.csv"
    assert main(["simulate", "--both", "--motion", "walking", "--duration", "20", "--rate", "200", "--seed", "5",
                 "--limp", "right", "-o", str(w), "--truth", str(wt)]) == 0
    assert pd.read_csv(wt).columns.tolist() == ["t", "knee_flexion_left_deg", "knee_flexion_right_deg"]
    capsys.readouterr()
    out = tmp_path / "out.csv"
    assert main(["process", str(w), "--side", "both", "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    est = pd.read_csv(out)
    assert est.columns.tolist() == ["t", "knee_flexion_left_deg", "knee_flexion_right_deg"]
    truth = pd.read_csv(wt)
    for leg in ("left", "right"):
        assert _rmse(est[f"knee_flexion_{leg}_deg"], truth[f"knee_flexion_{leg}_deg"]) < 2.0
    swing = summary["symmetry"]["overall"]["metrics"]["peak_swing_flexion_deg"]
    assert swing["flagged"] and swing["si_pct"] < -20.0  # Robinson: right - left, the right knee limps
    assert summary["symmetry"]["definition"] == "robinson_1987"
    capsys.readouterr()
    assert main(["evaluate", str(out), str(wt), "--side", "left", "--json"]) == 0  # one knee of both
    assert json.loads(capsys.readouterr().out)["rmse_deg"] == pytest.approx(
        _rmse(est["knee_flexion_left_deg"], truth["knee_flexion_left_deg"]), abs=0.2)
    assert main(["evaluate", str(out), str(wt)]) == 1
    assert "--side left or --side right" in capsys.readouterr().err
    assert summary["left"]["strides"]["count"] >= 10
    cyc_l, cyc_r = summary["left"]["cycle"], summary["right"]["cycle"]
    assert len(cyc_l["mean_deg"]) == len(cyc_r["pct"]) == 101
    assert max(cyc_l["mean_deg"]) - max(cyc_r["mean_deg"]) > 10  # the right knee limps
    # a one-leg file with --side both, four-sensor flags without it: readable errors
    one = tmp_path / "one.csv"
    assert main(["simulate", "--motion", "still", "--duration", "3", "--rate", "100", "-o", str(one)]) == 0
    capsys.readouterr()
    assert main(["process", str(one), "--side", "both", "-o", str(out)]) == 1
    assert "not a bilateral recording" in capsys.readouterr().err
    assert main(["process", "--left-thigh", str(one), "-o", str(out)]) == 1
    assert "add --side both" in capsys.readouterr().err


def test_cli_still_and_aa_calibrate_both_legs(tmp_path, capsys):
    paths = {m: tmp_path / f"{m}.csv" for m in ("still", "aa", "walking")}
    for m, p in paths.items():
        trial = simulate_bilateral_trial(m, 20.0 if m != "still" else 8.0, RATE_HZ, seed=6)
        write_bilateral_csv(trial.recording, p)
    out = tmp_path / "out.csv"
    assert main(["process", str(paths["walking"]), "--side", "both", "--still", str(paths["still"]),
                 "--aa", str(paths["aa"]), "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["left"]["calibration_source"] == summary["right"]["calibration_source"] != "motion"


def test_one_leg_of_a_bilateral_csv_and_convert_both(tmp_path, capsys, short_walk):
    both = tmp_path / "both.csv"
    write_bilateral_csv(short_walk.recording, both)
    out_both, out_left = tmp_path / "b.csv", tmp_path / "l.csv"
    assert main(["process", str(both), "--side", "both", "-o", str(out_both)]) == 0
    assert main(["process", str(both), "--side", "left", "-o", str(out_left)]) == 0
    assert np.array_equal(pd.read_csv(out_both)["knee_flexion_left_deg"], pd.read_csv(out_left)["knee_flexion_deg"])
    # four files -> one bilateral CSV -> the same angles as processing the four files
    rec = short_walk.recording
    files = []
    for leg in ("left", "right"):
        for seg in ("thigh", "shank"):
            r = rec.leg(leg)
            path = tmp_path / f"{leg}_{seg}.csv"
            pd.DataFrame(np.column_stack([r.t_s, r.acc(seg), r.gyr(seg)]),
                         columns=["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"]).to_csv(path, index=False)
            files += [f"--{leg}-{seg}", str(path)]
    conv, direct, via = tmp_path / "conv.csv", tmp_path / "direct.csv", tmp_path / "via.csv"
    files += ["--sync", "start"]  # the files start together (and the hinge scan of each pair is slow)
    assert main(["convert", "--side", "both", *files, "-o", str(conv)]) == 0
    assert read_bilateral_csv(conv).t_s[0] == 0.0
    assert main(["process", "--side", "both", *files, "-o", str(direct)]) == 0
    assert main(["process", str(conv), "--side", "both", "-o", str(via)]) == 0
    assert np.allclose(pd.read_csv(direct).to_numpy(), pd.read_csv(via).to_numpy(), atol=1e-5)
    capsys.readouterr()
    assert main(["convert", *files[:2], "-o", str(conv)]) == 1  # --left-thigh without --side both
    assert "add --side both" in capsys.readouterr().err


def test_both_legs_from_one_file_of_several_sensors(tmp_path, capsys):
    from pathlib import Path

    apdm = Path(__file__).parent / "data" / "apdm_csv" / "imuData01.csv"  # four labelled sensors (plumbing only)
    both, one = tmp_path / "both.csv", tmp_path / "one.csv"
    assert main(["process", str(apdm), "--side", "both", "--columns",
                 "left_thigh=Upper,left_shank=Middle,right_thigh=Static,right_shank=Lower", "-o", str(both)]) == 0
    assert main(["process", str(apdm), "--side", "left", "--columns", "thigh=Upper,shank=Middle", "-o", str(one)]) == 0
    assert np.array_equal(pd.read_csv(both)["knee_flexion_left_deg"], pd.read_csv(one)["knee_flexion_deg"])
    capsys.readouterr()
    assert main(["process", str(apdm), "--side", "both", "--columns", "left_thigh=Upper,left_shank=Middle",
                 "-o", str(both)]) == 1
    assert "right_thigh" in capsys.readouterr().err


def test_legs_at_different_rates_meet_on_the_faster_rate(tmp_path, short_walk):
    rec = short_walk.recording
    files = {}
    for leg in ("left", "right"):
        for seg in ("thigh", "shank"):
            r = rec.leg(leg)
            step = 2 if leg == "left" else 1  # the left leg's loggers at 50 Hz, the right's at 100 Hz
            df = pd.DataFrame(np.column_stack([r.t_s, r.acc(seg), r.gyr(seg)])[::step],
                              columns=["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"])
            files[f"{leg}_{seg}"] = tmp_path / f"{leg}_{seg}.csv"
            df.to_csv(files[f"{leg}_{seg}"], index=False)
    from kneetrack.io.options import ReadOptions

    both, report = load_bilateral(files, ReadOptions(sync="start"))
    assert both.sampling_rate_hz == pytest.approx(100.0)
    assert report["legs"]["left"]["rate_hz"] == pytest.approx(100.0)


def test_legs_on_separate_clocks_are_aligned_by_their_turns():
    from kneetrack.io.legs_sync import legs_offset_from_turns

    rng = np.random.default_rng(0)
    t = np.arange(0, 40, 0.01)
    turn = 1.6 * np.exp(-0.5 * ((t - 18.0) / 0.8) ** 2)  # both thighs turn about the vertical together

    def thigh(phase: float, shift_s: float):
        tt = t + shift_s  # this logger's clock
        gyr = np.column_stack([3.0 * np.sin(2 * np.pi * t / 1.1 + phase), 0.3 * np.sin(2 * np.pi * t / 0.55), turn])
        acc = np.tile([0.4, -0.2, 9.8], (len(t), 1)) + rng.normal(0, 0.3, (len(t), 3))
        return tt, acc, gyr + rng.normal(0, 0.05, gyr.shape)

    lt, la, lg = thigh(0.0, 0.0)
    rt, ra, rg = thigh(np.pi, 7.3)  # the right leg half a stride out of phase, its clock 7.3 s ahead
    est = legs_offset_from_turns(lt, la, lg, rt, ra, rg)
    assert est["ok"] and est["offset_s"] == pytest.approx(-7.3, abs=0.05)
    straight = legs_offset_from_turns(lt, la, lg * [1, 1, 0], rt, ra, rg * [1, 1, 0])
    assert not straight["ok"] and "no turn" in straight["reason"]
