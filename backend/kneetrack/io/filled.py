"""Samples of a synchronised pair that no sensor measured: where a sensor lost packets (a gap
shorter than ``max_gap_s``), the pair's value is interpolated between the samples around the gap.
This says how many there are and where, so the coach is told and the plot can shade them.

A sample of the common grid is *filled in* for a sensor when that sensor's nearest real sample is
more than half of its own sample interval away (a grid that resamples a sensor at another rate is
never farther than that from a real sample where none is missing)."""

from __future__ import annotations

import numpy as np

MERGE_SAMPLES = 2  # filled stretches separated by at most this many measured samples are one stretch
MAX_INTERVALS = 200


def filled_mask(grid_s: np.ndarray, t_s: np.ndarray, rate_hz: float) -> np.ndarray:
    """(N,) bool: the grid times (s) whose nearest sample of the sensor (times ``t_s``, rate ``rate_hz``)
    is more than half a sample interval away."""
    t = np.asarray(t_s, dtype=np.float64)
    g = np.asarray(grid_s, dtype=np.float64)
    j = np.clip(np.searchsorted(t, g), 1, len(t) - 1)
    nearest_s = np.minimum(np.abs(g - t[j - 1]), np.abs(t[j] - g))
    return nearest_s > 0.5 / rate_hz + 1e-9


def filled_intervals_s(mask: np.ndarray, t_rel_s: np.ndarray, rate_hz: float) -> list[list[float]]:
    """The stretches of ``mask`` as ``[[t0, t1], ...]`` on the recording's time ``t_rel_s`` (s): each run
    of filled samples widened by half an interval on each side, runs closer than ``MERGE_SAMPLES``
    measured samples merged."""
    idx = np.flatnonzero(mask)
    if not len(idx):
        return []
    breaks = np.flatnonzero(np.diff(idx) > MERGE_SAMPLES + 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]])
    half = 0.5 / rate_hz
    t_end = float(t_rel_s[-1])
    return [[round(max(0.0, float(t_rel_s[a]) - half), 6), round(min(t_end, float(t_rel_s[b]) + half), 6)]
            for a, b in zip(starts, ends)]


def filled_report(grid_s: np.ndarray, lo_s: float, rate_hz: float,
                  sensors: dict[str, tuple[np.ndarray, float]]) -> dict:
    """What was filled in: ``{"n_filled", "n_samples", "per_segment": {seg: n}, "n_stretches", "intervals_s"}``
    (the first ``MAX_INTERVALS`` stretches) for the grid (device time ``grid_s``, starting at ``lo_s``, at
    ``rate_hz``) of ``sensors`` ({seg: (t_s, rate_hz)})."""
    masks = {seg: filled_mask(grid_s, t, r) for seg, (t, r) in sensors.items()}
    union = np.logical_or.reduce(list(masks.values()))
    spans = filled_intervals_s(union, np.asarray(grid_s) - lo_s, rate_hz)
    return {"n_filled": int(union.sum()), "n_samples": int(len(grid_s)),
            "per_segment": {seg: int(m.sum()) for seg, m in masks.items()},
            "n_stretches": len(spans), "intervals_s": spans[:MAX_INTERVALS]}


def filled_warning(report: dict) -> str | None:
    """The warning of a pair with filled-in samples (how many, of which sensor, where), or None."""
    n, total, spans = report["n_filled"], report["n_samples"], report["intervals_s"]
    n_spans = report.get("n_stretches", len(spans))
    if not n:
        return None
    where = " and ".join(f"{seg} {k}" for seg, k in report["per_segment"].items() if k)
    at = ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in spans[:3]) + (f" and {n_spans - 3} more" if n_spans > 3 else "")
    return (f"{n} of {total} samples ({100 * n / total:.0f} %) were not measured (lost packets: {where}) and were "
            f"filled in from the samples around them, at {at}.")
