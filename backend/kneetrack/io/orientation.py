"""Accelerometer and gyroscope rebuilt from a sensor's own orientation output, for exports that
hold orientations instead of raw inertial data (Xsens/Movella DOT "Sensor fusion" mode:
quaternion + free acceleration; MT Manager exports with only Quat ticked). Pure numpy.

The rebuilt values are what the sensor would have exported as Gyr and Acc: interval means
(its strapdown integration, kneetrack.io.timing), so the readers move them to their time
stamps like raw Xsens values.
- Gyroscope: sample k is the rotation from orientation k-1 to k, ``conj(q_(k-1)) * q_k``, as a
  rotation vector (the same in the frames of both samples: a rotation leaves its own axis
  unturned) over the interval: the interval's mean body-frame rate.
- Accelerometer: the specific force in the sensor frame, ``R^T (a_free + g e_up)``, with R the
  sensor-to-world rotation halfway through the interval, ``a_free`` the free (gravity-removed)
  acceleration in the world frame and the world z axis up (Xsens' default ENU frame). Without
  free acceleration only gravity is rebuilt (no linear acceleration).
Sample 0 has no interval before it and takes the values of sample 1.

The result carries the sensor's own filter: its inclination errors become ours.
"""

from __future__ import annotations

import numpy as np

from kneetrack.recording import GRAVITY_M_S2


def _conj_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """conj(a) * b for (N, 4) scalar-first quaternions."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    ax, ay, az = -ax, -ay, -az
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=1)


def _rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (N, 3) of unit quaternions (N, 4), the shorter way round (double cover)."""
    q = np.where(q[:, :1] < 0, -q, q)
    s = np.linalg.norm(q[:, 1:], axis=1)
    angle = 2.0 * np.arctan2(s, q[:, 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(s[:, None] > 1e-12, q[:, 1:] * (angle / s)[:, None], 2.0 * q[:, 1:])


def unit_quaternions(q_wxyz: np.ndarray) -> np.ndarray:
    q = np.asarray(q_wxyz, float)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _aligned(q: np.ndarray) -> np.ndarray:
    """Unit quaternions with each sign flipped to the previous one's hemisphere (double cover)."""
    q = unit_quaternions(q).copy()
    flip = np.sum(q[1:] * q[:-1], axis=1) < 0
    sign = np.where(np.concatenate([[False], np.logical_xor.accumulate(flip)]), -1.0, 1.0)
    return q * sign[:, None]


def rates_from_orientations(t_s: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    """Body-frame angular rate (rad/s), (N, 3): sample k the mean over the interval from k-1 to k
    (NaN after a time stamp that does not advance)."""
    t, q = np.asarray(t_s, float), unit_quaternions(q_wxyz)
    n = len(t)
    if n < 2:
        return np.zeros((n, 3))
    dt = np.diff(t)
    dt[~(dt > 0)] = np.nan  # a repeated or backward time stamp: no rate (the reader drops the sample)
    out = np.empty((n, 3))
    out[1:] = _rotvec(_conj_mul(q[:-1], q[1:])) / dt[:, None]
    out[0] = out[1]
    return out


def specific_force_from_orientations(q_wxyz: np.ndarray, free_acc_m_s2: np.ndarray | None = None,
                                     gravity_m_s2: float = GRAVITY_M_S2) -> np.ndarray:
    """Specific force (m/s^2, gravity included) in the sensor frame, (N, 3): R^T (a_free + g z),
    R halfway through each sample's interval."""
    q = _aligned(q_wxyz)
    if len(q) > 1:
        mid = q.copy()
        mid[1:] = q[1:] + q[:-1]
        mid[0] = mid[1]
        q = unit_quaternions(mid)
    w, x, y, z = q.T
    # rows of R^T = columns of R (sensor -> world)
    a_world = np.zeros((len(q), 3)) if free_acc_m_s2 is None else np.asarray(free_acc_m_s2, float).copy()
    a_world[:, 2] += gravity_m_s2
    ax, ay, az = a_world.T
    return np.stack([(1 - 2 * (y * y + z * z)) * ax + 2 * (x * y + w * z) * ay + 2 * (x * z - w * y) * az,
                     2 * (x * y - w * z) * ax + (1 - 2 * (x * x + z * z)) * ay + 2 * (y * z + w * x) * az,
                     2 * (x * z + w * y) * ax + 2 * (y * z - w * x) * ay + (1 - 2 * (x * x + y * y)) * az], axis=1)
