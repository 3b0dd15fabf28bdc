"""Left-right symmetry of squats and jumps from the repetitions of both legs (pure Python/numpy, no I/O).

In a bilateral squat or jump both knees flex together, so repetitions are paired by their time
overlap, not by their index: the pairs are taken greedily by the largest overlap (the time both
repetitions share, as a fraction of the longer one), each repetition in one pair at most, and a
pair needs an overlap of at least ``min_overlap_fraction`` (:class:`kneetrack.symmetry.SymmetryParams`).
A repetition whose partner was not detected stays unpaired (counted, never compared), so one
missed repetition never shifts the pairs after it.

Per pair, per bout and per activity: peak flexion (the depth of a squat; of a jump, the deepest of
the countermovement and the landing, as :func:`kneetrack.strides.repetitions` gives it), range of
motion and repetition duration (of jumps also the peak landing flexion, :func:`landing_flexion_deg`,
when both legs' repetitions have it), left and right, their difference (right - left) and the symmetry
index of Robinson et al. (1987) with the same flagging as the gait symmetry (:mod:`kneetrack.symmetry`):
``SI = 100 (right - left) / (0.5 (right + left))``, flagged where |SI| > ``threshold_pct``. A bout's
and an activity's values are the means of their pairs' left and right values, and their SI is that
of the means. The repetitions of one bout share the left repetition's ``bout_index`` (and its
``activity``) when the items carry them; otherwise a break of more than ``bout_gap_strides``
median repetition durations between pairs starts a new bout.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

import numpy as np

from kneetrack.errors import InputError
from kneetrack.symmetry import DEFINITION, FORMULA, SymmetryParams, compare

METRICS = ("peak_flexion_deg", "range_of_motion_deg", "duration_s")
LANDING = "peak_landing_flexion_deg"  # jumps: compared when both repetitions of a pair have it
LANDING_FRACTION = 0.15  # of the repetition's range: above it the knee is bent (countermovement, landing)
LANDING_SEARCH_S = 1.2  # a landing shallower than the repetition threshold is searched this long after it
_NEEDED = ("t_start_s", "t_end_s", "peak_flexion_deg", "range_of_motion_deg")


def _overlap_fraction(a: dict[str, Any], b: dict[str, Any]) -> float:
    a0, a1, b0, b1 = float(a["t_start_s"]), float(a["t_end_s"]), float(b["t_start_s"]), float(b["t_end_s"])
    longer = max(a1 - a0, b1 - b0)
    if not longer > 0:
        return 0.0
    return max(0.0, min(a1, b1) - max(a0, b0)) / longer


def pair_repetitions(left: Sequence[dict[str, Any]], right: Sequence[dict[str, Any]],
                     min_overlap_fraction: float = 0.25) -> list[tuple[int, int, float]]:
    """(left index, right index, overlap fraction) in the left's time order: the largest overlaps
    first, each repetition used once, overlaps under ``min_overlap_fraction`` of the longer
    repetition left out. Repetitions need ``t_start_s`` and ``t_end_s``."""
    candidates = []
    for i, a in enumerate(left):
        for j, b in enumerate(right):
            f = _overlap_fraction(a, b)
            if f >= min_overlap_fraction and f > 0:
                candidates.append((f, i, j))
    candidates.sort(key=lambda c: (-c[0], c[1], c[2]))
    used_l: set[int] = set()
    used_r: set[int] = set()
    pairs = []
    for f, i, j in candidates:
        if i in used_l or j in used_r:
            continue
        used_l.add(i)
        used_r.add(j)
        pairs.append((i, j, f))
    return sorted(pairs)


def landing_flexion_deg(t_s: np.ndarray, angle_deg: np.ndarray, t0_s: float, t1_s: float) -> float | None:
    """The peak flexion of a jump's landing: the jump repetition ``[t0_s, t1_s]`` bends the knee twice
    (countermovement, then landing) with the flight (knee extended) between; the landing is the last
    stretch above ``LANDING_FRACTION`` of the repetition's range. None when it bends only once."""
    t, a = np.asarray(t_s, float), np.asarray(angle_deg, float)
    m = (t >= t0_s) & (t <= t1_s) & np.isfinite(a)
    seg = a[m]
    if len(seg) < 5:
        return None
    above = seg > seg.min() + LANDING_FRACTION * (seg.max() - seg.min())
    starts = np.flatnonzero(np.diff(above.astype(np.int8)) == 1) + 1
    if above[0]:
        starts = np.r_[0, starts]
    if len(starts) < 2:
        return None
    return float(seg[starts[-1]:].max())


def with_landing(items: Sequence[dict[str, Any]], t_s: np.ndarray, angle_deg: np.ndarray) -> list[dict[str, Any]]:
    """Jump repetitions with their ``peak_landing_flexion_deg`` (:func:`landing_flexion_deg` from the
    repetition's start to ``LANDING_SEARCH_S`` after its end, never into the next repetition: a landing
    shallower than the repetition threshold is not inside the repetition; None where not found); new
    dicts, the caller's untouched."""
    out = []
    for k, it in enumerate(items):
        t1 = float(it["t_end_s"]) + LANDING_SEARCH_S
        if k + 1 < len(items):
            t1 = min(t1, float(items[k + 1]["t_start_s"]))
        out.append({**it, LANDING: landing_flexion_deg(t_s, angle_deg, float(it["t_start_s"]), t1)})
    return out


