"""The fusion estimator: stream equals batch for any packet split; a known hinge motion
gives the known angle; calibration from the motion recovers it without still/AA."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from kneetrack.calibration import Calibration
from kneetrack.estimators.fusion import StreamingKneeEstimator
from kneetrack.pipeline import process
from kneetrack.recording import Recording
from kneetrack.rotations import rot_x, rot_y

FS = 500.0
MOUNT_T = Rotation.from_euler("xyz", [80, -15, 100], degrees=True).as_matrix()
MOUNT_S = Rotation.from_euler("xyz", [-70, 10, -40], degrees=True).as_matrix()


def hinge_motion(dur=20.0, stand=2.0, seed=0, side="right", knee_deg=None):
    """Thigh swinging at the hip (flexion + a little abduction), knee flexing as a hinge, a 2 s
    stand at the start; IMU signals by differentiating positions. ``knee_deg(t, ramp, phase)``:
    another knee angle (deg) than 2-62 deg from a straight-legged stand."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(dur * FS)) / FS
    ramp = np.clip((t - stand) / 1.0, 0, 1)
    f = 0.9
    hip = ramp * (np.radians(10) + np.radians(22) * np.sin(2 * np.pi * f * t))
    abd = ramp * np.radians(4) * np.sin(2 * np.pi * f * t + 1.0)
    knee = (ramp * (np.radians(32) - np.radians(30) * np.cos(2 * np.pi * f * t - 0.8)) if knee_deg is None
            else np.radians(knee_deg(t, ramp, 2 * np.pi * f * t)))
    R_t = np.array([rot_x(h) @ rot_y(a) for h, a in zip(hip, abd)])
    R_s = np.array([Rt @ rot_x(-k) for Rt, k in zip(R_t, knee)])
    knee_c = np.einsum("nij,j->ni", R_t, [0, 0, -0.45])
    p_t = np.einsum("nij,j->ni", R_t, [0.07, 0.0, -0.22])
    p_s = knee_c + np.einsum("nij,j->ni", R_s, [0.04, 0.05, -0.15])
    return imu_recording(t, (R_t, p_t), (R_s, p_s), rng, side), np.degrees(knee)


def imu_recording(t, thigh, shank, rng, side="right"):
    """A Recording from each segment's (world rotation, sensor position) per sample, the sensors
    mounted MOUNT_T / MOUNT_S: rates and specific forces by differentiation, plus white noise."""
    out = {}
    for seg, (R, p), M in (("thigh", thigh, MOUNT_T), ("shank", shank, MOUNT_S)):
        R_ws = R @ M
        dR = np.einsum("nji,njk->nik", R_ws[:-1], R_ws[1:])
        w = Rotation.from_matrix(dR).as_rotvec() * FS
        w = np.vstack([w[:1], 0.5 * (w[1:] + w[:-1]), w[-1:]])
        acc_w = np.gradient(np.gradient(p, t, axis=0), t, axis=0) + [0, 0, 9.81]
        out[seg + "_acc"] = np.einsum("nji,nj->ni", R_ws, acc_w) + 0.02 * rng.standard_normal((len(t), 3))
        out[seg + "_gyr"] = w + np.radians(0.1) * rng.standard_normal((len(t), 3))
    return Recording(t, out["thigh_acc"], out["thigh_gyr"], out["shank_acc"], out["shank_gyr"], side=side)


CAL = Calibration(MOUNT_T, MOUNT_S, side="right", source="test")  # sensor -> segment


def test_known_hinge_motion_with_true_calibration():
    rec, truth = hinge_motion()
    est = StreamingKneeEstimator(CAL, FS).batch(rec)
    err = est - truth
    assert np.sqrt(np.mean(err[int(3 * FS):] ** 2)) < 1.0


CAL_BIAS = Calibration(MOUNT_T, MOUNT_S, side="right", source="test", gyr_bias_thigh_rad_s=np.zeros(3),
                       gyr_bias_shank_rad_s=np.zeros(3))  # with a known gyro bias (zero here)
