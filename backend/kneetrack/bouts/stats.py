"""A bout's own strides or repetitions, their statistics and its normalised cycle, and bouts of
one activity pooled (pure numpy, no I/O). The strides and repetitions are those of
``kneetrack.strides`` (gait_strides, repetitions), found on the bout's time range padded by
``PAD_S`` so that a cycle at the bout's edge is whole, then kept when its middle is inside."""

from __future__ import annotations

from typing import Any

import numpy as np

from kneetrack import strides
from kneetrack.bouts.signals import BoutSignals
from kneetrack.bouts.vocab import CYCLE_KIND, Activity
from kneetrack.jsonsafe import json_safe

PAD_S = 1.0


def bout_stats(sig: BoutSignals, index: int, activity: str, t_start_s: float, t_end_s: float, *,
               pace: str | None = None, source: str = "auto") -> dict[str, Any]:
    """The bout dict (the fields documented in docs/api.md, "Bouts") of one time range."""
    activity = Activity(activity).value
    kind = CYCLE_KIND[activity]
    if kind == "stride" and not sig.has_sensors:
        kind = None  # the angle alone has no gait events
    sl = sig.window(t_start_s, t_end_s)
    angle = sig.knee_flexion_deg[sl]
    finite = angle[np.isfinite(angle)]
    items, cycle, summary = _cycles(sig, kind, activity, t_start_s, t_end_s)
    out: dict[str, Any] = {
        "index": int(index), "activity": activity, "pace": pace if activity == Activity.RUNNING else None,
        "t_start_s": float(t_start_s), "t_end_s": float(t_end_s), "duration_s": float(t_end_s - t_start_s),
        "cycle_kind": kind if items else None, "n_cycles": len(items),
        "cadence_steps_per_min": None, "stride_time_s": None, "repetitions_per_min": None,
        "peak_stance_flexion_deg": None, "peak_swing_flexion_deg": None,
        "range_of_motion_deg": float(np.ptp(finite)) if len(finite) else None,
        "peak_flexion_deg": float(finite.max()) if len(finite) else None,
        "mean_flexion_deg": float(finite.mean()) if len(finite) else None,
        "source": source, "summary": summary, "items": items, "cycle": cycle,
    }
    if items and kind == "stride":
        out.update(cadence_steps_per_min=summary["cadence_steps_per_min"], stride_time_s=summary["stride_time_s_mean"],
                   peak_stance_flexion_deg=summary["peak_stance_flexion_deg_mean"],
                   peak_swing_flexion_deg=summary["peak_swing_flexion_deg_mean"],
                   range_of_motion_deg=summary["range_of_motion_deg_mean"],
                   peak_flexion_deg=float(np.mean([it["peak_flexion_deg"] for it in items])))
    elif items:
        out.update(peak_flexion_deg=summary["peak_flexion_deg_mean"],
                   range_of_motion_deg=float(np.mean([it["range_of_motion_deg"] for it in items])))
        if len(items) > 1:
            span = items[-1]["t_peak_s"] - items[0]["t_peak_s"]
            out["repetitions_per_min"] = 60.0 * (len(items) - 1) / span if span > 0 else None
    return json_safe(out)


