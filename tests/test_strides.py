"""Stride and repetition segmentation (kneetrack.strides): synthetic invariants, the
simulator's known gait events and repetitions, and the real gaittoolbox walking files."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack import strides
from kneetrack.errors import InputError

simulate = pytest.importorskip("kneetrack.simulate", reason="the simulator (kneetrack.simulate) is not installed")


def _sim(motion, seed, rate_hz=100.0, duration_s=20.0, side="right"):
    return simulate.simulate_trial(motion, duration_s, sampling_rate_hz=rate_hz,
                                   athlete=simulate.random_athlete(seed, side=side), seed=seed)


def _ic_errors_s(detected, truth, t_min_s=2.0):
    detected = np.asarray(detected)
    truth = np.asarray([x for x in truth if x > t_min_s])  # the first contacts are in the start-up ramp
    return np.array([detected[np.argmin(np.abs(detected - x))] - x for x in truth])


# ------------------------------------------------------------ basic invariants
def test_local_maxima_and_plateaus():
    x = np.array([0, 1, 0, 2, 2, 1, 3, 3, 4, 0, 5.0])
    assert strides.local_maxima(x).tolist() == [1, 3, 8]
    assert strides.local_maxima(np.ones(5)).tolist() == []


def test_moving_average_is_zero_phase_and_keeps_the_input():
    x = np.sin(np.linspace(0, 6 * np.pi, 600))
    before = x.copy()
    y = strides.moving_average(x, 11)
    np.testing.assert_array_equal(x, before)
    assert np.argmax(y[:200]) == pytest.approx(np.argmax(x[:200]), abs=1)


def test_sagittal_rate_finds_the_axis_and_sign():
    rng = np.random.default_rng(0)
    t = np.arange(0, 10, 0.01)
    # asymmetric rate: big positive swing peaks, small negative dips, on a tilted axis
    w = 6 * np.clip(np.sin(2 * np.pi * t), 0, None) ** 3 - 1.5 * np.clip(-np.sin(2 * np.pi * t), 0, None)
    axis = np.array([0.2, -0.9, 0.4]) / np.linalg.norm([0.2, -0.9, 0.4])
    gyr = -w[:, None] * axis[None, :] + rng.normal(0, 0.05, (len(t), 3))
    rate = strides.sagittal_rate(gyr)
    assert np.corrcoef(rate, w)[0, 1] > 0.99
    rate_given = strides.sagittal_rate(gyr, shank_axis=axis)  # the flipped axis is signed back
    assert np.corrcoef(rate_given, w)[0, 1] > 0.99


def test_bad_shapes_raise_input_errors():
    with pytest.raises(InputError):
        strides.gait_strides(np.arange(10.0), np.zeros(9), np.zeros((10, 3)))
    with pytest.raises(InputError):
        strides.sagittal_rate(np.zeros((10, 2)))
    with pytest.raises(InputError):
        strides.analyse("dance", np.arange(20.0), np.zeros(20))


def test_no_motion_gives_no_strides_or_repetitions():
    t = np.arange(0, 20, 0.01)
    rng = np.random.default_rng(1)
    for kind in ("gait", "squats", "jumps", "auto"):
        out = strides.analyse(kind, t, rng.normal(0, 0.5, len(t)), rng.normal(0, 0.01, (len(t), 3)))
        assert out["items"] == [] and out["cycle"] is None, kind


# ------------------------------------------------------------------ simulator
@pytest.mark.parametrize("motion", ["walking", "jogging", "running"])
def test_initial_contacts_match_the_simulator_at_1000_hz(motion):
    tr = _sim(motion, seed=3, rate_hz=1000.0, duration_s=10.0, side="left")
    rec = tr.recording
    out = strides.gait_strides(rec.t_s, tr.knee_flexion_deg, rec.shank_gyr_rad_s, shank_acc_m_s2=rec.shank_acc_m_s2)
    err = _ic_errors_s(out["events"]["initial_contact_s"], tr.events["initial_contact_s"])
    assert np.abs(err).max() < 0.030, err


@pytest.mark.parametrize("motion", ["walking", "running"])
@pytest.mark.parametrize("seed", [1, 2])
def test_strides_match_the_simulator_at_100_hz(motion, seed):
    tr = _sim(motion, seed=seed)
    rec = tr.recording
    out = strides.gait_strides(rec.t_s, tr.knee_flexion_deg, rec.shank_gyr_rad_s, shank_acc_m_s2=rec.shank_acc_m_s2)
    err = _ic_errors_s(out["events"]["initial_contact_s"], tr.events["initial_contact_s"])
    assert np.median(np.abs(err)) < 0.030 and np.percentile(np.abs(err), 90) < 0.040, err
    truth_ic = np.asarray(tr.events["initial_contact_s"])
    truth_times = np.diff(truth_ic)
    steady = [(a, b) for a, b in tr.events["steady_cycles"]]
    assert len(out["items"]) >= len(steady) - 1
    # per-stride metrics against the truth angle over the true cycles
    st = np.array([it["stride_time_s"] for it in out["items"]])
    assert np.median(st) == pytest.approx(np.median(truth_times), abs=0.02)
    s = out["summary"]
    assert s["cadence_steps_per_min"] == pytest.approx(120 / np.mean(truth_times[1:]), rel=0.03)
    t, knee = rec.t_s, tr.knee_flexion_deg
    swing_truth = [knee[(t >= a) & (t < b)].max() for a, b in steady]
    assert s["peak_swing_flexion_deg_mean"] == pytest.approx(np.mean(swing_truth), abs=1.5)
    for it in out["items"]:
        m = (t >= it["t_start_s"]) & (t <= it["t_end_s"])
        assert it["range_of_motion_deg"] == pytest.approx(np.ptp(knee[m]), abs=1.5)
        stance = m & (t <= it["t_start_s"] + 0.4 * it["stride_time_s"])
        assert it["peak_stance_flexion_deg"] <= knee[stance].max() + 0.5
        assert it["peak_stance_flexion_deg"] < it["peak_swing_flexion_deg"]
    cyc = out["cycle"]
    assert cyc["pct"][0] == 0 and cyc["pct"][-1] == 100 and len(cyc["pct"]) == 101
    assert len(cyc["mean_deg"]) == 101 and len(cyc["curves_deg"]) == len(out["items"])
    # the cycle starts and ends at contact, near extension; the swing peak lies at 60-85 %
    assert 60 <= int(np.argmax(cyc["mean_deg"])) <= 85


def test_gait_with_the_calibrated_axis_gives_the_same_events():
    from kneetrack.calibration import calibrate

    ath = simulate.random_athlete(5)
    still = simulate.simulate_trial("still", 10.0, sampling_rate_hz=100.0, athlete=ath, seed=5).recording
    aa = simulate.simulate_trial("aa", 20.0, sampling_rate_hz=100.0, athlete=ath, seed=5).recording
    tr = simulate.simulate_trial("walking", 20.0, sampling_rate_hz=100.0, athlete=ath, seed=5)
    cal = calibrate(still, aa, side="right")
    rec = tr.recording
    a = strides.gait_strides(rec.t_s, tr.knee_flexion_deg, rec.shank_gyr_rad_s, shank_acc_m_s2=rec.shank_acc_m_s2,
                             shank_axis=cal.flexion_axis_shank)
    err = _ic_errors_s(a["events"]["initial_contact_s"], tr.events["initial_contact_s"])
    assert np.median(np.abs(err)) < 0.030


@pytest.mark.parametrize("motion,kind", [("squats", "squats"), ("jumps", "jumps")])
@pytest.mark.parametrize("seed", [1, 2])
def test_repetitions_match_the_simulator(motion, kind, seed):
    tr = _sim(motion, seed=seed)
    t, knee = tr.recording.t_s, tr.knee_flexion_deg
    out = strides.analyse(kind, t, knee, tr.recording.shank_gyr_rad_s)
    reps = [(a, b) for a, b in tr.events["repetitions"] if b < t[-1] - 0.2]
    assert out["kind"] == "repetitions"
    assert len(out["items"]) == len(reps)
    for it, (a, b) in zip(out["items"], reps):
        assert a - 0.1 <= it["t_peak_s"] <= b
        truth_peak = knee[(t >= a) & (t <= b)].max()
        assert it["peak_flexion_deg"] == pytest.approx(truth_peak, abs=1.0)
    assert out["summary"]["count"] == len(reps)


def test_auto_picks_gait_for_running_and_nothing_for_standing():
    run = _sim("running", seed=4, duration_s=15.0)
    r = run.recording
    assert strides.analyse("auto", r.t_s, run.knee_flexion_deg, r.shank_gyr_rad_s, shank_acc_m_s2=r.shank_acc_m_s2
                           )["kind"] == "gait"
    still = _sim("still", seed=4, duration_s=10.0)
    assert strides.analyse("auto", still.recording.t_s, still.knee_flexion_deg,
                           still.recording.shank_gyr_rad_s)["kind"] == "none"


def test_inputs_are_not_mutated():
    tr = _sim("walking", seed=1, duration_s=10.0)
    rec = tr.recording
    knee = tr.knee_flexion_deg.copy()
    gyr = np.array(rec.shank_gyr_rad_s)
    strides.analyse("gait", rec.t_s, knee, gyr)
    np.testing.assert_array_equal(knee, tr.knee_flexion_deg)
    np.testing.assert_array_equal(gyr, rec.shank_gyr_rad_s)


# ------------------------------------------------------------------ real data
@pytest.mark.realdata
@pytest.mark.parametrize("side,thigh,shank", [("right", "00B40C3C", "00B40C35"), ("left", "00B40C45", "00B40BA5")])
def test_real_walking_strides_line_up_with_the_optical_reference(shared_data, side, thigh, shank):
    """gaittoolbox S02 walk (Xsens MTw 100 Hz, Vicon reference): the initial contacts found in
    the IMU data lie at the end of swing of the optical knee angle (its extension minimum
    +-120 ms for at least 80 %, +-200 ms for all), and each stride holds one swing peak of the
    optical angle."""
    loaders = pytest.importorskip("kneetrack.io.loaders", reason="the readers are not installed")
    folder = shared_data / "real" / "gaittoolbox-S02-walk"
    if not folder.is_dir():
        pytest.skip(f"{folder} is not present")
    rec, _ = loaders.read_recording(thigh=folder / f"S02-Trial-Walk-1-000_{thigh}.txt",
                                    shank=folder / f"S02-Trial-Walk-1-000_{shank}.txt", side=side)
    ref = np.genfromtxt(folder / "reference.csv", delimiter=",", names=True)
    t_ref, knee_ref = ref["t_s"], ref[f"knee_flexion_{side}_deg"]
    knee_on_imu = np.interp(rec.t_s, t_ref, knee_ref)  # the metrics here are about the events
    out = strides.gait_strides(rec.t_s, knee_on_imu, rec.shank_gyr_rad_s, shank_acc_m_s2=rec.shank_acc_m_s2)
    ics = [x for x in out["events"]["initial_contact_s"] if t_ref[0] + 0.4 < x < t_ref[-1] - 0.1]
    assert len(ics) >= 5
    lags = []
    for ic in ics:
        w = (t_ref > ic - 0.35) & (t_ref < ic + 0.2)
        lags.append(ic - t_ref[w][np.argmin(knee_ref[w])])
    lags = np.abs(lags)
    # a step of the turn lands on a flexed knee (its extension minimum comes later): allow one in five
    assert np.mean(lags <= 0.12) >= 0.8 and lags.max() <= 0.2, lags
    inside = [it for it in out["items"] if it["t_start_s"] >= t_ref[0] and it["t_end_s"] <= t_ref[-1]]
    assert len(inside) >= 3
    for it in inside:
        assert 1.1 <= it["stride_time_s"] <= 1.8
        m = (t_ref >= it["t_start_s"]) & (t_ref <= it["t_end_s"])
        peaks = strides.local_maxima(knee_ref[m])
        assert int(np.sum(knee_ref[m][peaks] > 40)) == 1
        assert it["peak_swing_flexion_deg"] == pytest.approx(knee_ref[m].max(), abs=0.5)


def test_speed_changes_in_one_recording_keep_each_bouts_strides():
    """A continuous session (still, AA, walking, jogging, running, squats): each gait bout keeps its
    strides (judged against its own neighbours), and none are found while standing or squatting."""
    tr = simulate.simulate_continuous(seed=3, sampling_rate_hz=100.0,
                                      motions=("walking", "jogging", "running", "squats"), motion_s=20.0)
    rec = tr.recording
    out = strides.gait_strides(rec.t_s, tr.knee_flexion_deg, rec.shank_gyr_rad_s, shank_acc_m_s2=rec.shank_acc_m_s2)
    truth = np.asarray(tr.events["initial_contact_s"])
    for label, t0, t1 in tr.segments:
        n_found = sum(1 for it in out["items"] if t0 <= it["t_start_s"] < t1)
        if label in ("walking", "jogging", "running"):
            n_true = int(np.sum((truth >= t0) & (truth < t1)))
            assert n_found >= n_true - 2, (label, n_found, n_true)
        elif label in ("still", "aa", "squats"):
            assert n_found == 0, (label, n_found)
    err = _ic_errors_s(out["events"]["initial_contact_s"], truth)
    assert np.percentile(np.abs(err), 90) < 0.040
