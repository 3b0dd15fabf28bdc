"""Gait strides and exercise repetitions from a knee-angle series (pure numpy, no I/O).

Gait: the shank gyroscope's sagittal component (the rate about the flexion axis,
signed so that mid-swing peaks are positive) has one large positive peak per
stride at mid-swing; the first negative minimum after it is initial contact
(Aminian et al. 2002, Salarian et al. 2004). A stride runs from one initial
contact to the next; per stride: stride time, cadence, peak flexion in stance
(first ``stance_window_pct`` of the cycle) and in swing, range of motion, and the
angle resampled to 0-100 % (101 points). When the shank accelerometer is given,
initial contact is refined to the heel-strike impact (the steepest rise of |acc|) between
the rate's zero crossing and that minimum: with smooth kinematics the rate minimum
trails the contact by 50-110 ms, the impact does not.

Squats and jumps: repetitions are excursions of the knee angle above a
threshold with hysteresis; jumps merge the countermovement and the landing of one
jump (separated by the flight) into one repetition. Per repetition: peak flexion.

Entry points: :func:`analyse` (what the service and the live stream call),
:func:`detect_gait_events`, :func:`gait_strides`, :func:`repetitions`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from kneetrack.errors import InputError
from kneetrack.peaks import hysteresis_spans, local_maxima, merge_close, moving_average, peaks_with_distance

CYCLE_POINTS = 101
MAX_CURVES = 300  # per-stride curves returned with the cycle (the mean/SD use all)


@dataclass(frozen=True)
class GaitParams:
    """Tuning of the gait event detector.

    smoothing_s: centred moving-average window applied to the rate before detection.
    stride_time_range_s: plausible stride times (walking ~1.0-1.3 s, running ~0.6-0.8 s).
    swing_peak_fraction: a mid-swing peak exceeds this fraction of the typical (90th
        percentile of the peaks within +-local_window_s) swing peak rate, and
        min_swing_rate_rad_s (86 deg/s; slow walking swings at 3-5 rad/s).
    ic_search_fraction: initial contact is searched up to this fraction of the stride
        time after mid-swing.
    stance_window_pct: the stance peak is taken within the first ... % of the cycle.
    stride_tolerance: strides whose time differs from the median of their ``median_window``
        neighbours by more than this fraction are rejected (turns, stops, missed events).
    impact_lead_s: the impact search starts this long before the rate's zero crossing.
    """

    smoothing_s: float = 0.03
    stride_time_range_s: tuple[float, float] = (0.4, 2.5)
    swing_peak_fraction: float = 0.45
    ic_search_fraction: float = 0.45
    stance_window_pct: float = 40.0
    stride_tolerance: float = 0.35
    impact_lead_s: float = 0.03
    median_window: int = 7
    min_swing_rate_rad_s: float = 1.5
    local_window_s: float = 3.0


@dataclass(frozen=True)
class RepetitionParams:
    """Tuning of the repetition detector (angles in deg).

    enter_fraction / exit_fraction: hysteresis thresholds between the baseline
        (5th percentile) and the top (99th percentile) of the angle.
    min_range_deg: below this angle range there are no repetitions.
    merge_gap_s: excursions closer than this are one repetition (jumps: the flight).
    smoothing_s: moving average before thresholding.
    """

    enter_fraction: float = 0.5
    exit_fraction: float = 0.25
    min_range_deg: float = 15.0
    merge_gap_s: float = 0.0
    smoothing_s: float = 0.1
    min_duration_s: float = 0.3


JUMP_PARAMS = RepetitionParams(merge_gap_s=1.0)


# ------------------------------------------------------------------ helpers
def _check_series(t_s: np.ndarray, values: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(values, dtype=float)
    if t.ndim != 1 or v.shape[:1] != t.shape:
        raise InputError(f"{name} must have one value per time stamp: t has shape {t.shape}, {name} {v.shape}.")
    if len(t) > 1 and np.any(np.diff(t) <= 0):
        raise InputError("time must be strictly increasing for stride detection.")
    return t, v


def sagittal_rate(shank_gyr_rad_s: np.ndarray, shank_axis: np.ndarray | None = None) -> np.ndarray:
    """(N,) shank rate about the flexion axis in rad/s, signed so mid-swing peaks are positive.

    ``shank_axis`` is the flexion axis in shank-sensor coordinates (from the calibration);
    without it the direction of largest angular-rate variance is used.
    """
    gyr = np.asarray(shank_gyr_rad_s, dtype=float)
    if gyr.ndim != 2 or gyr.shape[1] != 3:
        raise InputError(f"the shank gyroscope must have shape (N, 3), got {gyr.shape}.")
    if shank_axis is None:
        finite = gyr[np.all(np.isfinite(gyr), axis=1)]
        if len(finite) < 3:
            raise InputError("the shank gyroscope has fewer than 3 finite samples.")
        _, vecs = np.linalg.eigh(finite.T @ finite)
        axis = vecs[:, -1]
    else:
        axis = np.asarray(shank_axis, dtype=float)
        axis = axis / np.linalg.norm(axis)
    rate = gyr @ axis
    finite = rate[np.isfinite(rate)]
    if len(finite) and np.percentile(finite, 99.5) < -np.percentile(finite, 0.5):
        rate = -rate  # the swing peaks are the largest excursions: make them positive
    return rate


def stride_period_s(t_s: np.ndarray, rate: np.ndarray, params: GaitParams = GaitParams()) -> float | None:
    """Typical stride time from the autocorrelation of the rate (None if not periodic)."""
    fs = 1.0 / float(np.median(np.diff(t_s)))
    x = np.nan_to_num(rate - np.nanmean(rate))
    lo, hi = (int(round(s * fs)) for s in params.stride_time_range_s)
    if len(x) < 2 * lo + 2 or np.allclose(x, 0):
        return None
    n = int(2 ** np.ceil(np.log2(2 * len(x))))
    spec = np.fft.rfft(x, n)
    ac = np.fft.irfft(spec * np.conj(spec), n)[: len(x)]
    ac = ac / ac[0]
    hi = min(hi, len(x) - 1)
    if hi <= lo:
        return None
    seg = ac[lo:hi + 1]
    peaks = local_maxima(seg)
    if len(peaks) == 0:
        return None
    best = seg[peaks].max()
    if best < 0.2:
        return None
    first = peaks[seg[peaks] >= 0.8 * best][0]  # the fundamental, not a multiple of it
    return float((first + lo) / fs)


# --------------------------------------------------------------------- gait
@dataclass(frozen=True)
class GaitEvents:
    mid_swing_idx: np.ndarray
    initial_contact_idx: np.ndarray
    stride_period_s: float | None


def detect_gait_events(t_s: np.ndarray, rate_rad_s: np.ndarray, params: GaitParams = GaitParams(),
                       shank_acc_m_s2: np.ndarray | None = None) -> GaitEvents:
    """Mid-swing peaks and initial contacts (sample indices) from the sagittal shank rate
    (and, if given, the (N, 3) shank accelerometer for the impact refinement)."""
    t, rate = _check_series(t_s, rate_rad_s, "rate")
    acc_norm = None
    if shank_acc_m_s2 is not None:
        acc = np.asarray(shank_acc_m_s2, dtype=float)
        if acc.shape != (len(t), 3):
            raise InputError(f"the shank accelerometer must have shape ({len(t)}, 3), got {acc.shape}.")
        acc_norm = np.nan_to_num(np.linalg.norm(acc, axis=1))
    empty = GaitEvents(np.zeros(0, int), np.zeros(0, int), None)
    if len(t) < 10:
        return empty
    fs = 1.0 / float(np.median(np.diff(t)))
    smooth = moving_average(np.nan_to_num(rate), max(1, int(round(params.smoothing_s * fs))))
    period = stride_period_s(t, smooth, params)
    if period is None:
        return empty
    cand = peaks_with_distance(smooth, 0.0, max(1, int(0.6 * period * fs)))
    if len(cand) == 0:
        return GaitEvents(np.zeros(0, int), np.zeros(0, int), period)
    mid = cand[_swing_peaks(t[cand], smooth[cand], params)]
    ics = []
    gaps = np.diff(mid) if len(mid) > 1 else np.zeros(0, int)
    lo_n, hi_n = (int(round(x * fs)) for x in params.stride_time_range_s)
    for k, i in enumerate(mid):
        # this stride's own length (the gap to a neighbouring swing) when plausible, else the typical one
        near = [g for g in (gaps[k] if k < len(gaps) else None, gaps[k - 1] if k > 0 else None)
                if g is not None and lo_n <= g <= hi_n]
        stride_n = near[0] if near else period * fs
        stop = min(len(smooth) - 1, i + int(params.ic_search_fraction * stride_n))
        if k + 1 < len(mid):
            stop = min(stop, mid[k + 1])
        ic = _first_negative_minimum(smooth, i, stop)
        if ic is None:
            continue
        if acc_norm is not None:
            ic = _impact_near(acc_norm, smooth, i, ic, int(round(params.impact_lead_s * fs)))
        ics.append(ic)
    return GaitEvents(mid, np.asarray(ics, dtype=int), period)


def _swing_peaks(t_peak_s: np.ndarray, height: np.ndarray, params: GaitParams) -> np.ndarray:
    """Mask of the candidate peaks that are swings: above ``min_swing_rate_rad_s`` and above
    ``swing_peak_fraction`` of the highest candidate within ``+-local_window_s`` (so a walking
    bout next to a running bout keeps its own, lower, swing peaks)."""
    keep = np.zeros(len(height), dtype=bool)
    for k in range(len(height)):
        near = np.abs(t_peak_s - t_peak_s[k]) <= params.local_window_s
        ref = np.percentile(height[near], 90)
        keep[k] = height[k] >= max(params.min_swing_rate_rad_s, params.swing_peak_fraction * ref)
    return keep


def _first_negative_minimum(x: np.ndarray, start: int, stop: int) -> int | None:
    seg = x[start:stop + 1]
    neg = np.flatnonzero(seg < 0)
    if len(neg) == 0:
        return None
    j0 = neg[0]
    for j in range(j0, len(seg) - 1):
        if seg[j] < 0 and seg[j] <= seg[j + 1] and (j == 0 or seg[j] <= seg[j - 1]):
            return start + j
    return None


def _impact_near(acc_norm: np.ndarray, rate: np.ndarray, peak: int, minimum: int, lead: int) -> int:
    """The onset of the impact: the steepest rise of |acc| between the rate's zero crossing
    after ``peak`` (minus ``lead`` samples) and the rate ``minimum``."""
    zero = peak + int(np.flatnonzero(rate[peak:minimum + 1] < 0)[0])
    lo = max(peak, zero - lead)
    if minimum - lo < 2:
        return minimum
    return lo + 1 + int(np.argmax(np.diff(acc_norm[lo:minimum + 1])))


def _resample_cycle(t: np.ndarray, angle: np.ndarray, i0: int, i1: int) -> np.ndarray:
    pct = np.linspace(0.0, 1.0, CYCLE_POINTS)
    seg_t = (t[i0:i1 + 1] - t[i0]) / (t[i1] - t[i0])
    return np.interp(pct, seg_t, angle[i0:i1 + 1])


def _interior_peak(curve: np.ndarray) -> float:
    """The largest local maximum of a window (its max if it has none inside)."""
    peaks = local_maxima(curve)
    return float(curve[peaks].max()) if len(peaks) else float(np.nanmax(curve))


def gait_strides(t_s: np.ndarray, knee_flexion_deg: np.ndarray, shank_gyr_rad_s: np.ndarray, *,
                 shank_acc_m_s2: np.ndarray | None = None, shank_axis: np.ndarray | None = None,
                 params: GaitParams = GaitParams()) -> dict[str, Any]:
    """Per-stride metrics (see the module doc); ``{"kind": "gait", "items", "cycle", "summary",
    "events": {"initial_contact_s", "mid_swing_s"}}``."""
    t, angle = _check_series(t_s, knee_flexion_deg, "knee_flexion_deg")
    rate = sagittal_rate(shank_gyr_rad_s, shank_axis)
    ev = detect_gait_events(t, rate, params, shank_acc_m_s2)
    ic = ev.initial_contact_idx
    items, curves = [], []
    if len(ic) >= 2:
        times = t[ic[1:]] - t[ic[:-1]]
        lo, hi = params.stride_time_range_s
        plausible = (times >= lo) & (times <= hi)
        local = _local_median(times, plausible, params.median_window)
        for k in range(len(ic) - 1):
            i0, i1, st = ic[k], ic[k + 1], float(times[k])
            med = local[k]
            if not plausible[k] or not np.isfinite(med) or abs(st - med) > params.stride_tolerance * med:
                continue
            if not np.all(np.isfinite(angle[i0:i1 + 1])):
                continue
            curve = _resample_cycle(t, angle, i0, i1)
            split = int(round(params.stance_window_pct))
            items.append({
                "index": len(items),
                "t_start_s": float(t[i0]),
                "t_end_s": float(t[i1]),
                "stride_time_s": st,
                "cadence_steps_per_min": 120.0 / st,
                "peak_stance_flexion_deg": _interior_peak(curve[: split + 1]),
                "peak_swing_flexion_deg": float(curve[split:].max()),
                "range_of_motion_deg": float(curve.max() - curve.min()),
            })
            curves.append(curve)
    return {
        "kind": "gait",
        "items": items,
        "cycle": _cycle(curves),
        "summary": _gait_summary(items),
        "events": {"initial_contact_s": [float(x) for x in t[ic]],
                   "mid_swing_s": [float(x) for x in t[ev.mid_swing_idx]]},
    }


def _local_median(values: np.ndarray, valid: np.ndarray, window: int) -> np.ndarray:
    """Median of the valid values among the ``window`` neighbours of each element, so that a
    change of speed (walking, then running) is judged against its own strides."""
    out = np.full(len(values), np.nan)
    half = window // 2
    for k in range(len(values)):
        lo, hi = max(0, k - half), min(len(values), k + half + 1)
        v = values[lo:hi][valid[lo:hi]]
        if len(v):
            out[k] = float(np.median(v))
    return out


def _mean_sd(values: list[float]) -> tuple[float | None, float | None]:
    if not values:
        return None, None
    arr = np.asarray(values, dtype=float)
    return float(arr.mean()), float(arr.std(ddof=1)) if len(arr) > 1 else 0.0


def _gait_summary(items: list[dict[str, Any]]) -> dict[str, Any] | None:
    if not items:
        return None
    out: dict[str, Any] = {"count": len(items)}
    st_mean, st_sd = _mean_sd([it["stride_time_s"] for it in items])
    out["cadence_steps_per_min"] = 120.0 / st_mean
    out["stride_time_s_mean"], out["stride_time_s_sd"] = st_mean, st_sd
    for key in ("peak_stance_flexion_deg", "peak_swing_flexion_deg"):
        out[f"{key}_mean"], out[f"{key}_sd"] = _mean_sd([it[key] for it in items])
    out["range_of_motion_deg_mean"], out["range_of_motion_deg_sd"] = _mean_sd(
        [it["range_of_motion_deg"] for it in items])
    return out


def _cycle(curves: list[np.ndarray]) -> dict[str, Any] | None:
    if not curves:
        return None
    arr = np.vstack(curves)
    sd = arr.std(axis=0, ddof=1) if len(arr) > 1 else np.zeros(arr.shape[1])
    return {
        "pct": [float(x) for x in np.linspace(0.0, 100.0, CYCLE_POINTS)],
        "mean_deg": arr.mean(axis=0).tolist(),
        "sd_deg": sd.tolist(),
        "curves_deg": arr[:MAX_CURVES].tolist(),
    }


# -------------------------------------------------------------- repetitions
def repetitions(t_s: np.ndarray, knee_flexion_deg: np.ndarray,
                params: RepetitionParams = RepetitionParams()) -> dict[str, Any]:
    """Repetitions (squats, jumps) as knee-angle excursions with hysteresis.

    Returns ``{"kind": "repetitions", "items": [{index, t_start_s, t_end_s, peak_flexion_deg,
    t_peak_s, range_of_motion_deg}], "cycle", "summary": {count, peak_flexion_deg_mean, ..._sd}}``.
    """
    t, angle = _check_series(t_s, knee_flexion_deg, "knee_flexion_deg")
    empty = {"kind": "repetitions", "items": [], "cycle": None, "summary": None}
    finite = np.isfinite(angle)
    if finite.sum() < 10:
        return empty
    fs = 1.0 / float(np.median(np.diff(t)))
    a = np.interp(t, t[finite], angle[finite])
    smooth = moving_average(a, max(1, int(round(params.smoothing_s * fs))))
    base, top = np.percentile(smooth, 5), np.percentile(smooth, 99)
    if top - base < params.min_range_deg:
        return empty
    enter = base + params.enter_fraction * (top - base)
    leave = base + params.exit_fraction * (top - base)
    spans = hysteresis_spans(smooth, enter, leave)
    spans = merge_close(spans, t, params.merge_gap_s)
    items, curves = [], []
    for i0, i1 in spans:
        if t[i1] - t[i0] < params.min_duration_s:
            continue
        seg = a[i0:i1 + 1]
        k = int(np.argmax(seg))
        curves.append(_resample_cycle(t, a, i0, i1))
        items.append({
            "index": len(items),
            "t_start_s": float(t[i0]),
            "t_end_s": float(t[i1]),
            "t_peak_s": float(t[i0 + k]),
            "peak_flexion_deg": float(seg[k]),
            "range_of_motion_deg": float(seg.max() - seg.min()),
        })
    summary = None
    if items:
        m, sd = _mean_sd([it["peak_flexion_deg"] for it in items])
        summary = {"count": len(items), "peak_flexion_deg_mean": m, "peak_flexion_deg_sd": sd}
    return {"kind": "repetitions", "items": items, "cycle": _cycle(curves), "summary": summary}


# ----------------------------------------------------------------- dispatch
def analyse(kind: str, t_s: np.ndarray, knee_flexion_deg: np.ndarray, shank_gyr_rad_s: np.ndarray | None = None,
            *, shank_acc_m_s2: np.ndarray | None = None, shank_axis: np.ndarray | None = None) -> dict[str, Any]:
    """Strides or repetitions of one recording.

    kind: "gait" (walking/jogging/running), "squats" or "repetitions", "jumps", or "auto"
    (gait if at least 3 consistent strides cover half of the recording, else repetitions,
    else none). Returns the dict of :func:`gait_strides` / :func:`repetitions`, or
    ``{"kind": "none", ...}``.
    """
    none = {"kind": "none", "items": [], "cycle": None, "summary": None}
    t, angle = _check_series(t_s, knee_flexion_deg, "knee_flexion_deg")
    if len(t) < 10:
        return none
    if kind == "gait":
        if shank_gyr_rad_s is None:
            raise InputError("gait strides need the shank gyroscope.")
        return gait_strides(t, angle, shank_gyr_rad_s, shank_acc_m_s2=shank_acc_m_s2, shank_axis=shank_axis)
    if kind in ("squats", "repetitions"):
        return repetitions(t, angle)
    if kind == "jumps":
        return repetitions(t, angle, JUMP_PARAMS)
    if kind != "auto":
        raise InputError(f"unknown analysis kind {kind!r}; use gait, squats, jumps, repetitions or auto.")
    if shank_gyr_rad_s is not None:
        gait = gait_strides(t, angle, shank_gyr_rad_s, shank_acc_m_s2=shank_acc_m_s2, shank_axis=shank_axis)
        covered = sum(it["stride_time_s"] for it in gait["items"])
        if len(gait["items"]) >= 3 and covered >= 0.5 * (t[-1] - t[0]):
            return gait
    reps = repetitions(t, angle)
    return reps if len(reps["items"]) >= 2 else none
