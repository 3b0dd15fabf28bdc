"""Put a thigh and a shank :class:`SensorStream` on one time base.

1. Clock: if both streams carry the same kind of device clock and it is shared
   (Awinda PacketCounter/SampleTimeFine, synced DOT SampleTimeFine, synced NilsPod
   counters, one file), their time stamps are used as they are; a cross-correlation
   check of the gyroscope norms is still reported. Otherwise the start offset is
   estimated from the cross-correlation of the two gyroscope norms (thigh and shank
   move together), and on long recordings a clock drift is estimated from two windows.
2. Overlap: only the time covered by both sensors is kept (the rest is reported).
3. Gaps: gaps up to ``max_gap_s`` are linearly interpolated; a longer gap is refused
   (``on_long_gap="error"``) or the longest stretch without long gaps is kept
   (``on_long_gap="longest"``).
4. Resampling: both streams are linearly interpolated onto one uniform grid
   (default: the higher of the two nominal rates; an anti-alias low-pass is applied
   first to a stream that is downsampled).

Everything done is recorded in a JSON-safe report."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kneetrack.errors import FormatError, InputError
from kneetrack.hinge_fit import fit_gyro_hinge, gyro_hinge_start, perp_rate, principal_axis
from kneetrack.io.filled import filled_report, filled_warning
from kneetrack.io.options import DEFAULT_MAX_GAP_S, LONG_GAP_POLICIES, SYNC_MODES
from kneetrack.io.stream import SensorStream

_XCORR_RATE_HZ = 50.0
_MIN_MOTION_RAD_S = 0.15  # std of |gyr| below this: too little motion to correlate
_MIN_XCORR_R = 0.35
# thigh and shank rates this alike (one waveform: squats, jumps, simulated 0.993-0.999; AA rotation 0.89-1.00) put the
# correlation's peak where the samples are simultaneous (0-4 ms); refining it only moved it (9-45 ms). Gait
# correlates at 0.56-0.79 and is refined (benchmarks/sync_offset.py)
_XCORR_CLEAR_R = 0.95


@dataclass(frozen=True)
class SyncedPair:
    """Both sensors on one uniform grid; ``t_s`` starts at 0 at the first common sample."""

    t_s: np.ndarray
    thigh_acc_m_s2: np.ndarray
    thigh_gyr_rad_s: np.ndarray
    shank_acc_m_s2: np.ndarray
    shank_gyr_rad_s: np.ndarray
    report: dict


def _clock_family(s: SensorStream) -> str:
    kind = str(s.meta.get("clock", {}).get("kind"))
    return {"xsens_stf": "xsens", "xsens_counter": "xsens"}.get(kind, kind)


def clocks_shared(thigh: SensorStream, shank: SensorStream) -> tuple[bool, str]:
    """Whether the two device clocks can be compared directly, and why (not)."""
    ct, cs = thigh.meta.get("clock", {}), shank.meta.get("clock", {})
    if thigh.meta.get("source") == shank.meta.get("source") and thigh.meta.get("source"):
        return True, "both sensors come from one file"
    if _clock_family(thigh) != _clock_family(shank):
        return False, f"different clocks ({ct.get('kind')} vs {cs.get('kind')})"
    if ct.get("kind") != cs.get("kind"):
        return False, f"different time columns ({ct.get('kind')} vs {cs.get('kind')})"
    if not (ct.get("shared") and cs.get("shared")):
        return False, f"{ct.get('kind')} clocks of separately recorded sensors are not synchronised"
    overlap = min(thigh.t_s[-1], shank.t_s[-1]) - max(thigh.t_s[0], shank.t_s[0])
    shorter = min(thigh.t_s[-1] - thigh.t_s[0], shank.t_s[-1] - shank.t_s[0])
    if overlap < 0.5 * shorter:
        return False, (
            f"the {ct.get('kind')} time stamps overlap for only {max(overlap, 0):.2f} s of {shorter:.2f} s, "
            "so the sensors were not recorded together on one clock"
        )
    return True, f"shared {ct.get('kind')} device clock"


# ------------------------------------------------------------------ cross-correlation
def xcorr_offset(
    ref_t: np.ndarray, ref_sig: np.ndarray, other_t: np.ndarray, other_sig: np.ndarray,
    *, max_lag_s: float | None = None, min_overlap_frac: float = 0.5, rate: float = _XCORR_RATE_HZ,
) -> dict:
    """Offset (s) to add to ``other_t`` so that 1-D signal ``other_sig`` best matches ``ref_sig``.

    Normalised cross-correlation on a uniform grid at ``rate``; returns ``{"offset_s", "r", "ok", "reason"}``.
    """
    a_t = ref_t[0] + np.arange(int((ref_t[-1] - ref_t[0]) * rate) + 1) / rate
    b_t = other_t[0] + np.arange(int((other_t[-1] - other_t[0]) * rate) + 1) / rate
    a = np.interp(a_t, ref_t, ref_sig)
    b = np.interp(b_t, other_t, other_sig)
    out = {"offset_s": 0.0, "r": 0.0, "ok": False, "reason": ""}
    if len(a) < 10 or len(b) < 10:
        out["reason"] = "recordings too short to correlate"
        return out
    a0, b0 = a - a.mean(), b - b.mean()
    from scipy import signal

    cc = signal.correlate(a0, b0, mode="full", method="fft")
    lags = np.arange(-(len(b) - 1), len(a))  # lag k: a[i] ~ b[i - k]
    overlap = np.minimum(len(a), len(b) + lags) - np.maximum(0, lags)
    valid = overlap >= min_overlap_frac * min(len(a), len(b))
    if max_lag_s is not None:
        valid &= np.abs(lags / rate + (a_t[0] - b_t[0])) <= max_lag_s + 1e-9
    if not valid.any():
        out["reason"] = "no lag leaves enough overlap"
        return out
    score = np.where(valid, cc / np.maximum(overlap, 1), -np.inf)
    k = int(np.argmax(score))
    frac = 0.0
    if 0 < k < len(score) - 1 and np.isfinite(score[k - 1]) and np.isfinite(score[k + 1]):
        y0, y1, y2 = score[k - 1], score[k], score[k + 1]
        den = y0 - 2 * y1 + y2
        frac = float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5)) if den < 0 else 0.0
    lag = int(lags[k])
    i0, i1 = max(0, lag), min(len(a), len(b) + lag)
    seg_a, seg_b = a[i0:i1], b[i0 - lag : i1 - lag]
    r = float(np.corrcoef(seg_a, seg_b)[0, 1]) if i1 - i0 > 2 and seg_a.std() > 0 and seg_b.std() > 0 else 0.0
    # a[i] at time a_t[0] + i/rate matches b[i - lag] at time b_t[0] + (i - lag)/rate
    offset = (a_t[0] - b_t[0]) + (lag + frac) / rate
    ok = r >= _MIN_XCORR_R
    out.update(offset_s=float(offset), r=r, ok=ok, reason="" if ok else f"weak correlation (r = {r:.2f} < {_MIN_XCORR_R})")
    return out


def estimate_offset(
    ref_t: np.ndarray, ref_gyr: np.ndarray, other_t: np.ndarray, other_gyr: np.ndarray,
    *, max_lag_s: float | None = None,
) -> dict:
    """Coarse offset (s) to add to ``other_t``: cross-correlation of the angular-rate parts perpendicular
    to each sensor's dominant rotation axis (equal for a hinge joint), falling back to the gyroscope norms.

    Returns ``{"offset_s", "r", "ok", "reason", "signal", "motion_rad_s"}``.
    """
    na, nb = np.linalg.norm(ref_gyr, axis=1), np.linalg.norm(other_gyr, axis=1)
    motion = float(min(np.std(na), np.std(nb)))
    if motion < _MIN_MOTION_RAD_S:
        return {"offset_s": 0.0, "r": 0.0, "ok": False, "signal": None, "motion_rad_s": motion, "reason": (
            f"too little motion to correlate (std of |gyr| {motion:.3f} rad/s < {_MIN_MOTION_RAD_S}); "
            "record a few seconds of movement (e.g. walking or knee bends) in both files")}
    perp = xcorr_offset(ref_t, perp_rate(ref_gyr, principal_axis(ref_gyr)), other_t,
                        perp_rate(other_gyr, principal_axis(other_gyr)), max_lag_s=max_lag_s)
    norm = xcorr_offset(ref_t, na, other_t, nb, max_lag_s=max_lag_s)
    best = perp if perp["ok"] and perp["r"] >= norm["r"] - 0.15 else norm
    best = dict(best, signal="perpendicular_rate" if best is perp else "gyro_norm", motion_rad_s=motion)
    return best


def fit_hinge_axes(gyr_a: np.ndarray, gyr_b: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Joint axes j_a, j_b (sensor frames) with |gyr_a x j_a| = |gyr_b x j_b| (hinge constraint, Seel 2012),
    on at most ~3000 of the samples. Returns the axes and the rms residual (rad/s)."""
    step = max(1, len(gyr_a) // 3000)
    fit = fit_gyro_hinge(gyr_a[::step], gyr_b[::step])
    return fit.j1, fit.j2, fit.rms_rad_s


def refine_offset(ref_t, ref_gyr, other_t, other_gyr, coarse_offset_s: float, *, search_s: float = 0.3) -> dict:
    """Refine an offset with the hinge constraint: the joint axes are fitted at the current offset, then
    the perpendicular angular rates are correlated again within +-``search_s`` (twice)."""
    rate = float(min(100.0, 1.0 / np.median(np.diff(ref_t))))
    offset = coarse_offset_s
    out = {"offset_s": offset, "r": 0.0, "ok": False, "axis_fit_rms_rad_s": None, "reason": ""}
    for _ in range(2):
        lo = max(ref_t[0], other_t[0] + offset)
        hi = min(ref_t[-1], other_t[-1] + offset)
        if hi - lo < 4.0:
            out["reason"] = "less than 4 s of overlap"
            return out
        grid = lo + np.arange(int((hi - lo) * rate)) / rate
        ga = np.column_stack([np.interp(grid, ref_t, ref_gyr[:, j]) for j in range(3)])
        gb = np.column_stack([np.interp(grid, other_t + offset, other_gyr[:, j]) for j in range(3)])
        ja, jb, rms = fit_hinge_axes(ga, gb)
        est = xcorr_offset(ref_t, perp_rate(ref_gyr, ja), other_t + offset, perp_rate(other_gyr, jb),
                           max_lag_s=search_s, min_overlap_frac=0.7, rate=rate)
        if not est["ok"]:
            out["reason"] = est["reason"]
            return out
        offset = offset + est["offset_s"]
        out.update(offset_s=float(offset), r=est["r"], ok=True, axis_fit_rms_rad_s=rms)
        search_s = min(search_s, 0.1)
    return out


_SCAN_HALF_S = 1.0  # the hinge scan's reach around the correlation's offset (that is up to 0.43 s off in gait)
_SCAN_STEP_S = 0.02
_SCAN_RATE_HZ = 50.0
_SCAN_WINDOW_S = 60.0
# median / least hinge residual over the scan from which its offset is trusted (benchmarks/sync_offset.py:
# simulated gait 4.8-6.3, where the correlation is 0.1-0.46 s off; real walks 1.3-1.6, simulated squats 1.9-3.5
# and jumps 1.1-1.8, where the scan is no better than the correlation refined by the hinge-constrained correlation)
_SCAN_SHARP = 4.0


def hinge_scan_offset(ref_t: np.ndarray, ref_gyr: np.ndarray, other_t: np.ndarray, other_gyr: np.ndarray,
                      center_s: float, *, half_s: float = _SCAN_HALF_S) -> dict:
    """The offset (s, added to ``other_t``) at which the two gyroscopes best obey the knee's hinge
    constraint |w_thigh x j_thigh| = |w_shank x j_shank| (Seel 2012): the axes are fitted at every
    candidate offset within +-``half_s`` of ``center_s`` (steps of 20 ms, then 2 ms), and the offset
    with the least residual wins. Unlike a correlation of the rates, which peaks where the shank's
    swing lines up with the thigh's (0.3-0.4 s off in simulated gait), the residual is least only
    where the samples are simultaneous. Returns ``{"offset_s", "ok", "residual", "contrast", "reason"}``
    (residual: RMS over the thigh's rate RMS; ok: the minimum is sharp, contrast >= ``_SCAN_SHARP``)."""
    out = {"offset_s": float(center_s), "ok": False, "residual": None, "contrast": None, "reason": ""}
    lo = max(ref_t[0], other_t[0] + center_s + half_s)
    hi = min(ref_t[-1], other_t[-1] + center_s - half_s)
    if hi - lo < 4.0:
        out["reason"] = "less than 4 s of overlap"
        return out
    mid = 0.5 * (lo + hi)
    lo, hi = max(lo, mid - _SCAN_WINDOW_S / 2), min(hi, mid + _SCAN_WINDOW_S / 2)
    grid = lo + np.arange(int((hi - lo) * _SCAN_RATE_HZ)) / _SCAN_RATE_HZ
    a = np.column_stack([np.interp(grid, ref_t, ref_gyr[:, j]) for j in range(3)])
    scale = float(np.sqrt(np.mean(np.sum(a**2, axis=1))))
    x = gyro_hinge_start(a, other_gyr)

    def residual_at(offset: float) -> float:
        nonlocal x
        b = np.column_stack([np.interp(grid, other_t + offset, other_gyr[:, j]) for j in range(3)])
        fit = fit_gyro_hinge(a, b, start=x, max_evaluations=100)
        x = fit.params  # warm start for the next candidate
        return fit.rms_rad_s / max(scale, 1e-9)

    coarse = center_s + np.arange(-half_s, half_s + 1e-9, _SCAN_STEP_S)
    res = np.array([residual_at(o) for o in coarse])
    k = int(np.argmin(res))
    fine = coarse[k] + np.arange(-_SCAN_STEP_S, _SCAN_STEP_S + 1e-9, _SCAN_STEP_S / 10)
    fres = np.array([residual_at(o) for o in fine])
    i = int(np.argmin(fres))
    best = float(fine[i])
    if 0 < i < len(fine) - 1:
        y0, y1, y2 = fres[i - 1], fres[i], fres[i + 1]
        den = y0 - 2 * y1 + y2
        if den > 0:
            best += float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5)) * (fine[1] - fine[0])
    contrast = float(np.median(res) / max(fres[i], 1e-12))
    out.update(offset_s=best, residual=float(fres[i]), contrast=contrast, ok=contrast >= _SCAN_SHARP)
    if not out["ok"]:
        out["reason"] = (f"the hinge residual changes little with the offset (contrast {contrast:.2f} < "
                         f"{_SCAN_SHARP}): too little motion off the flexion axis, or soft tissue")
    return out


