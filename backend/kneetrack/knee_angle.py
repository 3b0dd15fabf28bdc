"""Knee flexion/extension angle from the two segment orientations (Jakob et al. 2013,
section 2.4, eqs. 11-15). Pure numpy.

Frames: the joint coordinate system (JCS) has X medio-lateral (the flexion axis),
Y anterior and Z up. Flexion is positive for both legs: with the thigh upright, a
flexed knee has the shank's long axis (ankle to knee) pointing up and anterior.
"""

from __future__ import annotations

import numpy as np


def vertical_from_roll_pitch(roll_rad: np.ndarray, pitch_rad: np.ndarray) -> np.ndarray:
    """Eqs. 11/12: r = R_i (0,0,1)^T = (sin th, -sin ph cos th, cos ph cos th), (N, 3)."""
    roll_rad = np.asarray(roll_rad, float)
    pitch_rad = np.asarray(pitch_rad, float)
    return np.stack(
        [np.sin(pitch_rad), -np.sin(roll_rad) * np.cos(pitch_rad), np.cos(roll_rad) * np.cos(pitch_rad)], axis=-1
    )


def knee_flexion_from_verticals(r_thigh: np.ndarray, r_shank: np.ndarray) -> np.ndarray:
    """Eq. 15: signed angle (rad) between the Y-Z projections of the two vertical axes.

    eta = s * arccos(<(r1_y, r1_z), (r2_y, r2_z)> / (|.| |.|)), s = sign(r2_y r1_z - r2_z r1_y).
    Computed as atan2(cross, dot), which is the same angle with the same sign but stays
    accurate near 0 and 180 deg where arccos loses precision.
    """
    r1 = np.asarray(r_thigh, float)
    r2 = np.asarray(r_shank, float)
    cross = r2[..., 1] * r1[..., 2] - r2[..., 2] * r1[..., 1]
    dot = r1[..., 1] * r2[..., 1] + r1[..., 2] * r2[..., 2]
    return np.arctan2(cross, dot)


def knee_flexion_eq15_arccos(r_thigh: np.ndarray, r_shank: np.ndarray) -> np.ndarray:
    """Eq. 15 literally (arccos form); kept to test that the atan2 form equals it."""
    r1 = np.asarray(r_thigh, float)[..., 1:]
    r2 = np.asarray(r_shank, float)[..., 1:]
    c = np.sum(r1 * r2, -1) / (np.linalg.norm(r1, axis=-1) * np.linalg.norm(r2, axis=-1))
    s = np.sign(r2[..., 0] * r1[..., 1] - r2[..., 1] * r1[..., 0])
    return s * np.arccos(np.clip(c, -1.0, 1.0))
