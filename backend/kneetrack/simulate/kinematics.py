"""Joint kinematics containers and the forward kinematics of pelvis, thigh and shank.

Conventions (docs/method.md, "Frames and conventions"): world X right, Y anterior, Z up. Segment
frames x right (flexion axis), y anterior, z proximal; in neutral standing they equal
the world axes.

* ``R_world_pelvis = rot_z(yaw) @ rot_x(tilt) @ rot_y(obliquity)``
* ``R_world_thigh = R_world_pelvis @ rot_x(hip_flexion) @ rot_y(abd) @ rot_z(int_rot)`` with,
  for the right leg, ``abd = -abduction`` and ``int_rot = +internal_rotation``; for the left
  leg ``abd = +abduction`` and ``int_rot = -internal_rotation``. So positive abduction moves the
  foot laterally and positive internal rotation turns the thigh's anterior side medially, on
  both legs.
* ``R_world_shank = R_world_thigh @ rot_x(-knee_flexion) @ rot_y(varus) @ rot_z(axial)``, the
  secondary rotations coupled to flexion (a few degrees at most). The truth is the flexion.
* hip centre = pelvis + R_world_pelvis @ (lat * half_width, 0, 0); knee centre = hip +
  R_world_thigh @ (0, 0, -L_thigh); ankle = knee + R_world_shank @ (0, 0, -L_shank).

All angles in this module are in radians; arrays are (N,) or (N, 3) on the internal grid.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from kneetrack.simulate.athlete import Athlete

GRAVITY_M_S2 = 9.81
ANKLE_HEIGHT_M = 0.08

# Soft-tissue impact intensity relative to a walking heel strike.
IMPACT_SCALE = {"walking": 1.0, "jogging": 2.2, "running": 3.0, "jump_landing": 3.5,
                "high_knees": 2.2, "jumping_jacks": 2.0, "side_hops": 2.8}


@dataclass
class Kinematics:
    """Prescribed motion of one trial part on the internal time grid ``t_s`` (local time).

    pelvis_pos_m: (N, 3) pelvis displacement from its quiet-standing position, world frame.
    pelvis_rad: (N, 3) pelvis tilt (about X), obliquity (about Y), yaw (about Z).
    hip_rad: (N, 3) hip flexion, abduction (foot lateral > 0), internal rotation.
    knee_rad: (N,) knee flexion (> 0 = flexed).
    impacts: list of (t_s, thigh_factor, shank_factor) foot strikes driving soft-tissue vibration.
    events: dict of event lists in local time (see ``session.SimulatedTrial``).
    """

    t_s: np.ndarray
    pelvis_pos_m: np.ndarray
    pelvis_rad: np.ndarray
    hip_rad: np.ndarray
    knee_rad: np.ndarray
    impacts: list[tuple[float, float, float]] = field(default_factory=list)
    events: dict[str, Any] = field(default_factory=dict)


def standing(t_s: np.ndarray, athlete: Athlete) -> Kinematics:
    """Quiet standing: all angles zero except the athlete's standing knee flexion."""
    n = len(t_s)
    return Kinematics(
        t_s=t_s,
        pelvis_pos_m=np.zeros((n, 3)),
        pelvis_rad=np.zeros((n, 3)),
        hip_rad=np.zeros((n, 3)),
        knee_rad=np.full(n, np.deg2rad(athlete.standing_knee_deg)),
    )


# ----------------------------------------------------------------- smooth shapes
def smootherstep(s: np.ndarray) -> np.ndarray:
    """0 -> 1 on s in [0, 1] with zero first and second derivative at both ends (C2)."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (s * (6.0 * s - 15.0) + 10.0)


def bump(s: np.ndarray) -> np.ndarray:
    """0 -> 1 -> 0 on s in [0, 1] (peak at 0.5), C2 at the ends; 0 outside."""
    s = np.clip(s, 0.0, 1.0)
    return 64.0 * (s * (1.0 - s)) ** 3


def quintic(t_s: np.ndarray, t0_s: float, duration_s: float,
            start: tuple[float, float, float], end: tuple[float, float, float]) -> np.ndarray:
    """Quintic Hermite from (value, rate, acceleration) ``start`` at t0 to ``end`` at t0+T."""
    T = duration_s
    s = np.clip((t_s - t0_s) / T, 0.0, 1.0)
    p0, v0, a0 = start[0], start[1] * T, start[2] * T * T
    p1, v1, a1 = end[0], end[1] * T, end[2] * T * T
    h0 = 1 - 10 * s**3 + 15 * s**4 - 6 * s**5
    h1 = s - 6 * s**3 + 8 * s**4 - 3 * s**5
    h2 = 0.5 * (s**2 - 3 * s**3 + 3 * s**4 - s**5)
    h3 = 0.5 * (s**3 - 2 * s**4 + s**5)
    h4 = -4 * s**3 + 7 * s**4 - 3 * s**5
    h5 = 10 * s**3 - 15 * s**4 + 6 * s**5
    return p0 * h0 + v0 * h1 + a0 * h2 + a1 * h3 + v1 * h4 + p1 * h5


def ramp_envelope(t_s: np.ndarray, t_on_s: float, ramp_in_s: float, t_off_s: float, ramp_out_s: float) -> np.ndarray:
    """0 before t_on, smooth rise over ramp_in, 1, smooth fall over ramp_out ending at t_off."""
    rise = smootherstep((t_s - t_on_s) / ramp_in_s)
    fall = smootherstep((t_off_s - t_s) / ramp_out_s)
    return rise * fall


def smooth_noise(t_s: np.ndarray, rng: np.random.Generator, rms: float, f_lo_hz: float, f_hi_hz: float,
                 n_components: int = 6) -> np.ndarray:
    """A smooth random signal: a sum of sinusoids with random frequencies and phases.

    Evaluated on a 25 Hz grid and interpolated with a cubic spline (f_hi_hz <= ~2 Hz), which
    is exact to ~1e-6 of the amplitude and keeps long recordings fast."""
    f = rng.uniform(f_lo_hz, f_hi_hz, n_components)
    ph = rng.uniform(0.0, 2.0 * np.pi, n_components)
    amp = rms * np.sqrt(2.0 / n_components)
    lo, hi = float(np.min(t_s)), float(np.max(t_s))
    grid = np.linspace(lo - 0.2, hi + 0.2, int((hi - lo + 0.4) * 25.0) + 2)
    vals = amp * np.sin(2.0 * np.pi * f[None, :] * grid[:, None] + ph[None, :]).sum(axis=1)
    return CubicSpline(grid, vals)(t_s)


# ----------------------------------------------------------------- rotations (vectorised)
def rx(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def ry(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rz(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched matrix product (N, 3, 3) @ (N, 3, 3) or (3, 3)."""
    return np.matmul(a, b)


