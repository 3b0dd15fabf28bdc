"""Bouts of activity in a recording, found by themselves (pure numpy, no I/O).

A treadmill session goes standing -> walking -> jogging -> running -> squats -> jumps, with
pauses: :func:`find_bouts` splits any recording into bouts (``detect``), each with its own strides
or repetitions, their statistics and its normalised cycle (``stats``); a coach's corrections
(relabel, split, merge, trim; ``edit``) are applied to the detected spans and the statistics
follow. Activities: ``vocab.Activity`` (jogging is the pace of a running bout, see ``vocab``).
"""

from __future__ import annotations

from typing import Any

from kneetrack.bouts.detect import DetectParams, Span, detect
from kneetrack.bouts.signals import BoutSignals, from_recording
from kneetrack.bouts.stats import bout_stats, pool, without_series
from kneetrack.bouts.vocab import Activity, Pace, Source


def analyse_spans(sig: BoutSignals, spans: list[Span]) -> list[dict[str, Any]]:
    """Each span's bout dict (statistics, strides or repetitions, cycle), indexed in time order."""
    return [bout_stats(sig, k, s.activity, s.t_start_s, s.t_end_s, pace=s.pace, source=s.source)
            for k, s in enumerate(spans)]


def find_bouts(sig: BoutSignals, params: DetectParams | None = None) -> list[dict[str, Any]]:
    """Detect the bouts of a recording and analyse each."""
    return analyse_spans(sig, detect(sig, params))


__all__ = ["Activity", "BoutSignals", "DetectParams", "Pace", "Source", "Span", "analyse_spans", "bout_stats",
           "detect", "find_bouts", "from_recording", "pool", "without_series"]