SHORT_HOLD = {"moving_start_bias_hold_s": 1.0}


def crop(rec: Recording, t0_s: float) -> Recording:
    """The recording from t0_s on: one that starts in motion."""
    return rec.take(rec.t_s >= t0_s)


def start_case(case: str) -> tuple[Recording, Calibration, dict]:
    """A recording that starts with 4 s at rest (longer than VQF's own averaging time, so the
    filter must remember that it is still averaging), or in motion with a known bias (motion
    bias estimation held for 1 s): both switch the filter mid-stream."""
    rec, _ = hinge_motion(dur=8.0, stand=4.0)
    return (rec, CAL, {}) if case == "rest" else (crop(rec, 5.0), CAL_BIAS, SHORT_HOLD)


@pytest.mark.parametrize("case", ["rest", "moving"])
@settings(max_examples=15, deadline=None)
@given(cuts=st.lists(st.integers(1, 1500), min_size=1, max_size=12))
def test_stream_equals_batch_for_any_packet_split(case, cuts):
    rec, cal, params = start_case(case)
    batch = StreamingKneeEstimator(cal, FS, params).batch(rec)
    est = StreamingKneeEstimator(cal, FS, params)
    edges = np.unique(np.clip(np.cumsum(cuts), 0, len(rec)))
    parts, start = [], 0
    for stop in list(edges) + [len(rec)]:
        if stop > start:
            parts.append(est.step(rec.thigh_acc_m_s2[start:stop], rec.thigh_gyr_rad_s[start:stop],
                                  rec.shank_acc_m_s2[start:stop], rec.shank_gyr_rad_s[start:stop]))
            start = stop
    assert np.array_equal(np.concatenate(parts), batch)


@pytest.mark.parametrize(("case", "at_s"), [("rest", 0.3), ("rest", 1.5), ("rest", 3.5), ("rest", 5.0),
                                           ("moving", 0.3), ("moving", 1.5), ("moving", 2.5)])
def test_state_roundtrip_resumes_exactly(case, at_s):
    """Resuming from a saved state (a server restart) before and after the switches (the rest
    ends at 4 s, the bias hold at 1 s)."""
    rec, cal, params = start_case(case)
    full = StreamingKneeEstimator(cal, FS, params).batch(rec)
    a = StreamingKneeEstimator(cal, FS, params)
    h = int(at_s * FS)
    a.step(rec.thigh_acc_m_s2[:h], rec.thigh_gyr_rad_s[:h], rec.shank_acc_m_s2[:h], rec.shank_gyr_rad_s[:h])
    b = StreamingKneeEstimator(cal, FS, params)
    b.set_state(a.get_state())
    rest = b.step(rec.thigh_acc_m_s2[h:], rec.thigh_gyr_rad_s[h:], rec.shank_acc_m_s2[h:], rec.shank_gyr_rad_s[h:])
    assert np.array_equal(rest, full[h:])


def test_a_start_at_rest_averages_the_whole_rest():
    """Standing first: the filter's vertical when the motion begins is the direction of the
    mean acceleration over the rest (not the first sample's, nor one pulled by the motion)."""
    from kneetrack.estimators.fusion import FusionParams
    from kneetrack.estimators.fusion.verticals import SegmentVertical

    rec, _ = hinge_motion(dur=6.0, seed=1)  # 2 s of rest, then the motion ramps up
    f = SegmentVertical(FS, FusionParams())
    g = f.to_sensor(f.step(rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s))
    assert f.rest_end == pytest.approx(2.0 * FS, abs=0.05 * FS)
    mean = rec.thigh_acc_m_s2[: f.rest_end].mean(0)
    cos = g[f.rest_end - 1] @ mean / np.linalg.norm(g[f.rest_end - 1]) / np.linalg.norm(mean)
    assert np.degrees(np.arccos(min(1.0, cos))) < 0.01


