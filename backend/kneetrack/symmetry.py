"""Left-right symmetry of gait from the strides of both legs (pure Python/numpy, no I/O).

Strides are paired by their gait events, not by their index: a left stride (from one left
initial contact to the next) is paired with the right stride that *begins during it* (the right
initial contact falls near 50 % of the left cycle in gait) and overlaps it by at least
``min_overlap_fraction`` of the left stride's time. Each stride is in one pair at most; a stride
whose partner was not detected (a turn, a stop, a missed event) stays unpaired, so one missing
stride never shifts the pairs after it.

Per pair, per bout (paired strides without a break of more than ``bout_gap_strides`` median
stride times) and over the recording: peak swing flexion, peak stance flexion (the loading
response), range of motion and stride time, left and right, their difference (right - left) and
the **symmetry index of Robinson et al. (1987)**::

    SI = 100 * (X_right - X_left) / (0.5 * (X_right + X_left))   [%]

(0: symmetric; positive: the right value is larger). A metric is flagged where |SI| exceeds
``threshold_pct`` (10 % by default, a coach's setting). Bout and recording values are the means
of their pairs' left and right values, and their SI is that of the means. Each pair also has the
phase of the right initial contact in the left stride (``right_phase_pct``, 50 % in even gait).

Robinson RO, Herzog W, Nigg BM (1987). Use of force platform variables to quantify the effects of
chiropractic manipulation on gait symmetry. J Manipulative Physiol Ther 10(4):172-176.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from kneetrack.errors import InputError
from kneetrack.peaks import local_maxima
from kneetrack.strides import CYCLE_POINTS

METRICS = ("peak_swing_flexion_deg", "peak_stance_flexion_deg", "range_of_motion_deg", "stride_time_s")
DEFINITION = "robinson_1987"
FORMULA = "100 * (right - left) / (0.5 * (right + left))"


@dataclass(frozen=True)
class SymmetryParams:
    """threshold_pct: |SI| above this flags a metric (coach's setting, 10 % is common).
    min_overlap_fraction: a right stride must overlap its left stride by this fraction of the left's time.
    bout_gap_strides: a break longer than this many median stride times between pairs starts a new bout.
    min_mean_deg: below this mean of left and right (an angle metric) the SI is not computed (None): an
        index of two near-zero angles says nothing (stride times are always compared)."""

    threshold_pct: float = 10.0
    min_overlap_fraction: float = 0.25
    bout_gap_strides: float = 2.5
    min_mean_deg: float = 1.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.threshold_pct) and self.threshold_pct > 0):
            raise InputError(f"the symmetry threshold must be a positive percentage, got {self.threshold_pct}.")
        if not 0 < self.min_overlap_fraction <= 1:
            raise InputError("min_overlap_fraction must be in (0, 1].")


def symmetry_index_pct(left: float, right: float, min_mean: float = 1e-9) -> float | None:
    """Robinson et al. 1987: 100 (right - left) / (0.5 (right + left)); None if |mean| < ``min_mean``."""
    mean = 0.5 * (left + right)
    if not np.isfinite(mean) or abs(mean) < min_mean:
        return None
    return float(100.0 * (right - left) / mean)


def window_metrics(t_s: np.ndarray, angle_deg: np.ndarray, t0_s: float, t1_s: float,
                   stance_window_pct: float = 40.0) -> dict[str, float] | None:
    """Peak swing flexion, peak stance flexion and range of motion of ``angle_deg`` over the stride
    ``[t0_s, t1_s]``, defined as :func:`kneetrack.strides.gait_strides` defines them: the stride resampled
    to 0-100 % (101 points, linear interpolation), peak swing the maximum from ``stance_window_pct`` on,
    peak stance the largest local maximum up to it (its maximum if it has none), range of motion max - min.
    The same function scores any series (an estimate, a reference, the truth) in the same stride windows.
    None when the series does not cover the stride."""
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(angle_deg, dtype=float)
    if len(t) < 2 or not t1_s > t0_s or t0_s < t[0] or t1_s > t[-1]:
        return None
    curve = np.interp(np.linspace(t0_s, t1_s, CYCLE_POINTS), t, a)
    if not np.all(np.isfinite(curve)):
        return None
    split = int(round(stance_window_pct))
    stance = curve[: split + 1]
    peaks = local_maxima(stance)
    return {"peak_swing_flexion_deg": float(curve[split:].max()),
            "peak_stance_flexion_deg": float(stance[peaks].max() if len(peaks) else stance.max()),
            "range_of_motion_deg": float(curve.max() - curve.min())}


def pair_strides(left: Sequence[dict[str, Any]], right: Sequence[dict[str, Any]],
                 min_overlap_fraction: float = 0.25) -> list[tuple[int, int]]:
    """(left index, right index) pairs: each left stride with the right stride that begins during
    it and overlaps it by at least ``min_overlap_fraction`` of its time (the largest overlap if
    several qualify); each right stride used once. Strides need ``t_start_s`` and ``t_end_s``."""
    pairs: list[tuple[int, int]] = []
    used: set[int] = set()
    for i, ls in enumerate(left):
        a, b = float(ls["t_start_s"]), float(ls["t_end_s"])
        best, best_overlap = None, min_overlap_fraction * (b - a)
        for j, rs in enumerate(right):
            c, d = float(rs["t_start_s"]), float(rs["t_end_s"])
            if j in used or not a <= c < b:
                continue
            overlap = min(b, d) - c
            if overlap >= best_overlap:
                best, best_overlap = j, overlap
        if best is not None:
            used.add(best)
            pairs.append((i, best))
    return pairs


def compare(left: float, right: float, p: SymmetryParams, metric: str) -> dict[str, Any]:
    """``{left, right, difference (right - left), si_pct, flagged}`` of one metric (an angle metric,
    named ``..._deg``, gets no SI under ``p.min_mean_deg``)."""
    si = symmetry_index_pct(left, right, p.min_mean_deg if metric.endswith("_deg") else 1e-9)
    return {"left": float(left), "right": float(right), "difference": float(right - left), "si_pct": si,
            "flagged": bool(si is not None and abs(si) > p.threshold_pct)}


def _summary(pairs: list[dict[str, Any]], p: SymmetryParams) -> dict[str, Any]:
    metrics = {}
    for m in METRICS:
        lv = [q["metrics"][m]["left"] for q in pairs]
        rv = [q["metrics"][m]["right"] for q in pairs]
        metrics[m] = compare(float(np.mean(lv)), float(np.mean(rv)), p, m)
    return {"n_pairs": len(pairs), "t_start_s": pairs[0]["t_start_s"], "t_end_s": pairs[-1]["t_end_s"],
            "right_phase_pct": float(np.mean([q["right_phase_pct"] for q in pairs])), "metrics": metrics,
            "flagged": [m for m in METRICS if metrics[m]["flagged"]]}


def _bouts(pairs: list[dict[str, Any]], p: SymmetryParams) -> list[list[dict[str, Any]]]:
    if not pairs:
        return []
    median_stride = float(np.median([q["metrics"]["stride_time_s"]["left"] for q in pairs]))
    bouts = [[pairs[0]]]
    for prev, q in zip(pairs[:-1], pairs[1:]):
        if q["t_start_s"] - prev["left_t_end_s"] > p.bout_gap_strides * median_stride:
            bouts.append([])
        bouts[-1].append(q)
    return bouts


def symmetry(left_strides: Sequence[dict[str, Any]], right_strides: Sequence[dict[str, Any]],
             params: SymmetryParams = SymmetryParams()) -> dict[str, Any]:
    """The symmetry of one recording from each leg's stride items (``kneetrack.strides.gait_strides``
    ``["items"]``: ``t_start_s``, ``t_end_s`` and the :data:`METRICS`). See the module doc.

    Returns ``{"definition", "formula", "params", "metrics", "pairs", "bouts", "overall"}``;
    ``overall`` is None when no stride could be paired."""
    for name, items in (("left", left_strides), ("right", right_strides)):
        for it in items:
            missing = [k for k in ("t_start_s", "t_end_s", *METRICS) if k not in it]
            if missing:
                raise InputError(f"a {name} stride lacks {', '.join(missing)}; give the items of "
                                 "kneetrack.strides.gait_strides.")
    pairs = []
    for i, j in pair_strides(left_strides, right_strides, params.min_overlap_fraction):
        ls, rs = left_strides[i], right_strides[j]
        pairs.append({
            "left_index": int(ls.get("index", i)), "right_index": int(rs.get("index", j)),
            "t_start_s": float(ls["t_start_s"]), "t_end_s": float(max(ls["t_end_s"], rs["t_end_s"])),
            "left_t_end_s": float(ls["t_end_s"]), "right_t_start_s": float(rs["t_start_s"]),
            "right_phase_pct": float(100.0 * (rs["t_start_s"] - ls["t_start_s"]) / (ls["t_end_s"] - ls["t_start_s"])),
            "metrics": {m: compare(float(ls[m]), float(rs[m]), params, m) for m in METRICS},
        })
    bouts = []
    for k, members in enumerate(_bouts(pairs, params)):
        for q in members:
            q["bout"] = k
        bouts.append({"index": k, **_summary(members, params)})
    overall = None
    if pairs:
        overall = _summary(pairs, params)
    n_l, n_r = len(left_strides), len(right_strides)
    return {
        "definition": DEFINITION, "formula": FORMULA, "params": asdict(params), "metrics": list(METRICS),
        "pairs": pairs, "bouts": bouts,
        "overall": overall,
        "strides": {"left": n_l, "right": n_r, "paired": len(pairs),
                    "unpaired_left": n_l - len(pairs), "unpaired_right": n_r - len(pairs)},
    }