def _cycles(sig: BoutSignals, kind: str | None, activity: str, t0: float, t1: float
            ) -> tuple[list[dict[str, Any]], dict[str, Any] | None, dict[str, Any] | None]:
    if kind is None:
        return [], None, None
    sl = sig.window(t0 - PAD_S, t1 + PAD_S)
    t, angle = sig.t_s[sl], sig.knee_flexion_deg[sl]
    if len(t) < 10:
        return [], None, None
    if kind == "stride":
        rate = sig.shank_rate_rad_s[sl]
        acc = sig.shank_acc_norm_m_s2[sl] if sig.shank_acc_norm_m_s2 is not None else None
        zeros = np.zeros(len(t))
        res = strides.gait_strides(t, angle, np.column_stack([rate, zeros, zeros]), shank_axis=np.array([1.0, 0, 0]),
                                   shank_acc_m_s2=None if acc is None else np.column_stack([acc, zeros, zeros]))
    else:
        params = strides.JUMP_PARAMS if activity == Activity.JUMPS else strides.RepetitionParams()
        res = strides.repetitions(t, angle, params)
    items = [it for it in res["items"] if t0 <= _middle(it) <= t1]
    curves = []
    for k, it in enumerate(items):
        i0, i1 = np.searchsorted(t, [it["t_start_s"], it["t_end_s"]])
        i1 = min(int(i1), len(t) - 1)
        curve = strides._resample_cycle(t, angle, int(i0), i1)
        curves.append(curve)
        it["index"] = k
        if kind == "stride":
            it["peak_flexion_deg"] = float(np.nanmax(curve))
    if not items:
        return [], None, None
    if kind == "stride":
        summary = strides._gait_summary(items)
    else:
        m, sd = strides._mean_sd([it["peak_flexion_deg"] for it in items])
        summary = {"count": len(items), "peak_flexion_deg_mean": m, "peak_flexion_deg_sd": sd}
    return items, strides._cycle(curves), summary


def _middle(item: dict[str, Any]) -> float:
    return item.get("t_peak_s", 0.5 * (item["t_start_s"] + item["t_end_s"]))


def pool(bouts: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Bouts of one activity together: activity -> {activity, n_bouts, duration_s, cycle_kind,
    n_cycles, summary (as a bout's), cycle (mean and SD over every cycle of those bouts)}."""
    out: dict[str, dict[str, Any]] = {}
    for activity in dict.fromkeys(b["activity"] for b in bouts):
        group = [b for b in bouts if b["activity"] == activity]
        items = [it for b in group for it in b.get("items") or []]
        curves = [c for b in group if b.get("cycle") for c in b["cycle"]["curves_deg"]]
        kind = next((b["cycle_kind"] for b in group if b.get("cycle_kind")), None)
        summary = None
        if items and kind == "stride":
            summary = strides._gait_summary(items)
        elif items:
            m, sd = strides._mean_sd([it["peak_flexion_deg"] for it in items])
            summary = {"count": len(items), "peak_flexion_deg_mean": m, "peak_flexion_deg_sd": sd}
        out[activity] = json_safe({
            "activity": activity, "n_bouts": len(group), "duration_s": float(sum(b["duration_s"] for b in group)),
            "cycle_kind": kind, "n_cycles": len(items), "summary": summary,
            "cycle": strides._cycle([np.asarray(c) for c in curves]) if curves else None,
        })
    return out


def without_series(bout: dict[str, Any]) -> dict[str, Any]:
    """The bout without its items and cycle (for lists)."""
    return {k: v for k, v in bout.items() if k not in ("items", "cycle")}


def as_strides(bouts: list[dict[str, Any]]) -> dict[str, Any]:
    """A recording's strides result (``strides.analyse``'s shape) from its bouts, for a recording
    whose label says nothing of one motion (a live session, a file named anyhow): every bout's
    cycles, each item with its ``bout_index`` and ``activity``; ``kind`` "gait" or "repetitions"
    when all cycles are of one kind, else "bouts"; the cycle and summary of the activity with the
    most cycles (never one cycle mixed from several activities)."""
    items = [{**it, "bout_index": b["index"], "activity": b["activity"]} for b in bouts for it in b.get("items") or []]
    for k, it in enumerate(items):
        it["index"] = k
    kinds = {b["cycle_kind"] for b in bouts if b.get("cycle_kind")}
    kind = {"stride": "gait", "repetition": "repetitions"}.get(next(iter(kinds)), "bouts") if len(kinds) == 1 else (
        "bouts" if kinds else "none")
    pooled = [p for p in pool(bouts).values() if p["n_cycles"]]
    main = max(pooled, key=lambda p: p["n_cycles"], default=None)
    return json_safe({"kind": kind, "items": items, "cycle": main["cycle"] if main else None,
                      "summary": main["summary"] if main else None, "activity": main["activity"] if main else None,
                      "from_bouts": True})