def _estimate_drift(thigh: SensorStream, shank: SensorStream, offset_s: float) -> dict | None:
    """Clock drift from the offsets in the first and last 40 % of the overlap (only for > 60 s)."""
    t0 = max(thigh.t_s[0], shank.t_s[0] + offset_s)
    t1 = min(thigh.t_s[-1], shank.t_s[-1] + offset_s)
    if t1 - t0 < 60.0:
        return None
    res = []
    for w0, w1 in ((t0, t0 + 0.4 * (t1 - t0)), (t1 - 0.4 * (t1 - t0), t1)):
        mt = (thigh.t_s >= w0) & (thigh.t_s <= w1)
        ms = (shank.t_s + offset_s >= w0 - 2) & (shank.t_s + offset_s <= w1 + 2)
        e = refine_offset(thigh.t_s[mt], thigh.gyr_rad_s[mt], shank.t_s[ms] + offset_s, shank.gyr_rad_s[ms], 0.0,
                          search_s=0.2)
        res.append((0.5 * (w0 + w1), e))
    (c1, e1), (c2, e2) = res
    if not (e1["ok"] and e2["ok"]):
        return {"drift_ppm": 0.0, "applied": False, "reason": "windows did not correlate well enough"}
    drift = (e2["offset_s"] - e1["offset_s"]) / (c2 - c1)
    applied = abs(drift) > 20e-6 and abs(drift) < 2e-3
    return {"drift_ppm": float(drift * 1e6), "applied": bool(applied), "t_ref_s": float(c1),
            "offset_at_ref_s": float(e1["offset_s"]), "window_r": [e1["r"], e2["r"]]}


