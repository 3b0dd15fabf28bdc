"""A coach's corrections of the bouts found by themselves (pure, no I/O).

Corrections are a value of their own, kept beside the result and never in the raw file:
``{"trim": {"t_start_s", "t_end_s"} | None, "edits": [edit, ...]}``, the edits applied in order to
the detected spans. Each edit names its bout by a time inside it (not by its number), so it still
means the same bout after a reprocessing that found slightly different boundaries:

* ``{"op": "relabel", "t_s", "activity", "pace"?}``: the bout at t_s is that activity;
* ``{"op": "split", "t_s"}``: the bout at t_s becomes two, at t_s;
* ``{"op": "merge", "t_s"}``: the bout at t_s and the next one become one (the first's label).

The trim keeps [t_start_s, t_end_s] of the recording (bouts outside go, bouts across are cut).
An edit that no longer fits (its bout was trimmed away) is skipped and reported.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from kneetrack.bouts.detect import Span
from kneetrack.bouts.vocab import Activity, Pace, Source
from kneetrack.errors import InputError

OPS = ("relabel", "split", "merge")
MIN_PART_S = 0.5  # a split leaves at least this much on each side


def empty() -> dict[str, Any]:
    return {"trim": None, "edits": []}


def check_edit(edit: dict[str, Any]) -> dict[str, Any]:
    """The edit as stored (known op, a number for t_s, a known activity); InputError otherwise."""
    op = edit.get("op")
    if op not in OPS:
        raise InputError(f"unknown correction {op!r}; use one of {', '.join(OPS)}.")
    try:
        t_s = float(edit["t_s"])
    except (KeyError, TypeError, ValueError):
        raise InputError("a correction needs the time (t_s, in seconds) of the bout it changes.") from None
    out: dict[str, Any] = {"op": op, "t_s": t_s}
    if op == "relabel":
        activity = edit.get("activity")
        if activity not in Activity.values():
            raise InputError(f"unknown activity {activity!r}; use one of {', '.join(Activity.values())}.")
        pace = edit.get("pace")
        if activity == Activity.RUNNING:
            pace = pace or Pace.RUNNING.value
            if pace not in Pace.values():
                raise InputError(f"unknown pace {pace!r}; use one of {', '.join(Pace.values())}.")
        else:
            pace = None
        out.update(activity=activity, pace=pace)
    return out


def check_trim(t_start_s: float | None, t_end_s: float | None, t_first_s: float, t_last_s: float) -> dict | None:
    """The trim window as stored (None: the whole recording). Times beyond the recording's ends are
    its ends (a rounded "to 77.0 s" of a recording ending at 76.99 s means to its end)."""
    a = t_first_s if t_start_s is None else min(max(float(t_start_s), t_first_s), t_last_s)
    b = t_last_s if t_end_s is None else min(max(float(t_end_s), t_first_s), t_last_s)
    if b - a < 1.0:
        raise InputError(f"the trimmed recording must keep at least 1 s between {t_first_s:.1f} s and {t_last_s:.1f} s "
                         f"(asked: {a:.1f} s to {b:.1f} s).")
    return None if (a, b) == (t_first_s, t_last_s) else {"t_start_s": a, "t_end_s": b}


def _at(spans: list[Span], t_s: float) -> int | None:
    for k, s in enumerate(spans):
        if s.t_start_s <= t_s < s.t_end_s or (k == len(spans) - 1 and t_s == s.t_end_s):
            return k
    return None


def apply_edit(spans: list[Span], edit: dict[str, Any]) -> list[Span]:
    """``spans`` with one edit applied (InputError when it does not fit them)."""
    k = _at(spans, edit["t_s"])
    if k is None:
        raise InputError(f"there is no bout at {edit['t_s']:.1f} s (it was trimmed away).")
    s, out = spans[k], list(spans)
    coach = Source.COACH.value
    if edit["op"] == "relabel":
        out[k] = replace(s, activity=edit["activity"], pace=edit.get("pace"), source=coach)
    elif edit["op"] == "split":
        t = edit["t_s"]
        if t - s.t_start_s < MIN_PART_S or s.t_end_s - t < MIN_PART_S:
            raise InputError(f"a split must leave at least {MIN_PART_S:g} s of the bout on each side; "
                             f"choose a time between {s.t_start_s + MIN_PART_S:.1f} s and {s.t_end_s - MIN_PART_S:.1f} s.")
        out[k:k + 1] = [replace(s, t_end_s=t, source=coach), replace(s, t_start_s=t, source=coach)]
    else:
        if k + 1 >= len(spans):
            raise InputError("the last bout has no next bout to merge with.")
        out[k:k + 2] = [replace(s, t_end_s=spans[k + 1].t_end_s, source=coach)]
    return out


def trim(spans: list[Span], window: dict | None) -> list[Span]:
    if not window:
        return list(spans)
    a, b = window["t_start_s"], window["t_end_s"]
    out = []
    for s in spans:
        if s.t_end_s <= a or s.t_start_s >= b:
            continue
        out.append(replace(s, t_start_s=max(s.t_start_s, a), t_end_s=min(s.t_end_s, b)))
    return out


def apply_corrections(spans: list[Span], corrections: dict[str, Any] | None) -> tuple[list[Span], list[str]]:
    """The detected ``spans`` with the trim and every edit applied; and what could not be applied."""
    corrections = corrections or empty()
    out = trim(spans, corrections.get("trim"))
    skipped = []
    for edit in corrections.get("edits") or []:
        try:
            out = apply_edit(out, edit)
        except InputError as exc:
            skipped.append(f"a correction ({edit.get('op')} at {edit.get('t_s', 0):.1f} s) no longer applies: {exc}")
    return out, skipped
