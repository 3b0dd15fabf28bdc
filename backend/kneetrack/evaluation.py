"""Evaluation against a reference angle (Jakob et al. 2013, section 3.4): RMSE, Pearson r,
the paper's offset alignment (mean of the minima), resampling of a reference recorded at
another rate, and time-offset estimation by cross-correlation; beside them the agreement
statistics of method-comparison studies (Bland & Altman 1986: bias, limits of agreement; the
amplitude gain; range of motion and peak flexion errors). Pure numpy/scipy."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.signal import find_peaks

from kneetrack.errors import InputError


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.sqrt(np.mean((a - b) ** 2)))


def pearson_r(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    a, b = a - a.mean(), b - b.mean()
    den = np.sqrt(np.sum(a * a) * np.sum(b * b))
    return float(np.sum(a * b) / den) if den > 0 else float("nan")


def resample(t_src_s: np.ndarray, x_src: np.ndarray, t_new_s: np.ndarray,
             max_gap_s: float | None = None) -> np.ndarray:
    """Linear interpolation of x_src(t_src) at t_new; NaN outside the source's time range and,
    with ``max_gap_s``, inside any gap of the source longer than that (a mocap occlusion is
    left out, not bridged by a straight line)."""
    t_src_s, x_src, t_new_s = (np.asarray(v, float) for v in (t_src_s, x_src, t_new_s))
    out = np.interp(t_new_s, t_src_s, x_src)
    out[(t_new_s < t_src_s[0]) | (t_new_s > t_src_s[-1])] = np.nan
    if max_gap_s is not None:
        long_gap = np.zeros(len(t_src_s), bool)
        long_gap[:-1] = np.diff(t_src_s) > max_gap_s
        k = np.clip(np.searchsorted(t_src_s, t_new_s, side="right") - 1, 0, len(t_src_s) - 1)
        out[long_gap[k] & (t_new_s > t_src_s[k])] = np.nan
    return out


def gaps(t_s: np.ndarray, max_gap_s: float) -> dict[str, Any]:
    """The intervals of a time base longer than ``max_gap_s``: how many, and how long in all (s)."""
    d = np.diff(np.asarray(t_s, float))
    long = d[d > max_gap_s]
    return {"count": int(len(long)), "total_s": float(long.sum()), "max_gap_s": float(max_gap_s)}


def default_max_gap_s(t_s: np.ndarray) -> float:
    """A reference's longest interval still interpolated: three of its typical intervals."""
    return 3.0 * float(np.median(np.diff(np.asarray(t_s, float))))


def _minima(x: np.ndarray, sampling_rate_hz: float, min_prominence_deg: float) -> np.ndarray:
    prom = max(min_prominence_deg, 0.2 * (np.percentile(x, 95) - np.percentile(x, 5)))
    idx, _ = find_peaks(-x, prominence=prom, distance=max(1, int(0.25 * sampling_rate_hz)))
    return idx if len(idx) else np.array([int(np.argmin(x))])


def offset_by_minima(est_deg: np.ndarray, ref_deg: np.ndarray, sampling_rate_hz: float,
                     search_s: float = 0.1, min_prominence_deg: float = 5.0) -> float:
    """The paper's amplitude offset: the average difference between the two systems at the
    minima of the angle. The minima are found in the reference; at each, the estimate's
    minimum within +-``search_s`` is paired with it (so both systems are compared at the
    same extension events even when their ranges differ)."""
    e, r = np.asarray(est_deg, float), np.asarray(ref_deg, float)
    idx = _minima(r, sampling_rate_hz, min_prominence_deg)
    h = max(1, int(search_s * sampling_rate_hz))
    diffs = [e[max(0, i - h): i + h + 1].min() - r[i] for i in idx]
    return float(np.mean(diffs))


def _maxima(x: np.ndarray, sampling_rate_hz: float, min_prominence_deg: float) -> np.ndarray:
    return _minima(-x, sampling_rate_hz, min_prominence_deg)


