"""Bouts found by themselves: where a recording is standing, walking, running, squatting,
jumping or doing something else, from the signals alone (pure numpy, no I/O).

1. Activity level: the larger of the two gyroscopes' moving RMS (``level_window_s``). Above
   ``active_enter_rad_s`` a burst begins; it reaches back and on while the level stays above
   ``active_exit_rad_s`` (hysteresis); quiet gaps shorter than ``fill_gap_s`` are inside a burst.
2. Each burst is classified:
   * gait, when ``strides.gait_strides`` finds at least ``gait_min_strides`` consistent strides
     covering ``gait_min_cover`` of it with a swing of at least ``gait_min_swing_deg``; walking
     below ``walk_max_cadence`` steps/min (with the stance flexion deciding between
     ``walk_max_cadence`` and ``run_min_cadence``: running bends the knee in stance, walking
     hardly), else running. A gait burst whose strides change between walking and running for at
     least ``min_run_strides`` strides is split there (a treadmill sped up without a pause). A
     running bout's pace is jogging or running by its median cadence and swing flexion
     (``vocab.pace_of``); bouts are not split by pace;
   * jumps, when both sensors are in free fall (|acc| below ``flight_acc_m_s2``) for at least
     ``min_flight_s``: a flight, which running's short, swinging one never is;
   * squats, when the knee makes repetitions (``strides.repetitions``) of at least
     ``squat_min_range_deg``;
   * other (e.g. the AA rotation, stepping about), and a short such burst (< ``min_other_s``)
     is standing that shifted its weight; within a burst, "other" shorter than ``absorb_other_s``
     beside gait belongs to the gait (a turn, the first or last step).
3. Neighbouring bursts of the same activity closer than ``merge_gap_s`` (``gait_merge_gap_s``
   for walking and running) are one bout (the
   standing between two jumps or squats belongs to the set); the rest is standing, and standing
   shorter than ``min_standing_s`` between two bouts is shared out between them.

The spans tile the recording: every sample belongs to exactly one bout.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from kneetrack import strides
from kneetrack.bouts.signals import BoutSignals
from kneetrack.bouts.vocab import Activity, Source, pace_of


@dataclass(frozen=True)
class DetectParams:
    level_window_s: float = 0.5
    active_enter_rad_s: float = 0.3
    active_exit_rad_s: float = 0.15
    fill_gap_s: float = 0.5
    min_other_s: float = 1.5
    absorb_other_s: float = 3.0  # "other" shorter than this beside gait is that gait (a turn, the last step)
    merge_gap_s: float = 4.0  # repetitions and other
    gait_merge_gap_s: float = 2.0
    min_standing_s: float = 1.0
    gait_min_strides: int = 3
    gait_min_cover: float = 0.5
    gait_min_swing_deg: float = 25.0
    walk_max_cadence: float = 125.0
    run_min_cadence: float = 145.0
    run_min_stance_flexion_deg: float = 27.0
    min_run_strides: int = 4
    swing_gap_factor: float = 2.2
    max_swing_gap_s: float = 3.5
    flight_acc_m_s2: float = 3.0
    min_flight_s: float = 0.2
    squat_min_range_deg: float = 40.0


@dataclass(frozen=True)
class Span:
    """A bout's time range and label (before its statistics)."""

    activity: str
    t_start_s: float
    t_end_s: float
    pace: str | None = None
    source: str = Source.AUTO.value


def detect(sig: BoutSignals, params: DetectParams | None = None) -> list[Span]:
    """The recording's bouts, in time order, tiling it from its first to its last sample."""
    params = params or DetectParams()
    t = sig.t_s
    bursts = _bursts(sig, params)
    spans: list[Span] = []
    for a, b in bursts:
        spans.extend(_classify(sig, a, b, params))
    spans = [s for s in spans if not (s.activity == Activity.OTHER and s.t_end_s - s.t_start_s < params.min_other_s)]
    spans = _merge_same(spans, params)
    return tile(spans, float(t[0]), float(t[-1]), params.min_standing_s)