def test_a_recording_that_starts_in_motion_converges():
    rec, truth = hinge_motion(dur=30.0, seed=3)
    m = rec.t_s >= 4.3
    for cal in (CAL, CAL_BIAS):  # bias unknown: VQF estimates it at once; known: held for 10 s
        est = StreamingKneeEstimator(cal, FS)
        err = est.batch(crop(rec, 4.3)) - truth[m]
        assert est.filters.thigh.rest_end is None and est.filters.thigh.hold_until == (0 if cal is CAL else 10 * FS)
        assert np.sqrt(np.mean(err[int(5 * FS):] ** 2)) < 2.5
        assert est.health["converging_s"] == 5.0 and est.last_flags["converging"].sum() == 5 * FS


def test_motion_bias_estimation_can_be_left_to_the_calibration():
    rec, _ = hinge_motion(dur=4.0)
    for cal, flag, on in ((CAL_BIAS, True, True), (CAL_BIAS, False, False), (CAL, False, True)):
        est = StreamingKneeEstimator(cal, FS, {"motion_bias_with_known_bias": flag})
        est.batch(rec)
        assert est.filters.thigh.vqf.params["motionBiasEstEnabled"] is on  # without a known bias: always on


def test_bias_tracking_parameters_reach_both_filters():
    """The bias forgetting time is ours (1000 s), not VQF's default (100 s): docs/method.md, step 1."""
    for kw, want in (({}, (1000.0, 0.1)), ({"bias_forgetting_time_s": 100.0, "bias_sigma_motion_deg_s": 0.3}, (100.0, 0.3))):
        est = StreamingKneeEstimator(CAL_BIAS, FS, kw)
        for f in (est.filters.thigh, est.filters.shank):
            assert (f.vqf.params["biasForgettingTime"], f.vqf.params["biasSigmaMotion"]) == want


def test_a_recording_that_starts_in_motion_is_reported(tmp_path):
    from kneetrack.io.native_csv import write_native_csv

    rec, _ = hinge_motion(dur=12.0, seed=3)
    assert not [w for w in process(rec, calibration=CAL_BIAS).warnings if "moving" in w]
    moving = crop(rec, 4.3)
    warned = [w for w in process(moving, calibration=CAL_BIAS).warnings if "starts with the athlete moving" in w]
    assert len(warned) == 1 and "first 5 s" in warned[0]
    write_native_csv(moving, tmp_path / "m.csv")  # and the CLI says so on stderr, the output still written
    import subprocess
    import sys
    p = subprocess.run([sys.executable, "-m", "kneetrack.cli", "process", str(tmp_path / "m.csv"), "-o",
                        str(tmp_path / "o.csv")], capture_output=True, text=True)
    assert p.returncode == 0 and (tmp_path / "o.csv").exists()
    assert any(ln.startswith("warning: the recording starts with the athlete moving") for ln in p.stderr.splitlines())


def test_a_start_at_rest_is_not_flagged_converging():
    rec, _ = hinge_motion(dur=6.0)
    est = StreamingKneeEstimator(CAL, FS)
    est.batch(rec)
    assert est.health["converging_s"] == 0.0 and not est.last_flags["converging"].any()


@pytest.mark.parametrize("side", ["right", "left"])
def test_calibration_from_motion_recovers_angle_and_sign(side):
    rec, truth = hinge_motion(side=side, seed=2)
    res = process(rec)  # no still/AA: calibrate from the motion
    assert res.calibration.source == "motion"
    err = res.knee_flexion_deg - truth
    assert np.sqrt(np.mean(err[int(3 * FS):] ** 2)) < 2.0
    assert res.health["acc_rejected_fraction"] < 0.05


