"""Drills beyond the paper's five motions: what a coach also records by the treadmill or on the
field, and what the public IMU data sets hold (e.g. the Neura Sparse set: figures of eight,
jumping jacks, speedskaters, high knees).

* ``figure_eight``: overground walking along two loops in turn (radius 1.2-1.8 m): the body
  turns through about 360 deg each way, the pelvis follows the path at 1.0-1.3 m/s.
* ``high_knees``: running on the spot with the thigh driven up to about horizontal (hip
  65-85 deg, knee 100-120 deg), a short stance under the body and a flight phase.
* ``jumping_jacks``: two-footed hops, the legs spread (hip abduction 16-26 deg, turned out a
  little) in one flight and closed in the next; the knees bend 12-25 deg at each landing.
* ``side_hops`` (speedskater): lateral bounds from one leg to the other, trunk leaning forward;
  the measured leg lands in a deep single-leg stance (knee 45-60 deg), then swings behind and
  across the other leg (adducted, knee 70-90 deg) while the other leg is on the ground.

Like every motion they start and end with quiet standing (``gait.margin_s``), faded in over
the first cycle and out over the last one. Per-athlete drill parameters come from the motion's
random stream, so the athlete (and every other motion) is unchanged by them.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.interpolate import CubicSpline

from kneetrack.simulate import gait
from kneetrack.simulate.athlete import Athlete
from kneetrack.simulate.kinematics import IMPACT_SCALE, Kinematics, bump, ramp_envelope, smootherstep, standing

DRILLS = ("figure_eight", "high_knees", "jumping_jacks", "side_hops")


def _cycles(t_s: np.ndarray, duration_s: float, period_s: float, rng: np.random.Generator):
    """(t_c, phase_of, envelope): cycle start times, the cycle phase as a function of time (C2
    spline through the starts) and the C2 fade-in/out envelope at t_s; None when the trial is too
    short for one cycle."""
    t_c = gait._cycle_starts(duration_s, period_s, rng)
    if len(t_c) < 2:
        return None
    T = np.diff(t_c)
    return t_c, CubicSpline(t_c, np.arange(len(t_c), dtype=float)), ramp_envelope(t_s, t_c[0], T[0], t_c[-1], T[-1])


def _impacts(kin: Kinematics, t_c: np.ndarray, at: tuple[tuple[float, float, float], ...], scale: float) -> None:
    """Foot strikes at the given cycle phases (phase, thigh factor, shank factor), faded like the motion."""
    T = np.diff(t_c)
    for i in range(len(T)):
        for u, f_thigh, f_shank in at:
            t_hit = t_c[i] + u * T[i]
            e = float(ramp_envelope(np.array([t_hit + 0.05 * T[i]]), t_c[0], T[0], t_c[-1], T[-1])[0])
            if e > 0.01:
                kin.impacts.append((float(t_hit), scale * e * f_thigh, scale * e * f_shank))


def high_knees(t_s: np.ndarray, duration_s: float, athlete: Athlete, rng: np.random.Generator) -> Kinematics:
    jog = athlete.gaits["jogging"]
    params = replace(
        jog, stride_s=jog.stride_s * rng.uniform(0.85, 0.95), knee_contact_deg=rng.uniform(12.0, 18.0),
        knee_stance_peak_deg=rng.uniform(28.0, 36.0), knee_swing_peak_deg=rng.uniform(100.0, 120.0),
        hip_contact_deg=rng.uniform(22.0, 28.0), hip_extension_deg=rng.uniform(2.0, 8.0),
        stance_fraction=rng.uniform(0.28, 0.34),
    )
    return gait.gait("high_knees", t_s, duration_s, athlete, rng, params=params)


def figure_eight(t_s: np.ndarray, duration_s: float, athlete: Athlete, rng: np.random.Generator) -> Kinematics:
    """Walking (the athlete's treadmill walk) carried along two loops in turn."""
    kin = gait.gait("walking", t_s, duration_s, athlete, rng)
    radius_m, speed_m_s = rng.uniform(1.2, 1.8), rng.uniform(1.0, 1.3)
    t_c = kin.events.get("initial_contact_s", [])
    if len(t_c) < 2:
        return kin
    loop_s = 2.0 * np.pi * radius_m / speed_m_s
    # Integrate heading and path on a 200 Hz grid (they change over seconds) and interpolate (C2).
    lo, hi = float(np.min(t_s)), float(np.max(t_s))
    grid = np.linspace(lo, hi, max(int((hi - lo) * 200.0), 8) + 1)
    stride = float(np.mean(np.diff(t_c)))
    env = ramp_envelope(grid, t_c[0], stride, t_c[-1] + stride, stride)
    t_on = t_c[0] + 0.5 * stride
    turn = np.tanh(3.0 * np.sin(np.pi * (grid - t_on) / loop_s)) / np.tanh(3.0)  # +1 on one loop, -1 on the next
    yaw_rate = env * speed_m_s / radius_m * turn * athlete.lateral_sign
    dt = np.diff(grid)
    yaw = np.r_[0.0, np.cumsum(0.5 * (yaw_rate[1:] + yaw_rate[:-1]) * dt)]
    vel = env[:, None] * speed_m_s * np.stack([-np.sin(yaw), np.cos(yaw)], -1)
    pos = np.vstack([np.zeros(2), np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt[:, None], axis=0)])
    yaw_t = CubicSpline(grid, yaw)(t_s)
    pos_t = CubicSpline(grid, pos)(t_s)
    c, s = np.cos(yaw_t), np.sin(yaw_t)
    x, y = kin.pelvis_pos_m[:, 0].copy(), kin.pelvis_pos_m[:, 1].copy()  # sway in the body's frame
    kin.pelvis_pos_m[:, 0] = c * x - s * y + pos_t[:, 0]
    kin.pelvis_pos_m[:, 1] = s * x + c * y + pos_t[:, 1]
    kin.pelvis_rad[:, 2] += yaw_t
    return kin


