"""Small rotation helpers (pure numpy). Quaternions are scalar-first (w, x, y, z)
and a rotation matrix ``R_a_b`` maps coordinates in frame b to frame a."""

from __future__ import annotations

import numpy as np


def unit(v: np.ndarray) -> np.ndarray:
    """v / |v| along the last axis."""
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def angle_between_deg(u: np.ndarray, v: np.ndarray, lines: bool = False) -> float:
    """The angle (deg) between the directions of u and v (any length); with ``lines``, between
    the lines they span (u and -u the same: 0..90 deg)."""
    c = float(unit(u) @ unit(v))
    return float(np.degrees(np.arccos(np.clip(abs(c) if lines else c, -1.0, 1.0))))


def axis_angle_matrix(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rodrigues' rotation matrix about unit ``axis`` by ``angle_rad``, written out
    element by element as in Jakob et al. 2013, section 2.2 (the R_Z matrix)."""
    kx, ky, kz = unit(axis)
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    v = 1.0 - c
    return np.array(
        [
            [kx * kx * v + c, kx * ky * v - kz * s, kx * kz * v + ky * s],
            [kx * ky * v + kz * s, ky * ky * v + c, ky * kz * v - kx * s],
            [kx * kz * v - ky * s, ky * kz * v + kx * s, kz * kz * v + c],
        ]
    )


def rotation_aligning(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation R with R @ unit(a) == unit(b) (axis k = a x b, angle
    alpha = angle(a, b)). Used for R_Z (gravity -> +Z)."""
    a, b = unit(a), unit(b)
    k = np.cross(a, b)
    s = np.linalg.norm(k)
    c = float(np.clip(np.dot(a, b), -1.0, 1.0))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # antiparallel: rotate by pi about any axis perpendicular to a
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        return axis_angle_matrix(perp, np.pi)
    return axis_angle_matrix(k / s, float(np.arctan2(s, c)))


def rot_x(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def rot_y(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)


def rot_z(angle_rad: float) -> np.ndarray:
    """Rotation about +Z; eq. 3 of the paper (R_XY) is ``rot_z(beta)``."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def signed_angle_about(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Signed angle (rad) from a to b about ``axis`` (right hand), after projecting
    both onto the plane normal to axis. Works on (..., 3) arrays."""
    axis = unit(axis)
    cross = np.cross(a, b)
    return np.arctan2(np.sum(cross * axis, axis=-1), np.sum(a * b, axis=-1) - np.sum(a * axis, axis=-1) * np.sum(b * axis, axis=-1))


# ------------------------------------------------------------------ quaternions
def quat_mul(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Hamilton product q * r for (..., 4) arrays."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(q, float), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(r, float), -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.array(q, dtype=float, copy=True)
    q[..., 1:] *= -1
    return q


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> (..., 3, 3) rotation matrices."""
    w, x, y, z = np.moveaxis(unit(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by quaternions q (..., 4): q * v * q^-1."""
    return np.einsum("...ij,...j->...i", quat_to_matrix(q), v)