def test_parallel_batch_equals_serial_and_resumes():
    """Long packets run thigh and shank in two processes: same numbers, same state after.
    Run in a fresh interpreter: the fork path is used only by single-threaded processes (the
    CLI), and by now this test process has threads from other tests."""
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent("""
        import numpy as np, sys
        sys.path.insert(0, %r)
        from test_fusion import hinge_motion, CAL, FS
        from kneetrack.estimators.fusion import StreamingKneeEstimator
        from kneetrack.estimators.fusion.params import FusionParams
        from kneetrack.estimators.fusion.verticals import _can_fork
        if not _can_fork():
            print("SKIP"); sys.exit(0)
        rec, _ = hinge_motion(dur=8.0)
        args = (rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s)
        h = len(rec) // 2
        out, here = [], []
        for min_n in (10**9, 100):
            est = StreamingKneeEstimator(CAL, FS, FusionParams(parallel_min_samples=min_n))
            shank_step, calls = est.filters.shank.step, []
            def counted(*a, **k):  # counts the shank filter's runs in this process (not in a child)
                calls.append(1)
                return shank_step(*a, **k)
            est.filters.shank.step = counted
            out.append(np.concatenate([est.step(*(x[:h] for x in args)), est.step(*(x[h:] for x in args))]))
            here.append(len(calls))
        # serial: both packets' shank filter ran here; parallel: in the child (here only on its failure)
        print("EQUAL" if np.array_equal(out[0], out[1]) else "DIFFERENT", *here)
    """) % str(__import__("pathlib").Path(__file__).parent)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    if res.stdout.strip() == "SKIP":
        pytest.skip("the two-process path runs only on Linux")
    assert res.stdout.strip() == "EQUAL 2 0"


def test_no_second_process_when_only_one_cpu_is_available(monkeypatch):
    """A process pinned to one CPU (taskset, a one-CPU cpuset) gains nothing from forking."""
    import os
    import sys

    from kneetrack.estimators.fusion.verticals import _can_fork

    if not (sys.platform.startswith("linux") and hasattr(os, "fork")):
        pytest.skip("the two-process path runs only on Linux")
    monkeypatch.setattr("threading.active_count", lambda: 1)  # as in the CLI
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    assert _can_fork()
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    assert not _can_fork()


@pytest.mark.parametrize("seed", [102, 105])
@pytest.mark.parametrize("force_rom", [False, True])
def test_calibration_from_motion_gets_the_sign_of_squats(seed, force_rom, monkeypatch):
    """Squats stay in one plane, where the acceleration sign test is weak (with the verticals of
    a 100 Hz filter these two simulated athletes fooled it). Whichever rule decides (forced: the
    range-of-motion rule, as when the acceleration test is undecided) flexion must come out
    positive and right."""
    from kneetrack.estimators.fusion import motion_calibration
    from kneetrack.simulate import random_athlete, simulate_trial

    if force_rom:
        monkeypatch.setattr(motion_calibration, "_SIGN_MARGIN_DECISIVE", 1.01)
    tr = simulate_trial("squats", 15.0, sampling_rate_hz=200.0, athlete=random_athlete(seed), seed=seed)
    res = process(tr.recording)
    err = res.knee_flexion_deg - tr.knee_flexion_deg
    assert np.sqrt(np.mean((err - np.median(err)) ** 2)) < 2.0
    assert abs(np.median(err)) < 3.0
    rule = res.calibration.quality["axis_sign_rule"]
    assert rule.startswith("range of motion") if force_rom else rule == "knee-centre acceleration"


def test_gaps_in_time_are_reported():
    rec, _ = hinge_motion(dur=6.0)
    keep = np.ones(len(rec), bool)
    keep[1000:1200] = False  # 0.4 s of samples lost
    res = process(rec.take(keep), calibration=CAL)
    assert any("gap" in w and "0.40" in w for w in res.warnings)
    assert not any("gap" in w for w in process(rec, calibration=CAL).warnings)


def test_progress_reports_in_steps_and_changes_nothing():
    rec, _ = hinge_motion(dur=50.0)  # 25000 samples: several packets
    seen = []
    with_progress = process(rec, calibration=CAL, progress=seen.append)
    assert np.array_equal(with_progress.knee_flexion_deg, process(rec, calibration=CAL).knee_flexion_deg)
    assert len(seen) >= 4 and seen == sorted(seen) and seen[-1] == 1.0


