"""Peaks and runs of a 1-D signal (pure numpy, no I/O): a zero-phase moving average, local maxima,
the highest peaks at a minimum distance, and hysteresis spans (runs above a threshold that reach a
higher one) with close spans merged. Used by :mod:`kneetrack.strides` and :mod:`kneetrack.symmetry`."""

from __future__ import annotations

import numpy as np


def moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` samples (zero phase; edges use the shorter window)."""
    x = np.asarray(x, dtype=float)
    if n <= 1 or len(x) < 2:
        return x.copy()
    n = min(int(n), len(x))
    kernel = np.ones(n)
    num = np.convolve(x, kernel, mode="same")
    den = np.convolve(np.ones_like(x), kernel, mode="same")
    return num / den


def local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of local maxima (a plateau counts once, at its first sample)."""
    x = np.asarray(x, dtype=float)
    if len(x) < 3:
        return np.zeros(0, dtype=int)
    sign = np.sign(np.diff(x))
    # the sign of the next non-zero step at or after each position (plateaus take what follows)
    nz = np.flatnonzero(sign)
    if len(nz) == 0:
        return np.zeros(0, dtype=int)
    pos = np.searchsorted(nz, np.arange(len(sign)))
    next_sign = np.where(pos < len(nz), sign[nz[np.minimum(pos, len(nz) - 1)]], 0.0)
    i = np.arange(1, len(x) - 1)
    return i[(sign[i - 1] > 0) & (next_sign[i] < 0)]


def peaks_with_distance(x: np.ndarray, height: float, distance: int) -> np.ndarray:
    """Local maxima >= ``height``, greedily keeping the highest within ``distance`` samples."""
    cand = local_maxima(x)
    cand = cand[x[cand] >= height]
    if len(cand) == 0:
        return cand
    order = cand[np.argsort(-x[cand], kind="stable")]
    taken = np.zeros(len(x), dtype=bool)
    keep = []
    for i in order:
        lo, hi = max(0, i - distance + 1), min(len(x), i + distance)
        if not taken[lo:hi].any():
            keep.append(i)
            taken[i] = True
    return np.sort(np.asarray(keep, dtype=int))


def hysteresis_spans(x: np.ndarray, enter: float, leave: float) -> list[tuple[int, int]]:
    """(start, end) index pairs: from the last upward crossing of ``leave`` before the
    signal exceeds ``enter``, to where it falls below ``leave`` again.

    With ``enter >= leave`` (the parameters' normal case) each such span is a run of samples at or
    above ``leave`` that holds one at or above ``enter``: found with array operations (the sample
    loop below cost ~2 ms of every live stride window, a third of its segmentation)."""
    n = len(x)
    if n == 0 or not enter >= leave:
        return hysteresis_spans_loop(x, enter, leave)
    above = np.concatenate(([False], x >= leave, [False]))
    edges = np.flatnonzero(above[1:] != above[:-1])  # run k: samples edges[2k] .. edges[2k+1] - 1
    starts, stops = edges[0::2], edges[1::2]
    hits = np.concatenate(([0], np.cumsum(x >= enter)))
    keep = (hits[stops] > hits[starts]) & (starts > 0) & (stops < n)  # cut by the recording's edge: skipped
    return [(int(a), int(b)) for a, b in zip(starts[keep], stops[keep])]


def hysteresis_spans_loop(x: np.ndarray, enter: float, leave: float) -> list[tuple[int, int]]:
    """``hysteresis_spans`` sample by sample (any thresholds)."""
    spans = []
    above_leave = x >= leave
    i, n = 0, len(x)
    while i < n:
        if x[i] >= enter:
            start = i
            while start > 0 and above_leave[start - 1]:
                start -= 1
            end = i
            while end < n - 1 and above_leave[end + 1]:
                end += 1
            if start > 0 and end < n - 1:  # a repetition cut by the recording's edge is skipped
                spans.append((start, end + 1 if end + 1 < n else end))
            i = end + 1
        else:
            i += 1
    return spans


def merge_close(spans: list[tuple[int, int]], t: np.ndarray, gap_s: float) -> list[tuple[int, int]]:
    if gap_s <= 0 or not spans:
        return spans
    out = [spans[0]]
    for s, e in spans[1:]:
        if t[s] - t[out[-1][1]] <= gap_s:
            out[-1] = (out[-1][0], e)
        else:
            out.append((s, e))
    return out