def mv(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched matrix-vector product (N, 3, 3) @ (3,) or (N, 3)."""
    return np.einsum("nij,nj->ni", a, np.broadcast_to(v, (a.shape[0], 3)))


@dataclass
class Poses:
    """World poses of the segments. R_*: (N, 3, 3); hip_m, knee_m: (N, 3) joint centres."""

    R_pelvis: np.ndarray
    R_thigh: np.ndarray
    R_shank: np.ndarray
    hip_m: np.ndarray
    knee_m: np.ndarray


def standing_pelvis_m(athlete: Athlete) -> np.ndarray:
    return np.array([0.0, 0.0, ANKLE_HEIGHT_M + athlete.thigh_length_m + athlete.shank_length_m])


def segment_rotations(athlete: Athlete, pelvis_rad: np.ndarray, hip_rad: np.ndarray,
                      knee_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R_world_pelvis, R_world_thigh, R_world_shank, each (N, 3, 3)."""
    lat = athlete.lateral_sign
    R_p = mm(mm(rz(pelvis_rad[:, 2]), rx(pelvis_rad[:, 0])), ry(pelvis_rad[:, 1]))
    R_t = mm(R_p, mm(mm(rx(hip_rad[:, 0]), ry(-lat * hip_rad[:, 1])), rz(lat * hip_rad[:, 2])))
    varus = -lat * athlete.knee_varus_per_flexion * knee_rad
    axial = lat * athlete.knee_axial_per_flexion * knee_rad
    R_s = mm(R_t, mm(mm(rx(-knee_rad), ry(varus)), rz(axial)))
    return R_p, R_t, R_s


def ankle_offset_m(athlete: Athlete, pelvis_rad: np.ndarray, hip_rad: np.ndarray, knee_rad: np.ndarray) -> np.ndarray:
    """(N, 3) vector from the pelvis origin to the ankle of the measured leg."""
    R_p, R_t, R_s = segment_rotations(athlete, pelvis_rad, hip_rad, knee_rad)
    hip = mv(R_p, np.array([athlete.lateral_sign * athlete.hip_half_width_m, 0.0, 0.0]))
    return hip + mv(R_t, np.array([0.0, 0.0, -athlete.thigh_length_m])) + mv(
        R_s, np.array([0.0, 0.0, -athlete.shank_length_m])
    )


def fixed_ankle_pelvis_m(athlete: Athlete, kin: Kinematics, heel_rise_m: np.ndarray | None = None) -> np.ndarray:
    """Pelvis displacement that keeps the measured ankle where it is in quiet standing
    (raised by ``heel_rise_m`` (N,) if given), for feet-on-the-ground motions."""
    one = np.zeros((1, 3))
    stand = ankle_offset_m(athlete, one, one, np.full(1, np.deg2rad(athlete.standing_knee_deg)))[0]
    pos = stand[None, :] - ankle_offset_m(athlete, kin.pelvis_rad, kin.hip_rad, kin.knee_rad)
    if heel_rise_m is not None:
        pos[:, 2] += heel_rise_m
    return pos


def forward_kinematics(athlete: Athlete, kin: Kinematics) -> Poses:
    R_p, R_t, R_s = segment_rotations(athlete, kin.pelvis_rad, kin.hip_rad, kin.knee_rad)
    pelvis = standing_pelvis_m(athlete)[None, :] + kin.pelvis_pos_m
    hip = pelvis + mv(R_p, np.array([athlete.lateral_sign * athlete.hip_half_width_m, 0.0, 0.0]))
    knee = hip + mv(R_t, np.array([0.0, 0.0, -athlete.thigh_length_m]))
    return Poses(R_p, R_t, R_s, hip, knee)


def add_postural_sway(kin: Kinematics, t_abs_s: np.ndarray, rng: np.random.Generator) -> None:
    """Tiny quiet-standing sway on every channel (in place; smooth, mm and tenths of a degree)."""
    d = np.deg2rad
    for axis, rms in enumerate((0.0015, 0.002, 0.0003)):
        kin.pelvis_pos_m[:, axis] += smooth_noise(t_abs_s, rng, rms, 0.05, 0.6)
    for axis in range(3):
        kin.pelvis_rad[:, axis] += smooth_noise(t_abs_s, rng, d(0.25), 0.05, 0.6)
    kin.hip_rad[:, 0] += smooth_noise(t_abs_s, rng, d(0.25), 0.05, 0.6)
    kin.hip_rad[:, 1] += smooth_noise(t_abs_s, rng, d(0.15), 0.05, 0.6)
    kin.knee_rad += smooth_noise(t_abs_s, rng, d(0.15), 0.05, 0.6)