def agreement(est_deg: np.ndarray, ref_deg: np.ndarray, sampling_rate_hz: float,
              search_s: float = 0.1, min_prominence_deg: float = 5.0) -> dict[str, Any]:
    """How two time-aligned angle series on one grid agree, beyond RMSE and r.

    ``bias_deg``: mean of estimate minus reference; ``rmse_bias_removed_deg``: RMSE after removing
    it (the SD of the difference); ``limits_of_agreement_deg``: bias +- 1.96 SD (Bland & Altman
    1986); ``gain``: least-squares slope of the estimate on the reference (1: same amplitude,
    1.1: the estimate moves 10 % further); ``range_est_deg``/``range_ref_deg``: max - min of each;
    ``peak_error_deg``/``peak_abs_error_deg``: mean (absolute) difference at the reference's
    flexion peaks (prominent maxima; the estimate's maximum within +-``search_s``), ``n_peaks``.
    """
    e, r = np.asarray(est_deg, float), np.asarray(ref_deg, float)
    d = e - r
    bias = float(d.mean())
    sd = float(d.std(ddof=1)) if len(d) > 1 else 0.0
    rc = r - r.mean()
    den = float(np.sum(rc * rc))
    idx = _maxima(r, sampling_rate_hz, min_prominence_deg)
    h = max(1, int(search_s * sampling_rate_hz))
    peak_d = np.array([e[max(0, i - h): i + h + 1].max() - r[i] for i in idx])
    return {
        "bias_deg": bias,
        "rmse_bias_removed_deg": float(np.sqrt(np.mean((d - bias) ** 2))),
        "limits_of_agreement_deg": [bias - 1.96 * sd, bias + 1.96 * sd],
        "gain": float(np.sum(rc * (e - e.mean())) / den) if den > 0 else float("nan"),
        "range_est_deg": float(e.max() - e.min()),
        "range_ref_deg": float(r.max() - r.min()),
        "peak_error_deg": float(peak_d.mean()),
        "peak_abs_error_deg": float(np.abs(peak_d).mean()),
        "n_peaks": int(len(idx)),
    }


