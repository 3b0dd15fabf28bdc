"""Physics and plausibility checks of kneetrack.simulate (the ground-truth simulator)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst
from scipy.spatial.transform import Rotation

from kneetrack.errors import InputError
from kneetrack.rotations import rot_x
from kneetrack.simulate import MOTIONS, random_athlete, simulate_continuous, simulate_session, simulate_trial
from kneetrack.simulate.athlete import axis_aligned_rotations
from kneetrack.simulate.imu import sensor_truth
from kneetrack.simulate.kinematics import forward_kinematics, smootherstep, standing

G = 9.81


def _quiet_athlete(seed: int = 0, **kw):
    """An athlete standing with exactly straight knees (neutral pose = world axes)."""
    return dataclasses.replace(random_athlete(seed, **kw), standing_knee_deg=0.0)


def _fine_truth(kin, athlete, rate_hz=4000.0):
    t = kin.t_s
    idx = np.arange(1, len(t) - 1)
    poses = forward_kinematics(athlete, kin)
    thigh = sensor_truth(t, idx, poses.R_thigh, poses.hip_m, athlete, "thigh", [])
    shank = sensor_truth(t, idx, poses.R_shank, poses.knee_m, athlete, "shank", [])
    return idx, poses, thigh, shank


# ----------------------------------------------------------------- gravity at rest
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_sensor_at_rest_reads_gravity_along_segment_up(seed):
    athlete = _quiet_athlete(seed, mounting="arbitrary" if seed % 2 else "default")
    kin = standing(np.arange(400) / 4000.0, athlete)
    _, _, thigh, shank = _fine_truth(kin, athlete)
    for seg, truth in (("thigh", thigh), ("shank", shank)):
        up_in_sensor = athlete.mount(seg).R_segment_sensor.T @ np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(truth.acc_m_s2, np.tile(G * up_in_sensor, (len(truth.acc_m_s2), 1)), atol=1e-6)
        np.testing.assert_allclose(truth.gyr_rad_s, 0.0, atol=1e-9)


def test_still_trial_reads_gravity_within_bias_and_sway():
    athlete = random_athlete(5)
    trial = simulate_trial("still", 10.0, 200.0, athlete=athlete, seed=5)
    for seg in ("thigh", "shank"):
        mean_acc = trial.recording.acc(seg).mean(axis=0)
        expected = athlete.mount(seg).R_segment_sensor.T @ np.array([0.0, 0.0, G])
        assert np.linalg.norm(mean_acc - expected) < 0.5, seg
        mean_gyr = trial.recording.gyr(seg).mean(axis=0)
        np.testing.assert_allclose(mean_gyr, athlete.imu(seg).gyr_bias_rad_s, atol=np.deg2rad(0.3))


def test_a_drifting_gyro_bias_is_the_offset_plus_the_drift_line():
    """The same trial later in a session: the gyroscopes read the same plus the bias change
    (an offset since calibration and a linear drift); nothing else changes."""
    from kneetrack.simulate import with_gyro_bias_drift

    athlete = random_athlete(5)
    later = with_gyro_bias_drift(athlete, seed=5, offset_deg_s=0.3, drift_deg_s_per_min=0.5)
    base, moved = (simulate_trial("walking", 20.0, 100.0, athlete=a, seed=5) for a in (athlete, later))
    t = base.t_s - base.t_s[0]
    for seg in ("thigh", "shank"):
        b0, b = athlete.imu(seg), later.imu(seg)
        assert np.all(np.abs(np.rad2deg(b.gyr_bias_rad_s - b0.gyr_bias_rad_s)) <= 0.3)
        assert np.all(np.abs(np.rad2deg(b.gyr_bias_drift_rad_s2) * 60) <= 0.5)
        expected = b.gyr_bias_rad_s - b0.gyr_bias_rad_s + np.outer(t, b.gyr_bias_drift_rad_s2)
        np.testing.assert_allclose(moved.recording.gyr(seg) - base.recording.gyr(seg), expected, atol=1e-12)
        np.testing.assert_array_equal(moved.recording.acc(seg), base.recording.acc(seg))


# ----------------------------------------------------------------- gyroscope
def _integrate_gyro(R0: np.ndarray, gyr_rad_s: np.ndarray, dt: float) -> np.ndarray:
    """Body-rate integration with the trapezoidal rate per step."""
    R = Rotation.from_matrix(R0)
    mid = 0.5 * (gyr_rad_s[1:] + gyr_rad_s[:-1]) * dt
    for step in Rotation.from_rotvec(mid):  # small test arrays only
        R = R * step
    return R.as_matrix()


def test_gyro_of_pure_hip_flexion_integrates_to_prescribed_rotation():
    athlete = _quiet_athlete(3)
    fs = 4000.0
    t = np.arange(int(1.2 * fs) + 2) / fs - 1 / fs
    kin = standing(t, athlete)
    flex = np.deg2rad(60.0) * smootherstep((t - 0.1) / 1.0)
    kin.hip_rad[:, 0] = flex
    idx, poses, thigh, shank = _fine_truth(kin, athlete)
    R_ss = athlete.thigh_mount.R_segment_sensor
    R_end = _integrate_gyro(R_ss, thigh.gyr_rad_s, 1 / fs)
    expected = rot_x(flex[idx[-1]]) @ R_ss
    err_deg = np.rad2deg(Rotation.from_matrix(R_end.T @ expected).magnitude())
    assert err_deg < 0.01
    # the rate itself: |omega| equals d(flex)/dt and points along the segment x axis
    rate = np.gradient(flex, 1 / fs)[idx]
    np.testing.assert_allclose(R_ss @ thigh.gyr_rad_s.T, np.vstack([rate, 0 * rate, 0 * rate]), atol=1e-4)


@pytest.mark.parametrize("motion", ["aa", "running"])
def test_gyro_integration_follows_orientation_in_complex_motion(motion):
    trial = simulate_trial(motion, 8.0, 1000.0, seed=11, keep_truth=True)
    for seg in ("thigh", "shank"):
        truth = trial.extras[f"{seg}_truth"]
        R_end = _integrate_gyro(truth.R_world_sensor[0], truth.gyr_rad_s, 1e-3)
        err_deg = np.rad2deg(Rotation.from_matrix(R_end.T @ truth.R_world_sensor[-1]).magnitude())
        assert err_deg < 0.5, (seg, err_deg)


# ----------------------------------------------------------------- accelerometer
@pytest.mark.parametrize("motion", ["walking", "running", "jumps", "squats"])
def test_specific_force_equals_differentiated_position_plus_gravity(motion):
    fs = 2000.0  # the simulator works on a 4 kHz grid; difference its positions at 0.5 ms
    trial = simulate_trial(motion, 8.0, fs, seed=4, keep_truth=True)
    for seg in ("thigh", "shank"):
        truth = trial.extras[f"{seg}_truth"]
        p = truth.position_m
        acc_world = (p[2:] - 2 * p[1:-1] + p[:-2]) * fs**2 + np.array([0.0, 0.0, G])
        acc_sensor = np.einsum("nji,nj->ni", truth.R_world_sensor[1:-1], acc_world)
        err = acc_sensor - truth.acc_m_s2[1:-1]
        assert np.sqrt(np.mean(err**2)) < 0.05, seg
        assert np.abs(err).max() < 0.05 * np.abs(truth.acc_m_s2).max() + 0.2, seg
        # the recorded signal is the truth plus bias and small noise
        rec_err = trial.recording.acc(seg) - truth.acc_m_s2 - trial.athlete.imu(seg).acc_bias_m_s2
        assert 0.02 * np.sqrt(2) < np.std(rec_err) < 0.1 * np.sqrt(2)


def test_jump_flight_is_ballistic():
    trial = simulate_trial("jumps", 20.0, 1000.0, seed=2)
    assert len(trial.events["flight"]) >= 3
    for t0, t1 in trial.events["flight"]:
        assert 0.3 < t1 - t0 < 0.55
        m = (trial.t_s > t0 + 0.02) & (trial.t_s < t1 - 0.02)
        for seg in ("thigh", "shank"):
            mag = np.linalg.norm(trial.recording.acc(seg)[m], axis=1)
            assert np.median(mag) < 2.0, seg
    # standing between jumps reads gravity
    m = trial.t_s < 0.8
    assert abs(np.median(np.linalg.norm(trial.recording.acc("thigh")[m], axis=1)) - G) < 0.3


# ----------------------------------------------------------------- truth ranges
def _cycle_stats(trial):
    out = []
    for t0, t1 in trial.events["steady_cycles"]:
        m = (trial.t_s >= t0) & (trial.t_s < t1)
        k = trial.knee_flexion_deg[m]
        pct = np.linspace(0, 100, len(k), endpoint=False)
        st = pct < 30
        sw = pct >= 50
        out.append((k[0], k[st].max(), pct[st][np.argmax(k[st])], k[sw].max(), pct[sw][np.argmax(k[sw])],
                    trial.hip_flexion_deg[m]))
    return out


GAIT_RANGES = {  # stance peak, swing peak (deg), stance peak %, swing peak %
    "walking": ((12, 24), (54, 70), (8, 22), (64, 80)),
    "jogging": ((26, 45), (75, 100), (8, 25), (60, 78)),
    "running": ((35, 50), (90, 115), (8, 25), (60, 78)),
}


@pytest.mark.parametrize("motion", ["walking", "jogging", "running"])
@pytest.mark.parametrize("seed", [0, 7])
def test_gait_knee_truth_has_published_shape(motion, seed):
    trial = simulate_trial(motion, 15.0, 200.0, seed=seed)
    (st_lo, st_hi), (sw_lo, sw_hi), (stp_lo, stp_hi), (swp_lo, swp_hi) = GAIT_RANGES[motion]
    stats = _cycle_stats(trial)
    assert len(stats) >= 8
    peaks = []
    for ic, st, st_pct, sw, sw_pct, hip in stats:
        assert st_lo <= st <= st_hi and sw_lo <= sw <= sw_hi
        assert stp_lo <= st_pct <= stp_hi and swp_lo <= sw_pct <= swp_hi
        assert ic < st - 5
        peaks.append(sw)
        if motion == "walking":
            assert 20 <= hip[0] <= 36 and -18 <= hip.min() <= -6
    assert np.std(peaks) > 0.3  # no two strides are equal
    t_c = np.diff(trial.events["initial_contact_s"])
    assert 0.005 < np.std(t_c) / np.mean(t_c) < 0.05


def test_walking_stride_time_and_standing_ends():
    trial = simulate_trial("walking", 20.0, 100.0, seed=3)
    stride = np.diff(trial.events["initial_contact_s"]).mean()
    assert 1.0 <= stride <= 1.25
    for m in (trial.t_s < 0.95, trial.t_s > trial.t_s[-1] - 0.95):
        assert np.ptp(trial.knee_flexion_deg[m]) < 1.5
        assert np.ptp(trial.recording.gyr("shank")[m], axis=0).max() < 0.1


def test_exercise_truth_ranges():
    athlete = random_athlete(9)
    sq = simulate_trial("squats", 20.0, 200.0, athlete=athlete, seed=1)
    for t0, t1 in sq.events["repetitions"]:
        m = (sq.t_s >= t0) & (sq.t_s < t1)
        assert 75 <= sq.knee_flexion_deg[m].max() <= 105
        assert 60 <= sq.hip_flexion_deg[m].max() <= 95
        assert 2.5 * 0.9 <= t1 - t0 <= 3.5 * 1.1
    jp = simulate_trial("jumps", 20.0, 200.0, athlete=athlete, seed=1)
    for (t0, t1), (f0, f1) in zip(jp.events["repetitions"], jp.events["flight"]):
        before = (jp.t_s >= t0) & (jp.t_s < f0)
        after = (jp.t_s >= f1) & (jp.t_s < t1)
        during = (jp.t_s >= f0) & (jp.t_s < f1)
        assert 54 <= jp.knee_flexion_deg[before].max() <= 100
        assert 36 <= jp.knee_flexion_deg[after].max() <= 77
        assert jp.knee_flexion_deg[during].max() < 20
    aa = simulate_trial("aa", 20.0, 200.0, athlete=athlete, seed=1)
    assert aa.knee_flexion_deg.max() < 4.0 and aa.knee_flexion_deg.min() > -1.0
    assert len(aa.events["repetitions"]) >= 6
    still = simulate_trial("still", 10.0, 200.0, athlete=athlete, seed=1)
    assert np.ptp(still.knee_flexion_deg) < 2.0


# ----------------------------------------------------------------- legs, seeds, sizes
@pytest.mark.parametrize("side", ["left", "right"])
def test_hip_sign_conventions_follow_the_side(side):
    athlete = _quiet_athlete(2, side=side)
    lat = 1.0 if side == "right" else -1.0
    t = np.array([0.0, 1e-3, 2e-3])
    kin = standing(t, athlete)
    kin.hip_rad[:, 1] = np.deg2rad(20.0)  # abduction
    poses = forward_kinematics(athlete, kin)
    ankle = poses.knee_m + np.einsum("nij,j->ni", poses.R_shank, [0.0, 0.0, -athlete.shank_length_m])
    neutral_ankle_x = forward_kinematics(athlete, standing(t, athlete)).knee_m[0, 0]  # straight leg
    assert lat * (ankle[0, 0] - neutral_ankle_x) > 0.25 * athlete.shank_length_m  # foot moves laterally
    kin = standing(t, athlete)
    kin.hip_rad[:, 2] = np.deg2rad(15.0)  # internal rotation: anterior side turns medially
    anterior = forward_kinematics(athlete, kin).R_thigh[0] @ np.array([0.0, 1.0, 0.0])
    assert -lat * anterior[0] == pytest.approx(np.sin(np.deg2rad(15.0)))
    kin = standing(t, athlete)
    kin.hip_rad[:, 0] = np.deg2rad(30.0)  # flexion: knee moves anterior
    kin.knee_rad[:] = np.deg2rad(40.0)  # knee flexion: ankle behind the knee
    poses = forward_kinematics(athlete, kin)
    ankle = poses.knee_m + np.einsum("nij,j->ni", poses.R_shank, [0.0, 0.0, -athlete.shank_length_m])
    assert poses.knee_m[0, 1] - poses.hip_m[0, 1] == pytest.approx(athlete.thigh_length_m * np.sin(np.deg2rad(30.0)))
    assert ankle[0, 1] < poses.knee_m[0, 1]


def test_aa_lifts_the_leg_sideways_with_a_nearly_straight_knee():
    for side, lat in (("right", 1.0), ("left", -1.0)):
        trial = simulate_trial("aa", 10.0, 200.0, athlete=random_athlete(3, side=side), seed=3, keep_truth=True)
        knee_x = trial.extras["poses_at_samples"]["knee_m"][:, 0]
        lift = lat * (knee_x - knee_x[0])
        L = trial.athlete.thigh_length_m
        assert np.sin(np.deg2rad(20.0)) * L < lift.max() < np.sin(np.deg2rad(40.0)) * L
        # the thigh turns about the antero-posterior axis: the shank gyro is mostly along segment y
        gyr_seg = np.einsum("ij,nj->ni", trial.athlete.shank_mount.R_segment_sensor,
                            trial.extras["shank_truth"].gyr_rad_s)
        moving = np.linalg.norm(gyr_seg, axis=1) > 0.3
        assert np.mean(np.abs(gyr_seg[moving, 1]) / np.linalg.norm(gyr_seg[moving], axis=1)) > 0.9


@pytest.mark.parametrize("side", ["left", "right"])
def test_both_legs_give_positive_flexion_in_the_sensor_data(side):
    athlete = random_athlete(4, side=side, mounting="aligned")
    trial = simulate_trial("walking", 6.0, 1000.0, athlete=athlete, seed=4, keep_truth=True)
    assert trial.recording.side == side
    assert trial.knee_flexion_deg.max() > 50
    # knee flexion rate = thigh x-rate - shank x-rate (sensor frame = segment frame here)
    rel = trial.extras["thigh_truth"].gyr_rad_s[:, 0] - trial.extras["shank_truth"].gyr_rad_s[:, 0]
    integ = np.rad2deg(np.cumsum(rel) * 1e-3)
    truth = trial.knee_flexion_deg - trial.knee_flexion_deg[0]
    assert np.corrcoef(integ, truth)[0, 1] > 0.99
    assert np.abs(integ - truth).max() < 8.0


def test_deterministic_for_a_seed_and_different_between_seeds():
    a = simulate_trial("running", 5.0, 250.0, seed=21)
    b = simulate_trial("running", 5.0, 250.0, seed=21)
    c = simulate_trial("running", 5.0, 250.0, seed=22)
    np.testing.assert_array_equal(a.recording.shank_acc_m_s2, b.recording.shank_acc_m_s2)
    np.testing.assert_array_equal(a.knee_flexion_deg, b.knee_flexion_deg)
    assert not np.allclose(a.knee_flexion_deg, c.knee_flexion_deg)
    same_athlete = simulate_trial("running", 5.0, 250.0, athlete=a.athlete, seed=23)
    assert not np.allclose(a.recording.thigh_gyr_rad_s, same_athlete.recording.thigh_gyr_rad_s)


def test_random_athletes_are_in_range_and_vary():
    rots = axis_aligned_rotations()
    lengths = []
    for seed in range(30):
        ath = random_athlete(seed)
        assert 0.38 <= ath.thigh_length_m <= 0.50 and 0.36 <= ath.shank_length_m <= 0.48
        lengths.append(ath.thigh_length_m)
        for seg in ("thigh", "shank"):
            R = ath.mount(seg).R_segment_sensor
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
            mis = min(np.rad2deg(Rotation.from_matrix(b.T @ R).magnitude()) for b in rots)
            assert mis <= 20.0 + 1e-6
            assert np.all(np.abs(np.rad2deg(ath.imu(seg).gyr_bias_rad_s)) <= 2.0)
        assert ath.thigh_mount.position_m[2] < -0.15 and ath.shank_mount.position_m[2] < 0
    assert np.std(lengths) > 0.02
    assert len(rots) == 24 and len({tuple(np.round(r, 6).ravel()) for r in rots}) == 24


@pytest.mark.parametrize("duration_s,rate_hz", [(12.3, 250.0), (5.0, 1000.0), (3.0, 60.0), (2.5, 4000.0)])
def test_durations_and_rates_are_honoured(duration_s, rate_hz):
    trial = simulate_trial("walking", duration_s, rate_hz, seed=1)
    assert len(trial.recording) == round(duration_s * rate_hz)
    assert trial.recording.sampling_rate_hz == pytest.approx(rate_hz, rel=1e-9)
    assert trial.t_s[0] == 0.0
    shifted = simulate_trial("still", 2.0, rate_hz, seed=1, t0_s=100.0)
    assert shifted.t_s[0] == 100.0


def test_ranges_are_clipped():
    base = random_athlete(6)
    imu = dataclasses.replace(base.shank_imu, gyr_range_rad_s=3.0)
    tissue = dataclasses.replace(base.shank_tissue, amplitude_m=0.02)
    athlete = dataclasses.replace(base, shank_imu=imu, shank_tissue=tissue)
    trial = simulate_trial("running", 5.0, 1000.0, athlete=athlete, seed=6)
    acc, gyr = trial.recording.shank_acc_m_s2, trial.recording.shank_gyr_rad_s
    assert np.abs(acc).max() == pytest.approx(16 * G)
    assert np.abs(gyr).max() == pytest.approx(3.0)
    assert (np.abs(acc) >= 16 * G - 1e-9).sum() > 5


def test_bad_arguments_raise_input_errors():
    with pytest.raises(InputError, match="unknown motion"):
        simulate_trial("swimming", 5.0)
    with pytest.raises(InputError, match="positive"):
        simulate_trial("walking", -1.0)
    with pytest.raises(InputError, match="positive"):
        simulate_trial("walking", 5.0, sampling_rate_hz=0)
    with pytest.raises(InputError):
        random_athlete(1, side="middle")


# ----------------------------------------------------------------- sessions
def test_continuous_segments_have_the_true_ranges():
    trial = simulate_continuous(seed=3, motions=("walking", "jumps"), sampling_rate_hz=200.0,
                                still_s=5.0, aa_s=10.0, motion_s=12.0, settle_s=2.0, transition_s=2.0)
    durs = [5.0, 2.0, 10.0, 2.0, 12.0, 2.0, 12.0]
    assert len(trial.recording) == round(sum(durs) * 200.0)
    # segments cover the recording without gaps; the moving parts are trimmed to the motion
    assert trial.segments[0] == ("still", 0.0, 5.0)
    for a, b in zip(trial.segments[:-1], trial.segments[1:]):
        assert a[2] == pytest.approx(b[1])
    assert trial.segments[-1][2] == pytest.approx(sum(durs))
    seg = {s[0]: s for s in trial.segments if s[0] != "standing"}
    assert list(seg) == ["still", "aa", "walking", "jumps"]
    parts = {"aa": (7.0, 17.0), "walking": (19.0, 31.0), "jumps": (33.0, 45.0)}
    for label, (p0, p1) in parts.items():
        assert p0 < seg[label][1] < seg[label][2] < p1  # inside its part, lead-in/out standing excluded
    assert seg["aa"][1] == pytest.approx(trial.events["repetitions"][0][0])

    def part(label):
        return (trial.t_s >= seg[label][1]) & (trial.t_s < seg[label][2])
    standing = np.zeros(len(trial.t_s), bool)
    for lab, t0, t1 in trial.segments:
        if lab == "standing":
            standing |= (trial.t_s >= t0) & (trial.t_s < t1)
    assert trial.knee_flexion_deg[part("still")].max() < 3
    assert trial.knee_flexion_deg[standing].max() < 5
    assert trial.knee_flexion_deg[part("walking")].max() > 50
    assert trial.knee_flexion_deg[part("aa")].max() < 4
    assert all(seg["jumps"][1] < t < seg["jumps"][2] for t, _ in trial.events["flight"])
    assert all(19.0 < t < 31.0 for t in trial.events["initial_contact_s"])
    assert all(seg["walking"][1] <= a and b <= seg["walking"][2] for a, b in trial.events["steady_cycles"])
    # no spike at the part boundaries (all parts meet in quiet standing)
    for t0 in (5.0, 7.0, 17.0, 19.0, 31.0, 33.0):
        m = np.abs(trial.t_s - t0) < 0.3
        assert np.abs(np.linalg.norm(trial.recording.acc("shank")[m], axis=1) - G).max() < 1.0


def test_session_has_all_motions_with_default_durations():
    session = simulate_session(random_athlete(2), seed=2, sampling_rate_hz=50.0)
    assert set(session) == set(MOTIONS)
    assert session["still"].recording.duration_s == pytest.approx(10.0 - 1 / 50.0)
    assert session["aa"].recording.duration_s == pytest.approx(20.0 - 1 / 50.0)
    assert session["jumps"].recording.duration_s == pytest.approx(30.0 - 1 / 50.0)
    assert session["walking"].recording.meta["motion"] == "walking"


def test_thirty_seconds_at_1000hz_is_fast():
    simulate_trial("walking", 2.0, 1000.0, seed=0)  # warm-up
    t = time.perf_counter()
    simulate_trial("running", 30.0, 1000.0, seed=1)
    assert time.perf_counter() - t < 3.0


# ----------------------------------------------------------------- CLI and sample sessions
def test_cli_writes_trial_truth_session_and_continuous(tmp_path, capsys):
    from kneetrack.cli import main
    from kneetrack.io.native_csv import read_angle_csv, read_native_csv

    out, truth = tmp_path / "walk.csv", tmp_path / "walk_truth.csv"
    assert main(["simulate", "--motion", "walking", "--duration", "4", "--seed", "5", "--rate", "200",
                 "--side", "left", "--athlete-seed", "8", "-o", str(out), "--truth", str(truth)]) == 0
    rec = read_native_csv(out, side="left")
    t, k = read_angle_csv(truth)
    assert len(rec) == len(t) == 800
    lib = simulate_trial("walking", 4.0, 200.0, athlete=random_athlete(8, side="left"), seed=5)
    np.testing.assert_allclose(k, lib.knee_flexion_deg, atol=1e-5)
    np.testing.assert_allclose(rec.shank_gyr_rad_s, lib.recording.shank_gyr_rad_s, rtol=1e-7, atol=1e-9)

    sess = tmp_path / "sess"
    assert main(["simulate", "--session", str(sess), "--seed", "1", "--rate", "50", "--duration", "6"]) == 0
    for motion in MOTIONS:
        assert (sess / f"{motion}.csv").is_file() and (sess / f"{motion}_truth.csv").is_file()
    assert len(read_native_csv(sess / "still.csv")) == 500  # still keeps its 10 s
    assert len(read_native_csv(sess / "running.csv")) == 300
    import json
    assert json.loads((sess / "athlete.json").read_text())["athlete"]["seed"] == 1

    cont = tmp_path / "cont" / "all.csv"
    cont.parent.mkdir()
    assert main(["simulate", "--continuous", "--duration", "5", "--rate", "50", "-o", str(cont)]) == 0
    segs = json.loads((cont.parent / "segments.json").read_text())["segments"]
    assert [s["label"] for s in segs if s["label"] != "standing"][:3] == ["still", "aa", "walking"]
    assert len(read_native_csv(cont)) == round(segs[-1]["t1_s"] * 50)


def test_cli_errors_are_one_line_messages(tmp_path, capsys):
    from kneetrack.cli import main

    assert main(["simulate", "--motion", "walking"]) == 1
    assert "-o" in capsys.readouterr().err
    assert main(["simulate", "--motion", "walking", "-o", str(tmp_path / "x.csv"), "--rate", "-5"]) == 1
    assert "--rate" in capsys.readouterr().err


def test_sample_session_is_present_small_and_regenerable():
    from conftest import REPO
    from kneetrack.io.native_csv import read_angle_csv, read_native_csv

    folder = REPO / "sample_sessions" / "athlete-01"
    if not folder.is_dir():
        pytest.skip("sample_sessions/athlete-01 not generated (python scripts/make_sample_sessions.py)")
    assert sum(f.stat().st_size for f in folder.iterdir()) < 15e6
    assert "simulated" in (folder / "README.md").read_text().lower()
    for motion in MOTIONS:
        rec = read_native_csv(folder / f"{motion}.csv")
        t, _ = read_angle_csv(folder / f"{motion}_truth.csv")
        assert len(rec) == len(t) and rec.sampling_rate_hz == pytest.approx(500.0)
    # the files are what the simulator produces today (regenerate them after a change)
    still = simulate_trial("still", 10.0, 500.0, athlete=random_athlete(1), seed=1)
    np.testing.assert_allclose(read_native_csv(folder / "still.csv").thigh_acc_m_s2,
                               still.recording.thigh_acc_m_s2, rtol=1e-7, atol=1e-8)


@settings(max_examples=15, deadline=None)
@given(seed=hst.integers(0, 2**31 - 1), motion=hst.sampled_from(MOTIONS), duration_s=hst.floats(0.3, 6.0),
       rate_hz=hst.sampled_from([50.0, 100.0, 250.0, 1000.0]), side=hst.sampled_from(["left", "right"]),
       mounting=hst.sampled_from(["default", "aligned", "arbitrary"]))
def test_any_seed_motion_duration_and_rate_gives_a_valid_trial(seed, motion, duration_s, rate_hz, side, mounting):
    athlete = random_athlete(seed % 1000, side=side, mounting=mounting)
    trial = simulate_trial(motion, duration_s, rate_hz, athlete=athlete, seed=seed)
    n = round(duration_s * rate_hz)
    assert len(trial.recording) == len(trial.knee_flexion_deg) == n
    assert np.all(np.isfinite(trial.knee_flexion_deg)) and trial.knee_flexion_deg.min() > -3.0
    assert trial.knee_flexion_deg.max() < 125.0
    for seg in ("thigh", "shank"):
        assert np.abs(trial.recording.acc(seg)).max() <= 16 * G + 1e-9
        # the first sample is quiet standing: gravity along the segment's up axis (bias, sway aside)
        up = athlete.mount(seg).R_segment_sensor.T @ np.array([0.0, 0.0, G])
        assert np.linalg.norm(trial.recording.acc(seg)[0] - up) < 1.0