# ------------------------------------------------------------------ gaps and resampling
def _long_gaps(t: np.ndarray, max_gap_s: float) -> list[tuple[float, float]]:
    dt = np.diff(t)
    idx = np.flatnonzero(dt > max_gap_s)
    return [(float(t[i]), float(t[i + 1])) for i in idx]


def _longest_free_interval(t0: float, t1: float, gaps: list[tuple[float, float]]) -> tuple[float, float]:
    edges = [t0]
    for g0, g1 in sorted(gaps):
        edges += [g0, g1]
    edges.append(t1)
    pieces = [(edges[i], edges[i + 1]) for i in range(0, len(edges), 2)]
    return max(pieces, key=lambda p: p[1] - p[0])


def _resample(t: np.ndarray, x: np.ndarray, grid: np.ndarray, native_rate: float, rate: float) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    anti_alias = rate < 0.95 * native_rate
    if anti_alias and len(x) > 30:
        from scipy import signal

        b, a = signal.butter(4, 0.45 * rate / (0.5 * native_rate))
        x = signal.filtfilt(b, a, x, axis=0)
    return np.column_stack([np.interp(grid, t, x[:, j]) for j in range(x.shape[1])])


def _interpolated_gaps(s: SensorStream, t_map: np.ndarray, lo: float, hi: float, max_gap_s: float) -> list[dict]:
    period = 1.0 / s.sampling_rate_hz
    dt = np.diff(t_map)
    idx = np.flatnonzero((dt > 1.5 * period) & (dt <= max_gap_s) & (t_map[:-1] >= lo) & (t_map[1:] <= hi))
    return [{"t_s": float(t_map[i] - lo), "duration_s": float(dt[i])} for i in idx[:50]]