def estimate_time_offset(est: np.ndarray, ref: np.ndarray, sampling_rate_hz: float,
                         max_lag_s: float = 0.5) -> float:
    """Lag tau (s) maximising the correlation of est(t) with ref(t - tau), with sub-sample
    (parabolic) refinement. Positive: the estimate trails the reference. Both on one grid."""
    a, b = np.asarray(est, float), np.asarray(ref, float)
    gap = ~(np.isfinite(a) & np.isfinite(b))  # a gap in either counts as nothing in both
    a = np.where(gap, 0.0, a - a[~gap].mean())
    b = np.where(gap, 0.0, b - b[~gap].mean())
    n = len(a)
    max_lag = int(min(max_lag_s * sampling_rate_hz, n // 2))
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    cc = np.fft.irfft(np.fft.rfft(a, nfft) * np.conj(np.fft.rfft(b, nfft)), nfft)
    lags = np.arange(-max_lag, max_lag + 1)
    vals = cc[lags % nfft]
    i = int(np.argmax(vals))
    frac = 0.0
    if 0 < i < len(vals) - 1:
        y0, y1, y2 = vals[i - 1], vals[i], vals[i + 1]
        den = y0 - 2 * y1 + y2
        frac = 0.5 * (y0 - y2) / den if den != 0 else 0.0
    return float((lags[i] + frac) / sampling_rate_hz)


def compare(t_est_s: np.ndarray, est_deg: np.ndarray, t_ref_s: np.ndarray, ref_deg: np.ndarray, *,
            align_time: bool = True, max_lag_s: float = 0.5, max_gap_s: float | None = None) -> dict[str, Any]:
    """Score an estimate against a reference at any rate.

    The reference is resampled onto the estimate's time base (overlap only). Its gaps longer
    than ``max_gap_s`` (default: three of its intervals; rows missing or NaN where the markers
    were occluded) are left out, not interpolated, and reported as ``reference_gaps``. With
    ``align_time`` a constant time offset is estimated by cross-correlation and removed first.
    Returns RMSE raw and after the paper's offset alignment, Pearson r, the time offset and the
    amplitude offset, and the :func:`agreement` statistics.
    """
    t_est_s, est_deg = np.asarray(t_est_s, float), np.asarray(est_deg, float)
    t_ref_s, ref_deg = np.asarray(t_ref_s, float), np.asarray(ref_deg, float)
    keep = np.isfinite(t_ref_s) & np.isfinite(ref_deg)  # a NaN row is a gap
    t_ref_s, ref_deg = t_ref_s[keep], ref_deg[keep]
    if len(t_ref_s) < 2:
        raise InputError("the reference has fewer than 2 numeric samples of t,knee_flexion_deg.")
    if max_gap_s is None:
        max_gap_s = default_max_gap_s(t_ref_s)
    fs = 1.0 / float(np.median(np.diff(t_est_s)))
    ref_on_est = resample(t_ref_s, ref_deg, t_est_s, max_gap_s)
    ok = np.isfinite(ref_on_est)
    if ok.sum() < max(10, int(0.5 * fs)):
        raise InputError(
            f"the reference ({t_ref_s[0]:.2f}-{t_ref_s[-1]:.2f} s) and the estimate ({t_est_s[0]:.2f}-{t_est_s[-1]:.2f} s) "
            "overlap in time for less than 0.5 s; check that the reference's t column is on the same clock as the "
            "recording (seconds from its first sample)."
        )

    tau, flipped, further = 0.0, None, None
    if align_time:
        tau, flipped, further = _align(t_est_s, est_deg, t_ref_s, ref_deg, ref_on_est, fs, max_lag_s, max_gap_s)
        ref_on_est = resample(t_ref_s + tau, ref_deg, t_est_s, max_gap_s)
        ok = np.isfinite(ref_on_est)
    e, r = est_deg[ok], ref_on_est[ok]
    off = offset_by_minima(e, r, fs)
    r_value = pearson_r(e, r)
    return {
        "rmse_deg": rmse(e, r),
        "rmse_offset_aligned_deg": rmse(e - off, r),
        "pearson_r": r_value,
        "time_offset_s": tau,
        "offset_deg": off,
        "n": int(ok.sum()),
        "t_start_s": float(t_est_s[ok][0]),
        "t_end_s": float(t_est_s[ok][-1]),
        "reference_gaps": gaps(t_ref_s, max_gap_s),
        "warnings": comparison_warnings(r_value, flipped, further, max_lag_s),
    } | agreement(e, r, fs)


def _align(t_est_s: np.ndarray, est_deg: np.ndarray, t_ref_s: np.ndarray, ref_deg: np.ndarray,
           ref_on_est: np.ndarray, fs: float, max_lag_s: float, max_gap_s: float
           ) -> tuple[float, float, tuple[float, float] | None]:
    """The time offset (s) of the best correlation within +-``max_lag_s``; and, since that
    always finds some best, what it may have missed: r with the reference's sign flipped (and
    aligned again), and a better-matching offset up to 10 times further out (offset, r), or None."""
    def r_at(tau_s: float, sign: float = 1.0) -> float:
        x = resample(t_ref_s + tau_s, ref_deg, t_est_s, max_gap_s)
        m = np.isfinite(x)
        return pearson_r(est_deg[m], sign * x[m])

    ok = np.flatnonzero(np.isfinite(ref_on_est))
    e, r = est_deg[ok[0]: ok[-1] + 1], ref_on_est[ok[0]: ok[-1] + 1]  # the overlap, gaps inside it NaN
    tau = estimate_time_offset(e, r, fs, max_lag_s)
    flipped = r_at(estimate_time_offset(e, -r, fs, max_lag_s), -1.0)
    wide = estimate_time_offset(e, r, fs, 10.0 * max_lag_s)
    further = None
    if abs(wide) > max_lag_s:
        r_wide = r_at(wide)
        if r_wide > r_at(tau) + 0.02:
            further = (wide, r_wide)
    return tau, flipped, further


def comparison_warnings(r_value: float, flipped_r: float | None, further: tuple[float, float] | None,
                        max_lag_s: float) -> list[str]:
    """What makes a comparison's numbers meaningless, in words that say how to fix it.
    ``flipped_r``: r with the reference's sign flipped (and aligned again); ``further``: a time
    offset beyond the search and the r there, when that matches better."""
    out = []
    if r_value < -0.5 or (flipped_r is not None and flipped_r > max(0.8, r_value + 0.05)):
        shown = -r_value if r_value < -0.5 else flipped_r
        out.append(f"the reference and the estimate run in opposite directions (r = {shown:.2f} with the reference's "
                   "sign flipped): one of them counts flexion negative (OpenSim's knee_angle does in some models). If "
                   "the reference does, multiply its angle by -1; if the estimate does, process the trial with the "
                   "other --side.")
    elif further is not None:
        out.append(f"the reference matches better with its t moved by {1000 * further[0]:+.0f} ms (r = {further[1]:.3f}), "
                   f"beyond the time-offset search of +-{1000 * max_lag_s:.0f} ms: its t is not on the recording's "
                   "clock. Shift its t, or search further (kneetrack evaluate --max-lag).")
    elif not r_value >= 0.5:
        out.append(f"the reference hardly follows the estimate (r = {r_value:.2f}): is it of the same leg and trial, "
                   "and is its t on the recording's clock (seconds from the recording's first sample)?")
    return out


def windowed(t_est_s: np.ndarray, est_deg: np.ndarray, t_ref_s: np.ndarray, ref_deg: np.ndarray,
             window_s: float = 10.0, **kw: Any) -> list[dict[str, Any]]:
    """``compare`` over consecutive windows of ``window_s`` (the paper evaluated 10 s); a window
    with less than 0.5 s of reference (a long gap) is left out."""
    t_est_s = np.asarray(t_est_s, float)
    out = []
    t0 = max(t_est_s[0], np.min(t_ref_s))
    t_end = min(t_est_s[-1], np.max(t_ref_s))
    dt = float(np.median(np.diff(t_est_s)))
    while t0 + window_s <= t_end + 1.5 * dt:
        m = (t_est_s >= t0) & (t_est_s < t0 + window_s)
        try:
            out.append(compare(t_est_s[m], np.asarray(est_deg)[m], t_ref_s, ref_deg, **kw))
        except InputError:
            pass  # no reference to speak of in this window
        t0 += window_s
    return out
