"""A recording whose logger stopped mid-line (the battery died, the card filled): the last row is
partial, so some of its values are missing (NaN). Everything before the cut is kept and the caller
is told, in words for the person who recorded it; non-finite values anywhere else are left alone
(the recording's own check refuses them with their position)."""

from __future__ import annotations

import numpy as np

CUT_NOTE = "file cut mid-line?"  # in a reader's cleaning note of a dropped partial last line
MAX_CUT_ROWS = 1  # a cut spoils one line: more bad rows at the end is not a cut, it is bad data


def cut_end_warning(t_cut_s: float) -> str:
    """The warning for a file cut at ``t_cut_s`` (s, the recording's own time)."""
    return (f"The file ends mid-line at {t_cut_s:.2f} s (the logger may have stopped); the last partial "
            "sample was dropped.")


def trailing_cut_rows(t_s: np.ndarray, channels: list[np.ndarray]) -> int:
    """How many rows at the end are partial (some value not finite) while every row before them is
    whole: 0 when there is no such cut, or when non-finite rows are elsewhere too (then nothing is dropped)."""
    bad = ~np.isfinite(np.asarray(t_s, dtype=np.float64))
    for arr in channels:
        a = np.asarray(arr, dtype=np.float64)
        bad = bad | ~np.isfinite(a).all(axis=1) if a.ndim == 2 else bad | ~np.isfinite(a)
    n_bad = int(bad.sum())
    if n_bad == 0 or n_bad > MAX_CUT_ROWS or n_bad >= len(bad) - 1 or not bad[-n_bad:].all():
        return 0
    return n_bad


def cut_time_s(t_s: np.ndarray, n_cut: int) -> float:
    """The time of the cut: the partial row's own time stamp when it has one, else one interval
    after the last whole row."""
    t = np.asarray(t_s, dtype=np.float64)
    first_cut = t[len(t) - n_cut]
    if np.isfinite(first_cut):
        return float(first_cut)
    whole = t[: len(t) - n_cut]
    return float(whole[-1] + np.median(np.diff(whole))) if len(whole) > 1 else float(whole[-1])


def cut_in_notes(notes: list[str]) -> bool:
    """Whether a reader's cleaning notes say it dropped a partial last line."""
    return any(CUT_NOTE in str(n) for n in notes)
