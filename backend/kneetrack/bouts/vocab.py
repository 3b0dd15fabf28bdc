"""The words of bouts: activities, paces, where a bout came from.

Jogging is not an activity of its own: it is the ``pace`` of a ``running`` bout ("jogging" below
``JOG_MAX_CADENCE_STEPS_PER_MIN``, else "running"). The treadmill's speed is not known, so jogging
and running differ only by cadence and flexion, continuously; the Progress page and the pooled
statistics treat every running bout as running, and the pace says which end of it a bout was.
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

JOG_MAX_CADENCE_STEPS_PER_MIN = 160.0