def jumping_jacks(t_s: np.ndarray, duration_s: float, athlete: Athlete, rng: np.random.Generator) -> Kinematics:
    """One cycle = one jack: land closed (phase 0), spread in the flight, land wide (0.5), close."""
    kin = standing(t_s, athlete)
    period_s, duty = rng.uniform(0.8, 1.0), rng.uniform(0.28, 0.34)  # duty: contact per landing / cycle
    abd_deg, turn_out = rng.uniform(16.0, 26.0), rng.uniform(0.2, 0.4)
    knee_land = rng.uniform(12.0, 25.0, 2)  # closed, wide
    got = _cycles(t_s, duration_s, period_s, rng)
    if got is None:
        return kin
    t_c, phase_of, env = got
    u = np.mod(phase_of(t_s), 1.0)
    d = np.deg2rad
    flight = 0.5 - duty
    spread = smootherstep((u - duty) / flight) - smootherstep((u - 0.5 - duty) / flight)
    bend = knee_land[0] * bump(u / duty) + knee_land[1] * bump((u - 0.5) / duty)
    bend += 3.0 * (bump((u - duty) / flight) + bump((u - 0.5 - duty) / flight))  # knees a little soft in the air
    kin.knee_rad = kin.knee_rad + env * d(bend)
    kin.hip_rad[:, 0] = env * d(0.35 * bend)
    kin.hip_rad[:, 1] = env * d(abd_deg * spread)
    kin.hip_rad[:, 2] = env * d(-turn_out * abd_deg * spread)  # turned out as the legs spread
    kin.pelvis_rad[:, 0] = -env * d(0.15 * bend)  # trunk leans a little into each landing
    kin.pelvis_pos_m[:, 2] = env * gait._flight_vertical_m(t_s, phase_of, duty, t_c[0], t_c[-1])
    _impacts(kin, t_c, ((0.0, 1.0, 1.0), (0.5, 1.0, 1.0)), IMPACT_SCALE["jumping_jacks"])
    kin.events = {"repetitions": [(float(a), float(b)) for a, b in zip(t_c[:-1], t_c[1:])],
                  "landing_s": sorted(float(a + f * (b - a)) for a, b in zip(t_c[:-1], t_c[1:]) for f in (0.0, 0.5))}
    return kin


def side_hops(t_s: np.ndarray, duration_s: float, athlete: Athlete, rng: np.random.Generator) -> Kinematics:
    """One cycle = a bound onto the measured leg (landing at phase 0) and one onto the other (0.5)."""
    kin = standing(t_s, athlete)
    period_s, duty = rng.uniform(1.2, 1.6), rng.uniform(0.32, 0.38)
    width_m, lean_deg = rng.uniform(0.35, 0.55), rng.uniform(15.0, 25.0)
    k_stance, k_swing = rng.uniform(45.0, 60.0), rng.uniform(70.0, 90.0)
    t_thigh_stance = rng.uniform(35.0, 45.0)  # thigh's forward inclination in the deep stance, world
    got = _cycles(t_s, duration_s, period_s, rng)
    if got is None:
        return kin
    t_c, phase_of, env = got
    phase = phase_of(t_s)
    u = np.mod(phase, 1.0)
    d, lat = np.deg2rad, athlete.lateral_sign
    to = duty
    knee = gait.periodic_profile([0.0, 0.4 * to, to, 0.5, 0.72, 0.92],
                                 [20.0, k_stance, 25.0, 0.7 * k_swing, k_swing, 35.0])(u)
    thigh_world = gait.periodic_profile([0.0, 0.4 * to, to, 0.5, 0.72, 0.92],
                                        [0.8 * t_thigh_stance, t_thigh_stance, 10.0, -5.0, -5.0, 20.0])(u)
    abduction = gait.periodic_profile([0.0, 0.4 * to, to, 0.5, 0.72, 0.92], [12.0, 4.0, 16.0, 2.0, -16.0, -2.0])(u)
    k0 = athlete.standing_knee_deg
    kin.knee_rad = d(k0 + env * (knee - k0))
    kin.pelvis_rad[:, 0] = -env * d(lean_deg)
    kin.hip_rad[:, 0] = env * d(thigh_world + lean_deg)
    kin.hip_rad[:, 1] = env * d(abduction)
    kin.hip_rad[:, 2] = env * d(5.0) * np.sin(2 * np.pi * u)
    kin.pelvis_rad[:, 1] = env * -lat * d(5.0) * np.cos(2 * np.pi * (u - 0.5 * to))
    kin.pelvis_rad[:, 2] = env * lat * d(10.0) * np.sin(2 * np.pi * (u - 0.5 * to))
    # The body over the measured foot at its mid-stance, over the other one half a cycle later.
    kin.pelvis_pos_m[:, 0] = env * lat * width_m * np.cos(2 * np.pi * (phase - 0.5 * to))
    kin.pelvis_pos_m[:, 2] = env * gait._flight_vertical_m(t_s, phase_of, duty, t_c[0], t_c[-1])
    _impacts(kin, t_c, ((0.0, 1.0, 1.0), (0.5, 0.3, 0.15)), IMPACT_SCALE["side_hops"])
    kin.events = {"repetitions": [(float(a), float(b)) for a, b in zip(t_c[:-1], t_c[1:])],
                  "landing_s": [float(a) for a in t_c[:-1]]}
    return kin


GENERATORS = {"figure_eight": figure_eight, "high_knees": high_knees, "jumping_jacks": jumping_jacks,
              "side_hops": side_hops}
