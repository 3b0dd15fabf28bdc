"""A coach's treadmill session as one continuous recording, with its true bouts.

still standing, the AA rotation, then walking, jogging, running, squats and jumps, each after a
standing pause of its own length (a coach talks, the treadmill changes speed). The truth is the
list of bouts in the vocabulary of :mod:`kneetrack.bouts` (``standing``, ``walking``,
``running`` with its pace ``jogging`` or ``running``, ``squats``, ``jumps``, ``other`` for the AA
rotation), each with where the motion really starts and ends (``session._active_segments``).
Pure numpy, no I/O.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from kneetrack.simulate.athlete import Athlete, random_athlete
from kneetrack.simulate.session import SimulatedTrial, _active_segments, _check_args, _check_seed, _render

# (motion, duration_s) of the default session, and the standing pause before each motion
TREADMILL_PARTS: tuple[tuple[str, float], ...] = (
    ("walking", 20.0), ("jogging", 16.0), ("running", 16.0), ("squats", 18.0), ("jumps", 18.0))
TREADMILL_PAUSES_S: tuple[float, ...] = (3.0, 2.5, 4.0, 5.0, 3.5)

# the simulator's motion -> (activity, pace) of a bout
ACTIVITY_OF = {"still": ("standing", None), "standing": ("standing", None), "aa": ("other", None),
               "walking": ("walking", None), "jogging": ("running", "jogging"), "running": ("running", "running"),
               "squats": ("squats", None), "jumps": ("jumps", None)}


@dataclass(frozen=True)
class TrueBout:
    activity: str
    pace: str | None
    t_start_s: float
    t_end_s: float
    motion: str  # the simulator's part ("still", "aa", "walking", "jogging", ...)


def simulate_treadmill_session(athlete: Athlete | None = None, seed: int = 0, sampling_rate_hz: float = 100.0,
                               parts: Sequence[tuple[str, float]] = TREADMILL_PARTS,
                               pauses_s: Sequence[float] = TREADMILL_PAUSES_S, still_s: float = 10.0,
                               aa_s: float = 22.0) -> tuple[SimulatedTrial, list[TrueBout]]:
    """The session as one recording and its true bouts (time order, covering the recording). The AA
    part lasts 22 s so that a live session's 20 s AA phase fits inside it when the file is streamed."""
    seed = _check_seed(seed)
    if athlete is None:
        athlete = random_athlete(seed)
    if len(pauses_s) != len(parts):
        raise ValueError(f"give one pause per part: {len(parts)} parts, {len(pauses_s)} pauses.")
    for _, dur in parts:
        _check_args(dur, sampling_rate_hz)
    plan: list[tuple[str, str, float]] = [("still", "still", float(still_s)), ("settle", "standing", 2.0),
                                          ("aa", "aa", float(aa_s))]
    for (motion, dur), pause in zip(parts, pauses_s):
        if pause > 0:
            plan.append(("transition", "standing", float(pause)))
        plan.append((motion, motion, float(dur)))
    trial = _render(plan, athlete, seed, sampling_rate_hz, 0.0)
    trial = replace(trial, segments=_active_segments(trial))
    return trial, true_bouts(trial.segments)


def true_bouts(segments: Sequence[tuple[str, float, float]]) -> list[TrueBout]:
    """Segments (label, t0, t1) as bouts; neighbouring standing segments become one."""
    out: list[TrueBout] = []
    for label, t0, t1 in segments:
        activity, pace = ACTIVITY_OF[label]
        if out and activity == "standing" and out[-1].activity == "standing":
            out[-1] = replace(out[-1], t_end_s=float(t1))
            continue
        out.append(TrueBout(activity, pace, float(t0), float(t1), label))
    return out