def _values(item: dict[str, Any]) -> dict[str, float]:
    out = {"peak_flexion_deg": float(item["peak_flexion_deg"]),
           "range_of_motion_deg": float(item["range_of_motion_deg"]),
           "duration_s": float(item["t_end_s"]) - float(item["t_start_s"])}
    if item.get(LANDING) is not None:
        out[LANDING] = float(item[LANDING])
    return out


def _summary(pairs: list[dict[str, Any]], p: SymmetryParams) -> dict[str, Any]:
    names = [m for m in (*METRICS, LANDING) if all(m in q["metrics"] for q in pairs)]
    metrics = {m: compare(float(np.mean([q["metrics"][m]["left"] for q in pairs])),
                          float(np.mean([q["metrics"][m]["right"] for q in pairs])), p, m) for m in names}
    return {"n_pairs": len(pairs), "t_start_s": pairs[0]["t_start_s"], "t_end_s": max(q["t_end_s"] for q in pairs),
            "metrics": metrics, "flagged": [m for m in names if metrics[m]["flagged"]]}


def _group(pairs: list[dict[str, Any]], p: SymmetryParams) -> list[list[dict[str, Any]]]:
    if not pairs:
        return []
    if all(q.get("bout_index") is not None for q in pairs):
        groups: dict[int, list[dict[str, Any]]] = {}
        for q in pairs:
            groups.setdefault(int(q["bout_index"]), []).append(q)
        return [groups[k] for k in sorted(groups)]
    median_s = float(np.median([q["metrics"]["duration_s"]["left"] for q in pairs]))
    out = [[pairs[0]]]
    for prev, q in zip(pairs[:-1], pairs[1:]):
        if q["t_start_s"] - prev["t_end_s"] > p.bout_gap_strides * median_s:
            out.append([])
        out[-1].append(q)
    return out


def repetition_symmetry(left_reps: Sequence[dict[str, Any]], right_reps: Sequence[dict[str, Any]],
                        params: SymmetryParams | None = None) -> dict[str, Any]:
    """The symmetry of the repetitions of both legs (items of :func:`kneetrack.strides.repetitions`, or
    of bouts with ``bout_index`` and ``activity``). See the module doc.

    Returns ``{"definition", "formula", "params", "metrics", "pairs", "bouts", "activities",
    "repetitions"}``; ``activities`` maps each activity (``"repetitions"`` for items without one) to
    the summary of its pairs."""
    params = params or SymmetryParams()
    for name, items in (("left", left_reps), ("right", right_reps)):
        for it in items:
            missing = [k for k in _NEEDED if k not in it]
            if missing:
                raise InputError(f"a {name} repetition lacks {', '.join(missing)}; give the items of "
                                 "kneetrack.strides.repetitions.")
    pairs = []
    for i, j, f in pair_repetitions(left_reps, right_reps, params.min_overlap_fraction):
        lr, rr = left_reps[i], right_reps[j]
        lv, rv = _values(lr), _values(rr)
        metrics = {m: compare(lv[m], rv[m], params, m) for m in (*METRICS, LANDING) if m in lv and m in rv}
        pairs.append({
            "left_index": int(lr.get("index", i)), "right_index": int(rr.get("index", j)),
            "t_start_s": float(min(lr["t_start_s"], rr["t_start_s"])),
            "t_end_s": float(max(lr["t_end_s"], rr["t_end_s"])), "overlap_fraction": float(f),
            "activity": str(lr.get("activity") or "repetitions"), "bout_index": lr.get("bout_index"),
            "metrics": metrics, "flagged": [m for m in metrics if metrics[m]["flagged"]],
        })
    bouts = []
    for k, members in enumerate(_group(pairs, params)):
        for q in members:
            q["bout"] = k
        bouts.append({"index": k, "activity": members[0]["activity"], "bout_index": members[0]["bout_index"],
                      **_summary(members, params)})
    activities = {}
    for activity in dict.fromkeys(q["activity"] for q in pairs):
        activities[activity] = _summary([q for q in pairs if q["activity"] == activity], params)
    n_l, n_r = len(left_reps), len(right_reps)
    return {"definition": DEFINITION, "formula": FORMULA, "params": asdict(params), "metrics": list(METRICS),
            "pairs": pairs, "bouts": bouts, "activities": activities,
            "repetitions": {"left": n_l, "right": n_r, "paired": len(pairs),
                            "unpaired_left": n_l - len(pairs), "unpaired_right": n_r - len(pairs)}}


def bout_repetitions(bouts: Sequence[dict[str, Any]], t_s: np.ndarray | None = None,
                     angle_deg: np.ndarray | None = None) -> list[dict[str, Any]]:
    """The repetitions of a leg's squat and jump bouts (``kneetrack.bouts`` dicts that kept their
    ``items``), each with its ``bout_index`` and ``activity``, in time order; with the leg's angle,
    the jumps' repetitions with their landing flexion (:func:`with_landing`)."""
    out = []
    for b in bouts:
        if b.get("cycle_kind") != "repetition":
            continue
        items = b.get("items") or []
        if b.get("activity") == "jumps" and t_s is not None and angle_deg is not None:
            items = with_landing(items, t_s, angle_deg)
        for it in items:
            out.append({**it, "bout_index": int(b["index"]), "activity": b["activity"]})
    return sorted(out, key=lambda it: float(it["t_start_s"]))