# ------------------------------------------------------------------ bursts
def _moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving mean over ``n`` samples (cumulative sums: O(N) at any window)."""
    if n <= 1:
        return x.astype(float)
    c = np.concatenate([[0.0], np.cumsum(x, dtype=float)])
    half = n // 2
    idx = np.arange(len(x))
    lo, hi = np.maximum(idx - half, 0), np.minimum(idx + n - half, len(x))
    return (c[hi] - c[lo]) / (hi - lo)


def activity_level(sig: BoutSignals, params: DetectParams | None = None) -> np.ndarray:
    """(N,) rad/s: the larger moving RMS of the two gyroscopes' magnitudes (or of the knee's rate
    of change in rad/s, when only the angle is known)."""
    params = params or DetectParams()
    n = max(1, int(round(params.level_window_s * sig.sampling_rate_hz)))
    if sig.thigh_gyr_norm_rad_s is None:
        rate = np.gradient(np.deg2rad(np.nan_to_num(sig.knee_flexion_deg)), sig.t_s)
        return np.sqrt(_moving_mean(rate ** 2, n))
    return np.sqrt(np.maximum(_moving_mean(sig.thigh_gyr_norm_rad_s ** 2, n),
                              _moving_mean(sig.shank_gyr_norm_rad_s ** 2, n)))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs (stop exclusive) of the True runs of ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _bursts(sig: BoutSignals, params: DetectParams) -> list[tuple[float, float]]:
    t, level = sig.t_s, activity_level(sig, params)
    above_exit = level > params.active_exit_rad_s
    out: list[tuple[int, int]] = []
    for i0, i1 in _runs(above_exit):
        if level[i0:i1].max() > params.active_enter_rad_s:
            if out and t[i0] - t[out[-1][1] - 1] < params.fill_gap_s:
                out[-1] = (out[-1][0], i1)
            else:
                out.append((i0, i1))
    return [(float(t[i0]), float(t[i1 - 1])) for i0, i1 in out]


# ---------------------------------------------------------- classification
def _classify(sig: BoutSignals, a: float, b: float, params: DetectParams) -> list[Span]:
    """A burst's spans: its gait stretches, and the rest classified as a whole."""
    gait = _gait_spans(sig, a, b, params) if sig.has_sensors else []
    out: list[Span] = []
    cursor = a
    for g in gait + [None]:
        stop = g.t_start_s if g is not None else b
        label = _non_gait(sig, cursor, stop, params) if stop > cursor else None
        if label is not None and (not gait or stop - cursor >= _keep_beside_gait_s(label, params)):
            out.append(Span(label, cursor, stop))
        elif g is not None:  # a short remainder before a gait stretch is part of it
            g = replace(g, t_start_s=cursor)
        elif out:
            out[-1] = replace(out[-1], t_end_s=stop)
        if g is not None:
            out.append(g)
            cursor = g.t_end_s
    return out


def _keep_beside_gait_s(label: str, params: DetectParams) -> float:
    return params.absorb_other_s if label == Activity.OTHER else params.min_other_s


def _non_gait(sig: BoutSignals, a: float, b: float, params: DetectParams) -> str:
    if _n_flights(sig, a, b, params):
        return Activity.JUMPS.value
    sl = sig.window(a - 0.5, b + 0.5)
    reps = strides.repetitions(sig.t_s[sl], sig.knee_flexion_deg[sl])
    if any(it["range_of_motion_deg"] >= params.squat_min_range_deg for it in reps["items"]):
        return Activity.SQUATS.value
    return Activity.OTHER.value


def _n_flights(sig: BoutSignals, a: float, b: float, params: DetectParams) -> int:
    if sig.thigh_acc_norm_m_s2 is None:
        return 0
    sl = sig.window(a, b)
    free = (sig.thigh_acc_norm_m_s2[sl] < params.flight_acc_m_s2) & (sig.shank_acc_norm_m_s2[sl] < params.flight_acc_m_s2)
    t = sig.t_s[sl]
    return sum(1 for i0, i1 in _runs(free) if t[i1 - 1] - t[i0] >= params.min_flight_s)


