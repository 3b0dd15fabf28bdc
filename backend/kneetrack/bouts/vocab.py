"""The words of bouts: activities, paces, where a bout came from.

Jogging is not an activity of its own: it is the ``pace`` of a ``running`` bout (:func:`pace_of`).
The treadmill's speed is not known, so jogging and running differ only by cadence and flexion,
continuously; the Progress page and the pooled statistics treat every running bout as running
(``jogging`` selects the jogging ones), and the pace says which end of it a bout was.
"""

from __future__ import annotations

from kneetrack.vocab import _Words


class Activity(_Words):
    STANDING = "standing"
    WALKING = "walking"
    RUNNING = "running"
    SQUATS = "squats"
    JUMPS = "jumps"
    OTHER = "other"


class Pace(_Words):
    JOGGING = "jogging"
    RUNNING = "running"


class Source(_Words):
    AUTO = "auto"
    COACH = "coach"


# the cycles a bout of each activity is made of ("stride" | "repetition" | None)
CYCLE_KIND = {"standing": None, "walking": "stride", "running": "stride", "squats": "repetition",
              "jumps": "repetition", "other": None}

# where jogging ends: running takes a higher cadence and swings the knee further
PACE_CADENCE_STEPS_PER_MIN = 160.0
PACE_SWING_FLEXION_DEG = 95.0
PACE_SCALE = 8.0  # steps/min and deg that weigh the same


def pace_of(cadence_steps_per_min: float, peak_swing_flexion_deg: float | None) -> str:
    """"running" when (cadence - 160 steps/min) / 8 + (peak swing flexion - 95 deg) / 8 > 0, else
    "jogging" (without the swing flexion: the cadence alone, at 160 steps/min)."""
    score = (cadence_steps_per_min - PACE_CADENCE_STEPS_PER_MIN) / PACE_SCALE
    if peak_swing_flexion_deg is not None:
        score += (peak_swing_flexion_deg - PACE_SWING_FLEXION_DEG) / PACE_SCALE
    return (Pace.RUNNING if score > 0 else Pace.JOGGING).value