@pytest.mark.parametrize("with_verticals", [False, True, "standing"])
def test_axis_fit_jacobian_matches_finite_differences(with_verticals):
    from kneetrack.hinge_fit import hinge_problem

    rng = np.random.default_rng(4)
    w1, w2 = rng.standard_normal((300, 3)), rng.standard_normal((300, 3))
    g = rng.standard_normal((2, 300, 3))
    g1, g2 = (g / np.linalg.norm(g, axis=2, keepdims=True)) if with_verticals else (None, None)
    standing = (rng.standard_normal(3), rng.standard_normal(3)) if with_verticals == "standing" else None
    residual, jacobian = hinge_problem(w1, w2, g1, g2, 2.0, 3.0, horizontal_at=standing)
    if standing is not None:  # the prior is one row per segment, after the per-sample hinge and vertical rows
        assert len(residual(np.zeros(4))) == 2 * 300 + 2
    p = np.array([0.3, -1.2, -0.4, 2.0])
    h = 1e-7
    numeric = np.stack([(residual(p + h * e) - residual(p - h * e)) / (2 * h) for e in np.eye(4)], axis=1)
    assert np.allclose(jacobian(p), numeric, atol=1e-5)


def test_a_quiet_period_with_a_bent_knee_is_not_taken_as_the_zero():
    """Calibration from the motion takes the first quiet period as straight-leg standing; if the
    knee then extends far beyond it, it was not (e.g. sitting): zero at the 1st percentile, warned."""
    from kneetrack.estimators.fusion.motion_calibration import finalize_motion_angle

    rec, truth = hinge_motion()
    cal = Calibration(MOUNT_T, MOUNT_S, side="right", source="motion", quality={"standing_s": [0.0, 2.0]})
    ok, warn = finalize_motion_angle(rec, truth - 5.0, cal)  # 5 deg of hyperextension: plausible
    assert np.array_equal(ok, truth - 5.0) and warn == []
    fixed, warn = finalize_motion_angle(rec, truth - 40.0, cal)  # standing "zero" 40 deg into flexion
    assert np.percentile(fixed, 1) == pytest.approx(0.0, abs=1e-9)
    assert len(warn) == 1 and "straight" in warn[0]


def test_a_bent_quiet_start_decides_neither_the_zero_nor_the_sign():
    """The quiet start has the knee at 40 deg; the gait-like motion goes 35 deg towards extension
    and 20 towards flexion from there: taken as straight-leg standing, flexion would come out
    mirrored (the larger excursion taken for flexion)."""
    def knee(t, ramp, phase):
        return 40.0 + ramp * (5.0 + 55.0 * np.clip(np.sin(phase), 0.0, None) ** 2 - 40.0)

    rec, truth = hinge_motion(dur=30.0, knee_deg=knee)
    result = process(rec)
    assert result.calibration.quality["standing_s"] is None
    assert any("straight legs" in w for w in result.warnings)
    assert np.corrcoef(result.knee_flexion_deg, truth)[0, 1] > 0.99  # not mirrored
    assert np.percentile(result.knee_flexion_deg, 1) == pytest.approx(0.0, abs=1e-6)


def test_progress_with_calibration_from_the_motion_changes_nothing():
    """The service asks for progress, which runs the filters in packets before calibrating from
    the motion: the same numbers as one batch."""
    rec, _ = hinge_motion(dur=60.0)  # 30 000 samples: three packets
    seen = []
    a = process(rec)
    b = process(rec, progress=seen.append)
    assert np.array_equal(a.knee_flexion_deg, b.knee_flexion_deg)
    assert seen[0] == 0.0 and seen[-1] == 1.0 and len(seen) > 3 and seen == sorted(seen)


