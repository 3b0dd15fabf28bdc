"""Treadmill gait (walking, jogging, running) from literature-like control points.

Joint angles follow periodic cubic splines of the gait phase (0 = initial contact of the
measured leg) through control points shaped by the athlete's ``GaitParams``; the phase is a
C2 spline through the cycle start times, whose durations vary by ~2 % from stride to
stride, and the stance/swing peaks and hip range get per-cycle deviations (~1.5 deg) that
vary smoothly, so no two strides are equal.

The trial starts and ends with quiet standing (``margin_s``, 1 s for long trials); the gait
is faded in over the first cycle and out over the last one (a C2 envelope scaling each
channel's deviation from standing), as a real treadmill recording starts and stops standing.

Pelvis: stays in place horizontally (sway of ~1-2 cm); vertically it oscillates twice per
stride (walking, +-1.5-2.5 cm) or, in jogging/running, follows spring-mass dynamics: during
each contact the vertical acceleration is -g + A sin(pi t / T_contact) with the impulse
balancing gravity over the step, and -g (free fall) in the flight phase between contacts.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline, make_lsq_spline

from kneetrack.simulate.athlete import Athlete, GaitParams
from kneetrack.simulate.kinematics import (
    GRAVITY_M_S2,
    IMPACT_SCALE,
    Kinematics,
    ramp_envelope,
    standing,
)

STRIDE_CV = 0.02  # stride-to-stride variation of the stride time (sd / mean)
PEAK_SD_DEG = 1.5  # stride-to-stride variation of the peak angles


def margin_s(duration_s: float) -> float:
    """Quiet standing at each end of a trial."""
    return min(1.0, 0.25 * duration_s)


def _knee_control_points(motion: str, g: GaitParams) -> tuple[list[float], list[float]]:
    """Phase (0..1) and knee flexion (deg) control points."""
    ic, p1, p2 = g.knee_contact_deg, g.knee_stance_peak_deg, g.knee_swing_peak_deg
    if motion == "high_knees":  # short stance under the body, then the thigh driven up to about horizontal
        to = g.stance_fraction
        phases = [0.0, 0.1, to, 0.52, 0.68, 0.84, 0.94]
        values = [ic, p1, 0.6 * p1, 0.8 * p2, p2, 0.55 * p2, ic + 3.0]
        return phases, values
    if motion == "walking":
        m = ic
        phases = [0.0, 0.07, 0.15, 0.27, 0.40, 0.50, 0.60, 0.72, 0.82, 0.90, 0.96]
        values = [ic, ic + 0.45 * (p1 - ic), p1, m + 0.45 * (p1 - m), m, m + 7.0, 0.62 * p2, p2,
                  0.72 * p2, 0.3 * p2, ic - 0.5]
        return phases, values
    to = g.stance_fraction
    k_to = 0.55 * p1
    phases = [0.0, 0.08, 0.16, 0.5 * (0.16 + to), to, 0.50, 0.68, 0.82, 0.93]
    values = [ic, ic + 0.6 * (p1 - ic), p1, 0.5 * (p1 + k_to) + 2.0, k_to, 0.6 * p2, p2, 0.5 * p2, ic - 3.0]
    return phases, values


def _hip_control_points(motion: str, g: GaitParams) -> tuple[list[float], list[float]]:
    h0, e = g.hip_contact_deg, g.hip_extension_deg
    r = h0 - e
    if motion == "high_knees":  # e: the least flexion (at toe-off); g.hip_contact_deg + r: the peak
        to = g.stance_fraction
        peak = h0 + 2.5 * r
        phases = [0.0, 0.15, to, 0.5, 0.66, 0.82, 0.93]
        values = [h0, 0.5 * (h0 + e), e, 0.55 * peak, peak, 0.6 * peak, h0 + 0.15 * r]
        return phases, values
    if motion == "walking":
        phases = [0.0, 0.2, 0.4, 0.53, 0.6, 0.7, 0.8, 0.88, 0.95]  # shape of Winter's normative data
        values = [h0, h0 - 0.22 * r, h0 - 0.65 * r, e, e + 0.12 * r, e + 0.5 * r, e + 0.85 * r, h0 + 3.0, h0 + 1.0]
        return phases, values
    to = g.stance_fraction
    phases = [0.0, 0.15, to + 0.02, 0.5, 0.65, 0.82, 0.93]
    values = [h0, h0 - 0.5 * r, e, e + 0.3 * r, e + 0.75 * r, h0 + 8.0, h0 + 3.0]
    return phases, values


def periodic_profile(phases: list[float], values: list[float]) -> CubicSpline:
    """Periodic cubic spline of the gait phase through the control points."""
    return CubicSpline(np.r_[phases, 1.0], np.r_[values, values[0]], bc_type="periodic")


def _periodic_gauss(u: np.ndarray, centre: float, width: float) -> np.ndarray:
    d = (u - centre + 0.5) % 1.0 - 0.5
    return np.exp(-0.5 * (d / width) ** 2)


STANCE_PEAK_WIDTH = 0.06  # width (in cycles) of the stance-peak adjustment and variability
SWING_PEAK_WIDTH = 0.08


def knee_profile(motion: str, g: GaitParams):
    """(f, stance_peak_phase, swing_peak_phase): f(u) is the knee flexion (deg) at gait phase
    u in [0, 1), the periodic spline through the control points with its stance and swing
    peaks adjusted to exactly the athlete's values (a spline overshoots its points a little)."""
    kp, kv = _knee_control_points(motion, g)
    spline = periodic_profile(kp, kv)
    grid = np.linspace(0.0, 1.0, 2001)
    base = spline(grid)
    st, sw = grid < 0.35, grid >= 0.45
    i1, i2 = np.argmax(np.where(st, base, -np.inf)), np.argmax(np.where(sw, base, -np.inf))
    d1 = g.knee_stance_peak_deg - base[i1]
    d2 = g.knee_swing_peak_deg - base[i2]
    p1, p2 = float(grid[i1]), float(grid[i2])
    w1, w2 = STANCE_PEAK_WIDTH, SWING_PEAK_WIDTH
    return (lambda u: spline(u) + d1 * _periodic_gauss(u, p1, w1) + d2 * _periodic_gauss(u, p2, w2)), p1, p2


