"""Sitting or standing: which quiet posture of a recording is straight-leg standing.

The calibration from the motion takes its zero, and the reference for which way is flexion, from
the first quiet period that can be standing. A recording that starts seated and then stands up
(sit-to-stand, timed up and go) has quiet periods in two postures, and the seated one can pass
for standing: the shank hangs as vertically as in standing, and the thigh's mean vertical over a
sit-to-stand motion lies between the two. Taken as the zero, it mirrors the angle (0 deg seated,
90 deg standing), with no other sign of it. What tells the two apart is height: standing up lifts
the thigh sensor by ~0.2 m or more. Between two quiet periods a few seconds apart, the sensor's
vertical acceleration (the specific force along the vertical, less gravity) integrated twice, at
rest at both ends, gives that change of height to within a few centimetres.
"""

from __future__ import annotations

import numpy as np

from kneetrack.recording import Recording
from kneetrack.rotations import angle_between_deg, unit

TWO_POSTURES_THIGH_DEG = 45.0  # thigh verticals of two quiet periods this far apart: two postures ...
TWO_POSTURES_SHANK_DEG = 30.0  # ... with the shank about as upright in both (sitting, standing)
MAX_TRANSITION_S = 5.0  # longer between two quiet periods, the height change is not integrated
STAND_UP_M = 0.1  # the thigh sensor this much higher in the other posture: that one is standing
UPRIGHT_MARGIN_DEG = 20.0  # ... or, height unknown, the first posture this much nearer the motion's mean thigh vertical


def mean_acc(rec: Recording, seg: str, period: tuple[float, float]) -> np.ndarray:
    """The ``seg`` sensor's mean specific force over ``period`` (at rest: the vertical, m/s^2)."""
    m = (rec.t_s >= period[0]) & (rec.t_s <= period[1])
    return rec.acc(seg)[m].mean(0)


def height_change_m(rec: Recording, g: np.ndarray, seg: str, start: tuple[float, float],
                    end: tuple[float, float]) -> float | None:
    """Height change (m, up positive) of the ``seg`` sensor from the quiet period ``start`` to the
    quiet period ``end`` (at rest in both); ``g``: the vertical in that sensor's frame per sample.
    None when they are more than ``MAX_TRANSITION_S`` apart."""
    if end[0] - start[1] > MAX_TRANSITION_S:
        return None
    fs = rec.sampling_rate_hz
    # from the middle of one quiet period to the middle of the next: their ends still move a little
    sel = (rec.t_s >= 0.5 * (start[0] + start[1])) & (rec.t_s <= 0.5 * (end[0] + end[1]))
    if sel.sum() < 3:
        return 0.0
    acc = rec.acc(seg)
    gravity = 0.5 * (np.linalg.norm(mean_acc(rec, seg, start)) + np.linalg.norm(mean_acc(rec, seg, end)))
    a_up = np.einsum("ni,ni->n", acc[sel], unit(g[sel])) - gravity  # the sensor's own scale of gravity cancels
    v = np.cumsum(a_up) / fs
    v -= np.linspace(0.0, v[-1], len(v))  # at rest at both ends
    return float(np.sum(v) / fs)


def straight_leg_standing(rec: Recording, g1: np.ndarray, g2: np.ndarray, periods: list[tuple[float, float]],
                          standing: tuple[float, float] | None, motion_vertical: np.ndarray | None = None
                          ) -> tuple[tuple[float, float] | None, str | None]:
    """The quiet period to take as straight-leg standing, and a warning (or None).

    ``standing``: the first quiet period that can be standing (``on_leg``); ``g1``, ``g2``: the
    vertical in the thigh and shank sensor frames per sample of ``rec``. When a later quiet
    period holds another posture (the thigh turned >= 45 deg, the shank within 30 deg) and the
    thigh sensor is >= 0.1 m higher there, that one is standing and ``standing`` was sitting.
    When the height cannot be followed (more than 5 s of motion in between), a warning says the
    zero may be a seated one, unless ``standing`` is clearly the more upright of the two: its thigh
    vertical >= 20 deg nearer ``motion_vertical`` (the thigh's mean vertical in the motion, default
    over the whole recording), as in gait or running with a seated rest later on."""
    if standing is None:
        return None, None
    if standing not in periods:
        return standing, None
    i0 = periods.index(standing)
    v1, v2 = mean_acc(rec, "thigh", standing), mean_acc(rec, "shank", standing)
    height, unknown = 0.0, False
    for k in range(i0 + 1, len(periods)):
        step = height_change_m(rec, g1, "thigh", periods[k - 1], periods[k])
        if step is None:
            unknown = True
        else:
            height += step
        other = periods[k]
        thigh_there = mean_acc(rec, "thigh", other)
        if (angle_between_deg(thigh_there, v1) < TWO_POSTURES_THIGH_DEG
                or angle_between_deg(mean_acc(rec, "shank", other), v2) > TWO_POSTURES_SHANK_DEG):
            continue
        if unknown:
            mean = motion_vertical if motion_vertical is not None else g1.mean(0)
            if angle_between_deg(v1, mean) + UPRIGHT_MARGIN_DEG <= angle_between_deg(thigh_there, mean):
                return standing, None
        else:
            if height >= STAND_UP_M:
                return other, None
            if height <= -STAND_UP_M:
                return standing, None  # the other posture is the lower one (sitting, a squat's bottom)
            continue
        return standing, (
            f"the sensors were still in two postures (at {standing[0]:.1f}-{standing[1]:.1f} s and at "
            f"{other[0]:.1f}-{other[1]:.1f} s; sitting and standing?): the zero and the direction of flexion were "
            f"taken from the first as straight-leg standing. If that was sitting, the angle is mirrored (0° seated). "
            f"Start the recording with 1-2 s of quiet standing, or record the still-standing and AA-rotation "
            f"calibration.")
    return standing, None
