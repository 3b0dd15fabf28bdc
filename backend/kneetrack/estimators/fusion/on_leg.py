"""When the sensors are on the leg, from the quiet periods of a recording.

Calibration from the motion takes its zero from straight-leg standing and fits the flexion axes
to the motion of a hinge; neither exists while the sensors lie on a table before they are
strapped on or after they are taken off, or (for the zero) while the athlete sits. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kneetrack.recording import GRAVITY_M_S2, Recording
from kneetrack.rotations import unit

_MAX_STANDING_TILT_DEG = 60.0  # standing vertical vs the mean vertical in motion (squats: thigh ~40 deg)
_DONNING_S = 3.0  # taking the sensors off takes this long, when no standing marks where it began


def find_standing(rec: Recording, min_duration_s: float = 1.0, max_gyr_rad_s: float = 0.25,
                  max_acc_dev_m_s2: float = 1.5) -> tuple[float, float] | None:
    """First period of at least ``min_duration_s`` where both sensors are quiet."""
    periods = quiet_periods(rec, min_duration_s, max_gyr_rad_s, max_acc_dev_m_s2)
    return periods[0] if periods else None


def quiet_periods(rec: Recording, min_duration_s: float = 1.0, max_gyr_rad_s: float = 0.25,
                  max_acc_dev_m_s2: float = 1.5) -> list[tuple[float, float]]:
    """Every period of at least ``min_duration_s`` where both sensors are quiet, in order."""
    fs = rec.sampling_rate_hz
    w = max(1, min(int(0.2 * fs), len(rec)))  # (a recording shorter than the window: the window is all of it)
    kernel = np.ones(w) / w
    quiet = np.ones(len(rec), bool)
    for seg in ("thigh", "shank"):
        g = np.convolve(np.linalg.norm(rec.gyr(seg), axis=1), kernel, mode="same")
        a = np.convolve(np.abs(np.linalg.norm(rec.acc(seg), axis=1) - GRAVITY_M_S2), kernel, mode="same")
        quiet &= (g < max_gyr_rad_s) & (a < max_acc_dev_m_s2)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], quiet.astype(int), [0]])))
    return [(float(rec.t_s[start]), float(rec.t_s[stop - 1])) for start, stop in zip(edges[::2], edges[1::2])
            if rec.t_s[stop - 1] - rec.t_s[start] >= min_duration_s]


@dataclass(frozen=True)
class OnLeg:
    """When the sensors were on the leg, from the quiet periods (``on_leg_span``)."""

    standing: tuple[float, float] | None  # the first quiet period that can be standing on the leg
    t_on: float | None  # on the leg from here (None: from the start)
    t_off: float | None  # ... until here (None: to the end)
    fit_until: float | None  # the motion to fit ends here (before taking the sensors off)
    before: list[tuple[float, float]]  # quiet periods before t_on that cannot be standing on the leg
    after: list[tuple[float, float]]  # ... and after t_off

    def mask(self, t_s: np.ndarray, until: float | None = None) -> np.ndarray:
        return on_leg_mask(t_s, self.t_on, until)


def on_leg_mask(t_s: np.ndarray, t_on: float | None, until: float | None) -> np.ndarray:
    """The samples from ``t_on`` (None: the start) to before ``until`` (None: the end)."""
    m = np.ones(len(t_s), bool)
    if t_on is not None:
        m &= t_s >= t_on
    if until is not None:
        m &= t_s < until
    return m


def on_leg_span(rec: Recording, periods: list[tuple[float, float]], g1: np.ndarray, g2: np.ndarray,
                moving: np.ndarray) -> OnLeg:
    """Which quiet periods can be standing with the sensors on the leg. A sensor strapped to a leg
    sees the vertical, while standing, within ``_MAX_STANDING_TILT_DEG`` of its mean vertical
    during the motion (the segment swings about upright); lying on a table before it was strapped
    on, or after it was taken off, it sees it about 90 deg away (a flat sensor on a limb has the
    limb's long axis in its plane). The sensors are on the leg from the first period that can be
    standing, until the first that cannot and is followed by none that can (sitting between
    standing periods stays inside); the motion to fit ends with the last standing before that, or
    ``_DONNING_S`` before it. With no period that can be standing, only a quiet period that the
    file starts or ends with is left out."""
    mean1, mean2 = unit(g1[moving].mean(0)), unit(g2[moving].mean(0))
    cos_max = np.cos(np.radians(_MAX_STANDING_TILT_DEG))
    ok = []
    for t0, t1 in periods:
        m = (rec.t_s >= t0) & (rec.t_s <= t1)
        v1, v2 = unit(rec.thigh_acc_m_s2[m].mean(0)), unit(rec.shank_acc_m_s2[m].mean(0))
        ok.append(bool(v1 @ mean1 >= cos_max and v2 @ mean2 >= cos_max))
    first = next((i for i, x in enumerate(ok) if x), None)
    if first is not None:  # the periods that cannot be standing before the first and after the last that can
        last = max(i for i, x in enumerate(ok) if x)
        before_i, after_i = list(range(first)), list(range(last + 1, len(periods)))
    else:  # no standing at all: only a period the file starts (or ends) with can be a table
        dt = 2.0 / rec.sampling_rate_hz
        before_i = [0] if periods and periods[0][0] <= rec.t_s[0] + dt else []
        after_i = [len(periods) - 1] if periods and periods[-1][1] >= rec.t_s[-1] - dt and \
            len(periods) - 1 not in before_i else []
    before, after = [periods[i] for i in before_i], [periods[i] for i in after_i]
    t_on = None if not before else (periods[first][0] if first is not None else before[-1][1])
    t_off = after[0][0] if after else None
    fit_until = None
    if t_off is not None:
        standing_before = [p for p, x in zip(periods, ok) if x and p[1] <= t_off]
        fit_until = standing_before[-1][1] if standing_before and (t_on is None or standing_before[-1][1] > t_on) \
            else t_off - _DONNING_S
    return OnLeg(periods[first] if first is not None else None, t_on, t_off, fit_until, before, after)