# ------------------------------------------------------------------ the whole pipeline
def synchronise(
    thigh: SensorStream,
    shank: SensorStream,
    *,
    rate_hz: float | None = None,
    mode: str = "auto",
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    on_long_gap: str = "error",
    max_offset_s: float | None = None,
) -> SyncedPair:
    """Synchronise and resample a thigh and a shank stream (see the module docstring).

    ``mode``: "auto" (device clock if shared, else correlation), "clock" (trust the time stamps),
    "xcorr" (always estimate the offset), "start" (align the first samples).
    """
    if mode not in SYNC_MODES:
        raise InputError(f"sync mode must be auto, clock, xcorr or start, got {mode!r}.")
    if on_long_gap not in LONG_GAP_POLICIES:
        raise InputError(f"on_long_gap must be 'error' or 'longest', got {on_long_gap!r}.")
    if rate_hz is not None and not (0 < float(rate_hz) <= 10000):
        raise InputError(f"the output rate must be a positive number of Hz (got {rate_hz}).")
    warnings: list[str] = []
    shared, why = clocks_shared(thigh, shank)
    sync: dict = {"clock_shared": shared, "clock_reason": why}
    offset, drift = 0.0, None
    if mode == "clock" or (mode == "auto" and shared):
        sync["method"] = "device_clock"
        check = refine_offset(thigh.t_s, thigh.gyr_rad_s, shank.t_s, shank.gyr_rad_s, 0.0, search_s=0.5)
        sync["check_residual_lag_s"] = round(check["offset_s"], 4) if check["ok"] else None
        sync["check_r"] = round(check["r"], 3)
        if check["ok"] and abs(check["offset_s"]) > 0.1 and check["r"] > 0.7:
            warnings.append(
                f"the hinge-constraint check matches best with the shank shifted by {check['offset_s']:+.3f} s although "
                "the clocks are shared; check that the two files come from the same recording"
            )
    elif mode == "start":
        offset = float(thigh.t_s[0] - shank.t_s[0])
        sync["method"] = "aligned_starts"
        warnings.append("the two files were aligned at their first samples (no clock or correlation used)")
    else:
        base = float(thigh.t_s[0] - shank.t_s[0])
        coarse = estimate_offset(thigh.t_s, thigh.gyr_rad_s, shank.t_s + base, shank.gyr_rad_s, max_lag_s=max_offset_s)
        sync.update(method="xcorr", coarse_signal=coarse["signal"], coarse_offset_s=None, coarse_r=round(coarse["r"], 3),
                    motion_rad_s=round(coarse["motion_rad_s"], 3))
        if coarse["ok"]:
            offset = base + coarse["offset_s"]
            sync["coarse_offset_s"] = offset
            if coarse["r"] < _XCORR_CLEAR_R:  # not one waveform (gait): the correlation's peak may be off
                offset = _refined_offset(thigh, shank, offset, sync, warnings)
            drift = _estimate_drift(thigh, shank, offset)
        else:
            offset = base
            sync["method"] = "aligned_starts"
            warnings.append(
                f"could not estimate the time offset between the files ({coarse['reason']}); they were aligned at "
                "their first samples, which is only right if both sensors started recording at the same moment"
            )
    shank_t = shank.t_s + offset
    if drift and drift.get("applied"):
        shank_t = shank.t_s + offset + (drift["drift_ppm"] * 1e-6) * (shank.t_s + offset - drift["t_ref_s"])
    sync["offset_s"] = float(offset)
    sync["drift"] = drift
    return _assemble(thigh, shank, shank_t, rate_hz, max_gap_s, on_long_gap, sync, warnings)