def _gait_spans(sig: BoutSignals, a: float, b: float, params: DetectParams) -> list[Span]:
    """The burst's stretches of regular mid-swing peaks (``strides.detect_gait_events``): at least
    ``gait_min_strides`` + 1 swings, each within ``swing_gap_factor`` x the median interval (and
    ``max_swing_gap_s``) of the last (a turn or a missed swing is still the same walk), with the knee
    swinging through ``gait_min_swing_deg``; split where the strides change walking <-> running."""
    sl = sig.window(a - 0.5, b + 0.5)
    t, angle = sig.t_s[sl], sig.knee_flexion_deg[sl]
    if len(t) < 10:
        return []
    zeros = np.zeros(len(t))
    acc = sig.shank_acc_norm_m_s2
    res = strides.gait_strides(t, angle, np.column_stack([sig.shank_rate_rad_s[sl], zeros, zeros]),
                               shank_axis=np.array([1.0, 0.0, 0.0]),
                               shank_acc_m_s2=None if acc is None else np.column_stack([acc[sl], zeros, zeros]))
    swings = np.asarray([x for x in res["events"]["mid_swing_s"] if a <= x <= b])
    if len(swings) < params.gait_min_strides + 1:
        return []
    gaps = np.diff(swings)
    typical = float(np.median(gaps))
    breaks = np.flatnonzero((gaps > params.swing_gap_factor * typical) | (gaps > params.max_swing_gap_s))
    out: list[Span] = []
    for group in np.split(swings, breaks + 1):
        if len(group) < params.gait_min_strides + 1:
            continue
        step = float(np.median(np.diff(group)))
        g0, g1 = max(a, group[0] - 0.5 * step), min(b, group[-1] + 0.5 * step)
        base = np.nanpercentile(angle, 5)
        swing_deg = [np.nanmax(angle[(t >= x - 0.25 * step) & (t <= x + 0.25 * step)]) - base for x in group]
        if np.median(swing_deg) < params.gait_min_swing_deg:
            continue
        items = [it for it in res["items"] if g0 <= 0.5 * (it["t_start_s"] + it["t_end_s"]) <= g1]
        if not items:  # no accepted stride: the swings' own rhythm
            items = [{"t_start_s": float(x), "t_end_s": float(y), "cadence_steps_per_min": 120.0 / (y - x),
                      "peak_stance_flexion_deg": 0.0} for x, y in zip(group[:-1], group[1:])]
        out.extend(_split_by_activity(items, g0, g1, params))
    return out


def _split_by_activity(items: list[dict], a: float, b: float, params: DetectParams) -> list[Span]:
    labels = [_stride_activity(it, params) for it in items]
    runs = _label_runs(labels, params.min_run_strides)
    out = []
    for k, (activity, i0, i1) in enumerate(runs):
        t0 = a if k == 0 else items[i0]["t_start_s"]
        t1 = b if k == len(runs) - 1 else items[runs[k + 1][1]]["t_start_s"]
        out.append(Span(activity, float(t0), float(t1), _pace(activity, items[i0:i1 + 1])))
    return out


def _stride_activity(item: dict, params: DetectParams) -> str:
    """Walking or running, by the stride's cadence (and its stance flexion in between)."""
    cadence = item["cadence_steps_per_min"]
    if cadence < params.walk_max_cadence:
        running = False
    elif cadence >= params.run_min_cadence:
        running = True
    else:
        running = item["peak_stance_flexion_deg"] >= params.run_min_stance_flexion_deg
    return Activity.RUNNING.value if running else Activity.WALKING.value


