"""Section 3.4 evaluation: RMSE, r, offset by minima, resampling, time offset."""

import re

import numpy as np
import pytest

from kneetrack.evaluation import (
    agreement,
    compare,
    estimate_time_offset,
    offset_by_minima,
    pearson_r,
    resample,
    rmse,
    windowed,
)


def gait_like(t):
    return 30 + 25 * np.sin(2 * np.pi * t) + 8 * np.sin(4 * np.pi * t + 0.5)


def test_rmse_and_r_known():
    a = np.array([0.0, 1.0, 2.0, 3.0])
    assert rmse(a, a + 2.0) == pytest.approx(2.0)
    assert pearson_r(a, 3 * a + 1) == pytest.approx(1.0)
    assert pearson_r(a, -a) == pytest.approx(-1.0)


def test_offset_by_minima_recovers_constant_offset():
    t = np.arange(0, 10, 0.001)
    assert offset_by_minima(gait_like(t) + 7.5, gait_like(t), 1000.0) == pytest.approx(7.5, abs=1e-6)


def test_time_offset_is_recovered_subsample():
    fs = 1000.0
    t = np.arange(0, 10, 1 / fs)
    tau = 0.0234
    est = gait_like(t - tau)  # the estimate trails the reference by tau
    assert estimate_time_offset(est, gait_like(t), fs) == pytest.approx(tau, abs=2e-4)


def test_compare_resamples_200hz_reference_and_aligns():
    t_est = np.arange(0, 12, 0.001)
    t_ref = np.arange(0.5, 11.5, 0.005)  # 200 Hz mocap over a shorter window
    est = gait_like(t_est - 0.015) + 4.0
    res = compare(t_est, est, t_ref, gait_like(t_ref))
    assert res["time_offset_s"] == pytest.approx(0.015, abs=1e-3)
    assert res["offset_deg"] == pytest.approx(4.0, abs=0.1)
    assert res["rmse_deg"] == pytest.approx(4.0, abs=0.1)
    assert res["rmse_offset_aligned_deg"] < 0.1
    assert res["pearson_r"] > 0.9999


def test_resample_is_nan_outside():
    out = resample(np.array([0.0, 1.0]), np.array([0.0, 10.0]), np.array([-1.0, 0.5, 2.0]))
    assert np.isnan(out[0]) and out[1] == 5.0 and np.isnan(out[2])


def test_windowed_gives_10s_windows():
    t = np.arange(0, 30, 0.002)
    wins = windowed(t, gait_like(t), t, gait_like(t), window_s=10.0)
    assert len(wins) == 3 and all(w["rmse_deg"] < 1e-6 for w in wins)


def test_agreement_known_answers():
    """est = 1.1 ref + 3 + white noise: gain, bias, limits and peak error come out as built."""
    fs = 1000.0
    t = np.arange(0, 10, 1 / fs)
    ref = gait_like(t)
    noise = np.random.default_rng(1).normal(0.0, 0.5, len(t))
    est = 1.1 * (ref - ref.mean()) + ref.mean() + 3.0 + noise
    a = agreement(est, ref, fs)
    assert a["gain"] == pytest.approx(1.1, abs=0.005)
    assert a["bias_deg"] == pytest.approx(3.0, abs=0.02)
    sd = np.std(0.1 * (ref - ref.mean()) + noise, ddof=1)
    assert a["rmse_bias_removed_deg"] == pytest.approx(sd, rel=1e-3)
    lo, hi = a["limits_of_agreement_deg"]
    assert lo == pytest.approx(a["bias_deg"] - 1.96 * sd, rel=1e-3) and hi == pytest.approx(a["bias_deg"] + 1.96 * sd, rel=1e-3)
    assert a["range_ref_deg"] == pytest.approx(ref.max() - ref.min())
    # one flexion peak per second; without the noise, the estimate reads 3 deg + 10 % of the
    # peak's height above the mean higher at each
    assert a["n_peaks"] == 10
    clean = agreement(est - noise, ref, fs)
    assert clean["peak_error_deg"] == pytest.approx(3.0 + 0.1 * (ref.max() - ref.mean()), abs=1e-3)
    assert clean["peak_abs_error_deg"] == pytest.approx(clean["peak_error_deg"])


def test_agreement_of_identical_series_is_perfect():
    t = np.arange(0, 5, 0.01)
    a = agreement(gait_like(t), gait_like(t), 100.0)
    assert a["bias_deg"] == 0.0 and a["rmse_bias_removed_deg"] == 0.0 and a["gain"] == pytest.approx(1.0)
    assert a["peak_abs_error_deg"] == 0.0 and a["limits_of_agreement_deg"] == [0.0, 0.0]


