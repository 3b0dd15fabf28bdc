"""Small synthetic recordings for the service tests (planar leg motion, gravity only).

The full simulator (kneetrack.simulate) is used where it exists; these are enough
to exercise storage, jobs and the API without depending on it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kneetrack.io.native_csv import write_native_csv
from kneetrack.recording import Recording

G = np.array([0.0, 0.0, 9.81])


def _rot(axis: int, a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.zeros((len(a), 3, 3))
    R[:, axis, axis] = 1
    R[:, i, i], R[:, i, j], R[:, j, i], R[:, j, j] = c, -s, s, c
    return R


def planar_leg(t_s: np.ndarray, thigh_rad: np.ndarray, knee_rad: np.ndarray, side: str = "right",
               abduction_rad: np.ndarray | None = None) -> Recording:
    """Thigh pitched by ``thigh_rad`` about the flexion axis X, shank by thigh - knee, the whole
    leg optionally rotated by ``abduction_rad`` about the anterior axis Y (an AA motion); sensors
    aligned with their segments. acc = gravity in the sensor frame, gyr = body angular rate."""
    ab = np.zeros_like(t_s) if abduction_rad is None else abduction_rad
    Ry = _rot(1, ab)
    ab_rate = np.gradient(ab, t_s)
    acc, gyr = {}, {}
    for name, ang in (("thigh", thigh_rad), ("shank", thigh_rad - knee_rad)):
        R = Ry @ _rot(0, ang)  # world <- sensor
        acc[name] = np.einsum("nji,j->ni", R, G)
        w_world = ab_rate[:, None] * np.array([0.0, 1.0, 0.0]) + np.einsum(
            "nij,j->ni", Ry, np.array([1.0, 0.0, 0.0])) * np.gradient(ang, t_s)[:, None]
        gyr[name] = np.einsum("nji,nj->ni", R, w_world)
    return Recording(t_s, acc["thigh"], gyr["thigh"], acc["shank"], gyr["shank"], side=side)


def aa(duration_s: float = 20.0, rate_hz: float = 100.0) -> Recording:
    t = np.arange(0, duration_s, 1.0 / rate_hz)
    ab = np.deg2rad(25) * np.sin(2 * np.pi * 0.4 * t) * np.clip(t / 2, 0, 1)
    return planar_leg(t, np.zeros_like(t), np.zeros_like(t), abduction_rad=ab)


def walking(duration_s: float = 12.0, rate_hz: float = 100.0, stride_s: float = 1.1) -> tuple[Recording, np.ndarray]:
    t = np.arange(0, duration_s, 1.0 / rate_hz)
    ph = 2 * np.pi * t / stride_s
    knee = np.deg2rad(10 + 25 * (1 - np.cos(ph)) + 5 * np.sin(2 * ph))
    thigh = np.deg2rad(20 * np.sin(ph + 0.5))
    return planar_leg(t, thigh, knee), np.rad2deg(knee)


def still(duration_s: float = 10.0, rate_hz: float = 100.0) -> Recording:
    t = np.arange(0, duration_s, 1.0 / rate_hz)
    rng = np.random.default_rng(0)
    rec = planar_leg(t, np.zeros_like(t), np.zeros_like(t))
    return Recording(t, rec.thigh_acc_m_s2 + rng.normal(0, 0.01, (len(t), 3)),
                     rec.thigh_gyr_rad_s + rng.normal(0, 0.002, (len(t), 3)),
                     rec.shank_acc_m_s2 + rng.normal(0, 0.01, (len(t), 3)),
                     rec.shank_gyr_rad_s + rng.normal(0, 0.002, (len(t), 3)))


def write(rec: Recording, path: Path) -> Path:
    write_native_csv(rec, path)
    return path