def _refined_offset(thigh: SensorStream, shank: SensorStream, offset: float, sync: dict, warnings: list[str]) -> float:
    """The correlation's offset refined: the hinge scan's where its minimum is sharp, else the
    hinge-constrained correlation's; ``sync`` and ``warnings`` say which."""
    scan = hinge_scan_offset(thigh.t_s, thigh.gyr_rad_s, shank.t_s, shank.gyr_rad_s, offset)
    sync["hinge_contrast"] = None if scan["contrast"] is None else round(scan["contrast"], 2)
    if scan["ok"]:
        sync.update(method="xcorr+hinge_scan", hinge_residual=round(scan["residual"], 4))
        return scan["offset_s"]
    fine = refine_offset(thigh.t_s, thigh.gyr_rad_s, shank.t_s, shank.gyr_rad_s, offset)
    if fine["ok"]:
        sync.update(method="xcorr+hinge_refinement", refined_r=round(fine["r"], 3),
                    axis_fit_rms_rad_s=fine["axis_fit_rms_rad_s"])
        return fine["offset_s"]
    warnings.append(
        "the time offset comes from the gyroscope-norm correlation only (the hinge refinement failed: "
        f"{fine.get('reason', 'too little non-sagittal motion')}); it may be off by up to ~0.2 s"
    )
    return offset