def test_compare_reports_agreement():
    t = np.arange(0, 12, 0.001)
    res = compare(t, 0.9 * gait_like(t) + 5.0, t, gait_like(t))
    assert res["gain"] == pytest.approx(0.9, abs=1e-3) and res["range_est_deg"] < res["range_ref_deg"]
    assert res["peak_error_deg"] < 0 < res["bias_deg"]


def test_resample_leaves_long_gaps_out():
    t_src = np.array([0.0, 0.01, 0.02, 0.5, 0.51])  # an occlusion from 0.02 to 0.5 s
    x = np.array([0.0, 1.0, 2.0, 50.0, 51.0])
    t_new = np.array([0.005, 0.02, 0.1, 0.49, 0.5, 0.505])
    out = resample(t_src, x, t_new, max_gap_s=0.03)
    assert out[0] == pytest.approx(0.5) and out[1] == 2.0 and out[4] == 50.0 and out[5] == pytest.approx(50.5)
    assert np.isnan(out[2]) and np.isnan(out[3])
    assert np.isfinite(resample(t_src, x, t_new)).all()  # without max_gap_s: bridged, as before


def test_compare_does_not_bridge_an_occlusion():
    """A mocap reference with 1.5 s missing (rows dropped or NaN) scores like the complete one,
    instead of against a straight line across the gap."""
    t_est = np.arange(0, 12, 0.001)
    t_ref = np.arange(0.5, 11.5, 0.005)
    est = gait_like(t_est - 0.015) + 4.0
    full = compare(t_est, est, t_ref, gait_like(t_ref))
    occluded = (t_ref > 4.0) & (t_ref < 5.5)
    dropped = compare(t_est, est, t_ref[~occluded], gait_like(t_ref[~occluded]))
    nan_rows = compare(t_est, est, t_ref, np.where(occluded, np.nan, gait_like(t_ref)))
    for res in (dropped, nan_rows):
        assert res["reference_gaps"]["count"] == 1 and res["reference_gaps"]["total_s"] == pytest.approx(1.5, abs=0.01)
        assert res["rmse_offset_aligned_deg"] < 0.1 and res["time_offset_s"] == pytest.approx(0.015, abs=1e-3)
        assert res["n"] == pytest.approx(full["n"] - 1500, abs=10)
    assert full["reference_gaps"]["count"] == 0
    bridged = compare(t_est, est, t_ref[~occluded], gait_like(t_ref[~occluded]), max_gap_s=2.0)
    assert bridged["rmse_offset_aligned_deg"] > 5.0  # what the straight line did


def test_windowed_skips_a_window_inside_a_gap():
    t = np.arange(0, 30, 0.002)
    keep = (t < 10.0) | (t >= 20.0)
    wins = windowed(t, gait_like(t), t[keep], gait_like(t[keep]), window_s=10.0)
    assert len(wins) == 2 and all(w["rmse_deg"] < 1e-6 for w in wins)


def test_a_reference_of_the_other_sign_is_named():
    """Aligning in time maximises the correlation, so a reference counting flexion negative finds
    a poor positive match half a cycle off; the comparison says what is wrong instead."""
    t = np.arange(0, 12, 0.002)
    res = compare(t, gait_like(t), t, -gait_like(t))
    assert res["pearson_r"] < 0.9
    assert len(res["warnings"]) == 1 and "opposite directions" in res["warnings"][0] and "multiply" in res["warnings"][0]


def test_a_reference_on_another_clock_is_named():
    t = np.arange(0, 12, 0.002)
    strides = gait_like(t + 0.04 * t ** 2)  # cadence rising: no shift by whole strides matches again
    res = compare(t, strides, t + 0.7, strides)  # the reference's t 0.7 s late, beyond the 0.5 s search
    assert len(res["warnings"]) == 1 and re.search(r"moved by -(699|700|701) ms", res["warnings"][0])
    assert "--max-lag" in res["warnings"][0]
    assert compare(t, strides, t + 0.7, strides, max_lag_s=1.0)["warnings"] == []


def test_good_comparisons_carry_no_warning():
    t = np.arange(0, 12, 0.002)
    assert compare(t, gait_like(t - 0.02) + 3.0, t, gait_like(t))["warnings"] == []
    noise = np.random.default_rng(0).normal(0, 20, len(t))
    assert "hardly follows" in compare(t, noise, t, gait_like(t))["warnings"][0]


def test_no_overlap_names_both_time_ranges():
    from kneetrack.errors import InputError

    t = np.arange(0, 30, 0.01)
    with pytest.raises(InputError, match=r"reference \(100.00-129.99 s\) and the estimate \(0.00-29.99 s\)"):
        compare(t, gait_like(t), t + 100.0, gait_like(t))