def _cycle_starts(duration_s: float, stride_s: float, rng: np.random.Generator) -> np.ndarray:
    m = margin_s(duration_s)
    starts = [m]
    while True:
        T = stride_s * (1.0 + np.clip(rng.normal(0.0, STRIDE_CV), -0.05, 0.05))
        if starts[-1] + T > duration_s - m:
            break
        starts.append(starts[-1] + T)
    return np.array(starts)


def _per_cycle(t_c: np.ndarray, values: np.ndarray):
    """A C2 function of time through one value per cycle (at cycle centres)."""
    mid = 0.5 * (t_c[:-1] + t_c[1:])
    if len(mid) < 2:
        return lambda t: np.full_like(t, values[0])
    return CubicSpline(mid, values, bc_type="natural", extrapolate=True)


def _detrend(t_s: np.ndarray, y: np.ndarray, spacing_s: float) -> np.ndarray:
    """y minus a smooth (cubic least-squares spline) trend with knots every spacing_s."""
    span = t_s[-1] - t_s[0]
    n_inner = int(span // spacing_s)
    if n_inner < 1:
        return y - np.polyval(np.polyfit(t_s - t_s[0], y, 3), t_s - t_s[0])
    inner = np.linspace(t_s[0], t_s[-1], n_inner + 2)[1:-1]
    knots = np.r_[[t_s[0]] * 4, inner, [t_s[-1]] * 4]
    sub = np.r_[np.arange(0, len(t_s) - 1, 16), len(t_s) - 1]  # the trend is slow: fit on a subset
    return y - make_lsq_spline(t_s[sub], y[sub], knots, k=3)(t_s)


def _flight_vertical_m(t_s: np.ndarray, phase_of, duty: float, t0_s: float, t1_s: float) -> np.ndarray:
    """Spring-mass vertical pelvis motion with flight phases (flight: acceleration -g),
    integrated on a 4 kHz grid over [t0_s, t1_s] and interpolated (C2) at ``t_s``."""
    grid = np.linspace(t0_s, t1_s, max(int((t1_s - t0_s) * 4000.0), 8) + 1)
    u = np.mod(phase_of(grid), 1.0)
    amp = GRAVITY_M_S2 * np.pi / (4.0 * duty)  # impulse per contact = g * step time
    acc = np.full_like(grid, -GRAVITY_M_S2)
    for start in (0.0, 0.5):
        s = (u - start) / duty
        on = (s >= 0.0) & (s < 1.0)
        acc[on] += amp * np.sin(np.pi * s[on])
    dt = np.diff(grid)
    vel = np.r_[0.0, np.cumsum(0.5 * (acc[1:] + acc[:-1]) * dt)]
    vel = _detrend(grid, vel, 1.5)
    pos = np.r_[0.0, np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt)]
    return CubicSpline(grid, _detrend(grid, pos, 1.5))(np.clip(t_s, t0_s, t1_s))