@pytest.mark.parametrize("from_standing, sigma_deg_s", [(False, 0.5), (True, 2.0)])
def test_the_known_bias_reaches_vqf_with_its_uncertainty_in_rad_s(from_standing, sigma_deg_s):
    """VQF's setBiasEstimate takes the uncertainty in rad/s (its state holds it as (100 x deg/s)^2):
    a bias from a still trial is trusted to 0.5 deg/s, one from the quiet periods of the trial to
    2 deg/s (a deg/s value passed as rad/s was 57x looser)."""
    from kneetrack.estimators.fusion.params import FusionParams
    from kneetrack.estimators.fusion.verticals import SegmentVertical

    params = FusionParams()
    assert (params.initial_bias_sigma_deg_s, params.standing_bias_sigma_deg_s) == (0.5, 2.0)
    seg = SegmentVertical(FS, params, np.radians([1.0, -2.0, 0.5]), bias_from_standing=from_standing)
    seg._start(np.array([0.3, 0.2, 9.8]), np.zeros(3))
    P = np.asarray(seg.vqf.state["biasP"], float).reshape(3, 3)
    np.testing.assert_allclose(np.sqrt(np.diag(P)) / 100.0, sigma_deg_s, rtol=1e-12)
    b, _ = seg.vqf.getBiasEstimate()
    np.testing.assert_allclose(seg.R_level.T @ b, np.radians([1.0, -2.0, 0.5]), atol=1e-15)


@pytest.mark.parametrize("bias_deg_s", [[0.0, 3.5, 0.0], [4.0, -4.0, 2.0]])
def test_a_known_gyro_bias_above_vqfs_default_clip_is_kept(bias_deg_s):
    """VQF clips its bias estimate per axis (biasClip, 2 deg/s by default); a larger bias, known
    from a still trial, must survive rest and motion samples unclipped, or the rest of it is read
    as a tilt (bias error x tau_acc)."""
    from kneetrack.estimators.fusion.params import FusionParams
    from kneetrack.estimators.fusion.verticals import SegmentVertical, bias_clip_deg_s

    bias = np.radians(bias_deg_s)
    params = FusionParams()
    assert bias_clip_deg_s(params, bias) >= np.degrees(np.linalg.norm(bias)) + params.bias_clip_margin_deg_s
    rng = np.random.default_rng(0)
    n = int(4 * FS)
    t = np.arange(n) / FS
    gyr = bias + 0.002 * rng.standard_normal((n, 3))
    gyr[n // 2:, 0] += 1.5 * np.sin(2 * np.pi * 0.8 * t[n // 2:])  # then some motion about x
    acc = np.tile([0.0, 0.0, 9.81], (n, 1)) + 0.02 * rng.standard_normal((n, 3))
    seg = SegmentVertical(FS, params, bias)
    seg.step(acc, gyr)
    b, _ = seg.vqf.getBiasEstimate()
    np.testing.assert_allclose(np.degrees(seg.R_level.T @ b), bias_deg_s, atol=0.3)


def test_the_filter_integrates_each_interval_with_its_mean_rate():
    """Rates sampled at 50 Hz (the value at each time stamp) of a swing of +-60 deg at 1 Hz: the
    filter's inclination at the samples is the true one. Integrating each interval with its end
    rate (VQF fed the samples as they are) runs half a sample early: ~2.7 deg RMS here."""
    from kneetrack.estimators.fusion import FusionParams
    from kneetrack.estimators.fusion.verticals import SegmentVertical

    fs, amp, f = 50.0, np.radians(60.0), 1.0
    t = np.arange(int(20 * fs)) / fs
    ramp = np.clip(t - 2.0, 0.0, 1.0)  # at rest for 2 s, so the filter starts from the true inclination
    theta = amp * ramp * np.sin(2 * np.pi * f * t)
    rate = amp * (ramp * 2 * np.pi * f * np.cos(2 * np.pi * f * t) + ((t > 2.0) & (t < 3.0)) * np.sin(2 * np.pi * f * t))
    up_sensor = np.stack([np.zeros_like(t), np.sin(theta), np.cos(theta)], axis=1)  # world +Z seen by the sensor
    seg = SegmentVertical(fs, FusionParams())
    g = seg.to_sensor(seg.step(9.81 * up_sensor, np.stack([rate, 0 * t, 0 * t], axis=1)))
    err_deg = np.degrees(np.arctan2(g[:, 1], g[:, 2]) - theta)
    assert np.sqrt(np.mean(err_deg[t > 3.0] ** 2)) < 0.3