def _pace(activity: str, items: list[dict]) -> str | None:
    """A running bout's pace by its median cadence and swing flexion (``vocab.pace_of``; a bout is
    not split by pace: the treadmill's speed changes continuously, the activity does not)."""
    if activity != Activity.RUNNING:
        return None
    cadence = float(np.median([it["cadence_steps_per_min"] for it in items]))
    swings = [it["peak_swing_flexion_deg"] for it in items if it.get("peak_swing_flexion_deg") is not None]
    return pace_of(cadence, float(np.median(swings)) if swings else None)


def _label_runs(labels: list, min_run: int) -> list[tuple[object, int, int]]:
    """Runs (label, first, last index) of equal labels; a run shorter than ``min_run`` joins its
    longer neighbour, so a stray stride never makes a bout of its own."""
    runs = []
    for k, lab in enumerate(labels):
        if runs and runs[-1][0] == lab:
            runs[-1] = (lab, runs[-1][1], k)
        else:
            runs.append((lab, k, k))
    while len(runs) > 1:
        lengths = [r[2] - r[1] + 1 for r in runs]
        k = int(np.argmin(lengths))
        if lengths[k] >= min_run:
            break
        if k == 0:
            j = 1
        elif k == len(runs) - 1:
            j = k - 1
        else:
            j = k - 1 if lengths[k - 1] >= lengths[k + 1] else k + 1
        lo, hi = min(k, j), max(k, j)
        merged = (runs[j][0], runs[lo][1], runs[hi][2])
        runs[lo:hi + 1] = [merged]
        # neighbours that now carry the same label become one run
        i = 0
        while i < len(runs) - 1:
            if runs[i][0] == runs[i + 1][0]:
                runs[i:i + 2] = [(runs[i][0], runs[i][1], runs[i + 1][2])]
            else:
                i += 1
    return runs


# --------------------------------------------------------------- tiling
def _merge_same(spans: list[Span], params: DetectParams) -> list[Span]:
    out: list[Span] = []
    for s in sorted(spans, key=lambda s: s.t_start_s):
        gap_s = params.gait_merge_gap_s if s.activity in (Activity.WALKING, Activity.RUNNING) else params.merge_gap_s
        if out and (out[-1].activity, out[-1].pace) == (s.activity, s.pace) and s.t_start_s - out[-1].t_end_s <= gap_s:
            out[-1] = replace(out[-1], t_end_s=max(out[-1].t_end_s, s.t_end_s))
        else:
            out.append(s)
    return out


def tile(spans: list[Span], t_first_s: float, t_last_s: float, min_standing_s: float) -> list[Span]:
    """``spans`` (time order, not overlapping) with standing in the gaps, from ``t_first_s`` to
    ``t_last_s``; a gap shorter than ``min_standing_s`` goes half to each neighbour (all of it to
    the only one at the recording's ends)."""
    out: list[Span] = []
    cursor = t_first_s
    for s in spans:
        s = replace(s, t_start_s=max(s.t_start_s, cursor), t_end_s=min(s.t_end_s, t_last_s))
        if s.t_end_s <= s.t_start_s:
            continue
        gap = s.t_start_s - cursor
        if gap >= min_standing_s:
            out.append(Span(Activity.STANDING.value, cursor, s.t_start_s))
        elif gap > 0:
            if out:
                mid = cursor + 0.5 * gap
                out[-1] = replace(out[-1], t_end_s=mid)
                s = replace(s, t_start_s=mid)
            else:
                s = replace(s, t_start_s=cursor)
        out.append(s)
        cursor = s.t_end_s
    if t_last_s - cursor >= min_standing_s or not out:
        out.append(Span(Activity.STANDING.value, cursor, t_last_s))
    elif t_last_s > cursor:
        out[-1] = replace(out[-1], t_end_s=t_last_s)
    merged: list[Span] = []
    for s in out:
        if merged and merged[-1].activity == s.activity == Activity.STANDING:
            merged[-1] = replace(merged[-1], t_end_s=s.t_end_s)
        else:
            merged.append(s)
    return merged