def gait(motion: str, t_s: np.ndarray, duration_s: float, athlete: Athlete, rng: np.random.Generator,
         params: GaitParams | None = None) -> Kinematics:
    """Walking, jogging or running on a treadmill (or, with ``params``, high knees on the spot);
    ``t_s``: sorted local times to evaluate."""
    g = athlete.gaits[motion] if params is None else params
    kin = standing(t_s, athlete)
    t_c = _cycle_starts(duration_s, g.stride_s, rng)
    if len(t_c) < 2:
        return kin  # too short for one stride: quiet standing
    n = len(t_c) - 1
    T = np.diff(t_c)
    phase_of = CubicSpline(t_c, np.arange(n + 1, dtype=float))
    phase = phase_of(t_s)
    u = np.mod(phase, 1.0)
    env = ramp_envelope(t_s, t_c[0], T[0], t_c[-1], T[-1])
    d = np.deg2rad

    profile, p1, p2 = knee_profile(motion, g)
    knee_deg = profile(u)
    knee_deg += _per_cycle(t_c, np.clip(rng.normal(0, PEAK_SD_DEG, n), -3, 3))(t_s) * _periodic_gauss(u, p1, STANCE_PEAK_WIDTH)
    knee_deg += _per_cycle(t_c, np.clip(rng.normal(0, PEAK_SD_DEG, n), -3, 3))(t_s) * _periodic_gauss(u, p2, SWING_PEAK_WIDTH)
    hp, hv = _hip_control_points(motion, g)
    hip_deg = periodic_profile(hp, hv)(u) + _per_cycle(t_c, np.clip(rng.normal(0, 1.0, n), -2.5, 2.5))(t_s)

    k_stand = kin.knee_rad.copy()
    kin.knee_rad = k_stand + env * (d(knee_deg) - k_stand)
    kin.hip_rad[:, 0] = env * d(hip_deg)
    walk = motion == "walking"
    lat = athlete.lateral_sign
    kin.hip_rad[:, 1] = env * d(5.0 if walk else 6.0) * -np.sin(2 * np.pi * phase)
    kin.hip_rad[:, 2] = env * d(4.0) * np.cos(2 * np.pi * phase)
    kin.pelvis_rad[:, 0] = env * d(1.5 if walk else 2.0) * np.cos(4 * np.pi * phase)
    kin.pelvis_rad[:, 1] = env * -lat * d(4.0 if walk else 5.0) * np.sin(2 * np.pi * phase)
    kin.pelvis_rad[:, 2] = env * lat * d(5.0 if walk else 7.0) * np.cos(2 * np.pi * phase)
    kin.pelvis_pos_m[:, 0] = env * lat * (0.018 if walk else 0.008) * np.sin(2 * np.pi * (phase - 0.05))
    kin.pelvis_pos_m[:, 1] = env * 0.008 * np.sin(4 * np.pi * (phase - 0.1))
    if walk:
        amp = g.pelvis_vertical_m * (1.0 + _per_cycle(t_c, rng.normal(0, 0.06, n))(t_s))
        kin.pelvis_pos_m[:, 2] = -env * amp * np.cos(4 * np.pi * (phase - 0.05))
    else:
        z = _flight_vertical_m(t_s, phase_of, g.stance_fraction, t_c[0], t_c[-1])
        kin.pelvis_pos_m[:, 2] = env * z

    env_at = lambda t: float(ramp_envelope(np.array([t]), t_c[0], T[0], t_c[-1], T[-1])[0])
    scale = IMPACT_SCALE[motion]
    for i in range(n):
        for t_hit, f_thigh, f_shank in ((t_c[i], 1.0, 1.0), (t_c[i] + 0.5 * T[i], 0.3, 0.15)):
            e = env_at(t_hit + 0.1 * T[i])
            if e > 0.01:
                kin.impacts.append((float(t_hit), scale * e * f_thigh, scale * e * f_shank))
    kin.events = {
        "initial_contact_s": [float(x) for x in t_c[:-1]],
        "toe_off_s": [float(t_c[i] + g.stance_fraction * T[i]) for i in range(n)],
        "steady_cycles": [(float(t_c[i]), float(t_c[i + 1])) for i in range(1, n - 1)],
    }
    return kin