def _assemble(thigh, shank, shank_t, rate_hz, max_gap_s, on_long_gap, sync, warnings) -> SyncedPair:
    lo = max(thigh.t_s[0], shank_t[0])
    hi = min(thigh.t_s[-1], shank_t[-1])
    if hi - lo <= 0:
        raise FormatError(
            f"the thigh file ({thigh.source}) and the shank file ({shank.source}) do not overlap in time after "
            f"synchronisation ({sync.get('method')}); were they recorded in the same session?",
            source=None,
        )
    long_gaps = {"thigh": _long_gaps(thigh.t_s, max_gap_s), "shank": _long_gaps(shank_t, max_gap_s)}
    inside = {k: [(g0, g1) for g0, g1 in v if g1 > lo and g0 < hi] for k, v in long_gaps.items()}
    gap_report: dict = {"max_interpolated_s": max_gap_s, "long_gaps": [], "action": None}
    if inside["thigh"] or inside["shank"]:
        seg, (g0, g1) = next((k, v[0]) for k, v in inside.items() if v)
        src = (thigh if seg == "thigh" else shank).source
        gap_report["long_gaps"] = [
            {"segment": k, "t_s": float(g0 - lo), "duration_s": float(g1 - g0)} for k, v in inside.items() for g0, g1 in v
        ][:50]
        if on_long_gap == "error":
            raise FormatError(
                f"the {seg} data has a gap of {g1 - g0:.3f} s at t = {g0 - lo:.2f} s (longer than the {max_gap_s:g} s "
                "that may be interpolated). Pass --on-long-gap longest to keep the longest stretch without such "
                "gaps, raise --max-gap, or cut the file at the gap.",
                source=src,
            )
        new_lo, new_hi = _longest_free_interval(lo, hi, inside["thigh"] + inside["shank"])
        gap_report["action"] = f"kept the longest stretch without long gaps, {new_lo - lo:.2f}..{new_hi - lo:.2f} s"
        warnings.append(f"{len(gap_report['long_gaps'])} long gap(s); {gap_report['action']}")
        lo, hi = new_lo, new_hi
        if hi - lo <= 0:
            raise FormatError("no stretch of data without long gaps is left.", source=thigh.source)
    rate = float(rate_hz) if rate_hz else max(thigh.sampling_rate_hz, shank.sampling_rate_hz)
    n = int(np.floor((hi - lo) * rate + 1e-6)) + 1
    if n < 2:
        raise FormatError(
            f"the thigh and shank data overlap for only {hi - lo:.3f} s; a recording needs at least 2 samples.",
            source=thigh.source,
        )
    grid = lo + np.arange(n) / rate
    out = {
        "thigh_acc_m_s2": _resample(thigh.t_s, thigh.acc_m_s2, grid, thigh.sampling_rate_hz, rate),
        "thigh_gyr_rad_s": _resample(thigh.t_s, thigh.gyr_rad_s, grid, thigh.sampling_rate_hz, rate),
        "shank_acc_m_s2": _resample(shank_t, shank.acc_m_s2, grid, shank.sampling_rate_hz, rate),
        "shank_gyr_rad_s": _resample(shank_t, shank.gyr_rad_s, grid, shank.sampling_rate_hz, rate),
    }
    gap_report["interpolated"] = {
        "thigh": _interpolated_gaps(thigh, thigh.t_s, lo, hi, max_gap_s),
        "shank": _interpolated_gaps(shank, shank_t, lo, hi, max_gap_s),
    }
    filled = filled_report(grid, lo, rate, {"thigh": (thigh.t_s, thigh.sampling_rate_hz),
                                            "shank": (shank_t, shank.sampling_rate_hz)})
    warnings.extend(w for w in [filled_warning(filled)] if w)
    report = {
        "sync": sync,
        "gaps": gap_report,
        "trimmed_s": {
            "thigh_start": float(lo - thigh.t_s[0]), "thigh_end": float(thigh.t_s[-1] - hi),
            "shank_start": float(lo - shank_t[0]), "shank_end": float(shank_t[-1] - hi),
        },
        "resampling": {
            "rate_hz": rate, "method": "linear interpolation",
            "anti_alias_lowpass": [k for k, s in (("thigh", thigh), ("shank", shank)) if rate < 0.95 * s.sampling_rate_hz],
            "native_rates_hz": {"thigh": thigh.sampling_rate_hz, "shank": shank.sampling_rate_hz},
        },
        "t0_device_s": float(lo),
        "interpolated_samples": {k: v for k, v in filled.items() if k != "intervals_s"},
        "interpolated_intervals_s": filled["intervals_s"],
        "warnings": warnings,
    }
    return SyncedPair(grid - lo, report=report, **out)
