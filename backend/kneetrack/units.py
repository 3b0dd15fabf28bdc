"""Units of the accelerometer and the gyroscope, and their factors to SI (m/s^2, rad/s).

Every door that takes samples in another unit converts here: the file readers
(``kneetrack.io``), the live protocol and the recording's plausibility checks.
One ``g`` is the standard gravity, 9.80665 m/s^2, the value loggers use when
they write acceleration in g; so an upload in g and a live stream in g give the
same m/s^2. (What the estimators take as the magnitude of gravity at the
sensor, ``kneetrack.recording.GRAVITY_M_S2``, and the simulator's gravity are
model constants of the world, not unit definitions.)

No I/O here.
"""

from __future__ import annotations

import math

from kneetrack.errors import FormatError

STANDARD_GRAVITY_M_S2 = 9.80665  # 1 g (CGPM 1901), the unit loggers write acceleration in
DEG2RAD = math.pi / 180.0

# unit spelling (lower case, no spaces) -> factor to m/s^2 / rad/s
ACC_UNITS = {"m/s2": 1.0, "m/s^2": 1.0, "ms2": 1.0, "m/s²": 1.0,
             "g": STANDARD_GRAVITY_M_S2, "mg": STANDARD_GRAVITY_M_S2 / 1000.0}
GYR_UNITS = {"rad/s": 1.0, "rads": 1.0, "deg/s": DEG2RAD, "dps": DEG2RAD, "°/s": DEG2RAD, "degs": DEG2RAD}

_SPELLINGS = {"m/s/s": "m/s2", "mps2": "m/s2", "degrees/s": "deg/s", "degree/s": "deg/s", "radian/s": "rad/s"}


def normalise_unit(unit: str | None, table: dict[str, float], kind: str, source: str) -> str | None:
    """The key of ``table`` (:data:`ACC_UNITS` or :data:`GYR_UNITS`) that ``unit`` spells, or None
    for None. ``kind`` ("accelerometer", "gyroscope") and ``source`` (the file) name it in the error
    an unknown unit raises (:class:`~kneetrack.errors.FormatError`)."""
    if unit is None:
        return None
    u = unit.strip().lower().replace(" ", "").replace("sec", "s")
    u = _SPELLINGS.get(u, u)
    if u not in table:
        raise FormatError(
            f"unknown {kind} unit {unit!r}; use one of {', '.join(sorted(set(table)))}.", source=source
        )
    return u


def acc_scale(unit: str, source: str = "") -> float:
    """The factor that takes accelerometer values in ``unit`` ("g", "mg", "m/s^2", ...) to m/s^2."""
    return ACC_UNITS[normalise_unit(unit, ACC_UNITS, "accelerometer", source)]


def gyr_scale(unit: str, source: str = "") -> float:
    """The factor that takes gyroscope values in ``unit`` ("deg/s", "rad/s", ...) to rad/s."""
    return GYR_UNITS[normalise_unit(unit, GYR_UNITS, "gyroscope", source)]
