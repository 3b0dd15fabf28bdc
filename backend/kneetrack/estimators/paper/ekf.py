"""The extended Kalman filter of Jakob et al. 2013, section 2.3 (eqs. 4-10).

State (eq. 4): x = (a_x, a_y, a_z, w_x, w_y, w_z, phi, theta). Process (eqs. 5-7): a and w
are random walks; roll phi and pitch theta integrate the angular-rate states with the yaw
rate set to zero (w_psi = 0):

    phi_k   = phi_{k-1}   + dt (w_x + tan(theta) w_y sin(phi))      (6)
    theta_k = theta_{k-1} + dt (w_y cos(phi))                        (7)

Measurement (eq. 8): z = (a, w + b) + v, with the gyro bias b the trial mean of the gyro.
Noise (eqs. 9-10): Q = diag(s_a I3, s_w I3, 0, 0), R = r I6.

Units: Q and R share the units of the measurements (the acc block in (m/s^2)^2, the gyro
block in (rad/s)^2 per sample). Only the ratios s_a/r and s_w/r change the estimates (the
gain of a random-walk Kalman filter depends on q/r alone), so the published values
s_a = 100, s_w = 1100, r = 1000 carry over unchanged to any unit system.

Implementation: the 8-state EKF is exact but block-structured. The angles enter neither
the measurement nor the acceleration block, and w_z does not enter eqs. 6-7, so with a
block-diagonal initial covariance P stays block-diagonal: three scalar filters for a, a
scalar filter for w_z and a coupled 4-state filter (w_x, w_y, phi, theta) with a 2-D
measurement. The compiled kernel runs these blocks, which is the same arithmetic as the
dense 8x8 filter (tests/test_ekf_paper.py checks it against a dense numpy version).
"""

from __future__ import annotations

import numba
import numpy as np

from kneetrack.estimators.paper.params import PaperEkfParams


@numba.njit(cache=True, fastmath=False, nogil=True)
def paper_ekf_kernel(acc, gyr, bias, dt, q_a, q_w, r, p0, phi0, theta0):  # pragma: no cover - compiled
    """Run the paper's EKF over N samples.

    acc (N,3) m/s^2, gyr (N,3) rad/s, bias (3,) rad/s, dt (N,) s (dt[0] unused).
    Returns roll (N,), pitch (N,) in rad and the filtered acceleration and angular rate (N,3).
    """
    n = acc.shape[0]
    roll = np.empty(n)
    pitch = np.empty(n)
    acc_f = np.empty((n, 3))
    w_f = np.empty((n, 3))
    # scalar blocks: a_x, a_y, a_z, w_z
    xa0, xa1, xa2 = acc[0, 0], acc[0, 1], acc[0, 2]
    pa0 = p0
    pa1 = p0
    pa2 = p0
    xwz = gyr[0, 2] - bias[2]
    pwz = p0
    # coupled block state s = (w_x, w_y, phi, theta) and its covariance P (4x4)
    s0 = gyr[0, 0] - bias[0]
    s1 = gyr[0, 1] - bias[1]
    s2 = phi0
    s3 = theta0
    P = np.zeros((4, 4))
    P[0, 0] = p0
    P[1, 1] = p0
    F = np.eye(4)
    T = np.empty((4, 4))
    Pm = np.empty((4, 4))
    K = np.empty((4, 2))
    roll[0] = s2
    pitch[0] = s3
    acc_f[0, 0], acc_f[0, 1], acc_f[0, 2] = xa0, xa1, xa2
    w_f[0, 0], w_f[0, 1], w_f[0, 2] = s0, s1, xwz
    for k in range(1, n):
        h = dt[k]
        # ---- acceleration and w_z blocks: identity dynamics, direct measurement
        pa0 += q_a
        g = pa0 / (pa0 + r)
        xa0 += g * (acc[k, 0] - xa0)
        pa0 *= 1.0 - g
        pa1 += q_a
        g = pa1 / (pa1 + r)
        xa1 += g * (acc[k, 1] - xa1)
        pa1 *= 1.0 - g
        pa2 += q_a
        g = pa2 / (pa2 + r)
        xa2 += g * (acc[k, 2] - xa2)
        pa2 *= 1.0 - g
        pwz += q_w
        g = pwz / (pwz + r)
        xwz += g * (gyr[k, 2] - bias[2] - xwz)
        pwz *= 1.0 - g
        # ---- coupled block: predict with eqs. 6-7 and their Jacobian
        sp, cp = np.sin(s2), np.cos(s2)
        tt = np.tan(s3)
        ct = np.cos(s3)
        F[2, 0] = h
        F[2, 1] = h * tt * sp
        F[2, 2] = 1.0 + h * tt * cp * s1
        F[2, 3] = h * s1 * sp / (ct * ct)
        F[3, 1] = h * cp
        F[3, 2] = -h * sp * s1
        F[3, 3] = 1.0
        n2 = s2 + h * (s0 + tt * s1 * sp)
        n3 = s3 + h * (s1 * cp)
        s2 = n2
        s3 = n3
        # Pm = F P F^T + Q
        for i in range(4):
            for j in range(4):
                acc_ij = 0.0
                for m in range(4):
                    acc_ij += F[i, m] * P[m, j]
                T[i, j] = acc_ij
        for i in range(4):
            for j in range(4):
                acc_ij = 0.0
                for m in range(4):
                    acc_ij += T[i, m] * F[j, m]
                Pm[i, j] = acc_ij
        Pm[0, 0] += q_w
        Pm[1, 1] += q_w
        # ---- update with the gyro x, y measurement: S = Pm[:2,:2] + r I
        a11 = Pm[0, 0] + r
        a12 = Pm[0, 1]
        a21 = Pm[1, 0]
        a22 = Pm[1, 1] + r
        det = a11 * a22 - a12 * a21
        i11 = a22 / det
        i12 = -a12 / det
        i21 = -a21 / det
        i22 = a11 / det
        for i in range(4):
            K[i, 0] = Pm[i, 0] * i11 + Pm[i, 1] * i21
            K[i, 1] = Pm[i, 0] * i12 + Pm[i, 1] * i22
        y0 = gyr[k, 0] - bias[0] - s0
        y1 = gyr[k, 1] - bias[1] - s1
        s0 += K[0, 0] * y0 + K[0, 1] * y1
        s1 += K[1, 0] * y0 + K[1, 1] * y1
        s2 += K[2, 0] * y0 + K[2, 1] * y1
        s3 += K[3, 0] * y0 + K[3, 1] * y1
        # P = (I - K H) Pm, H = [I2 0]
        for i in range(4):
            for j in range(4):
                P[i, j] = Pm[i, j] - K[i, 0] * Pm[0, j] - K[i, 1] * Pm[1, j]
        roll[k] = s2
        pitch[k] = s3
        acc_f[k, 0], acc_f[k, 1], acc_f[k, 2] = xa0, xa1, xa2
        w_f[k, 0], w_f[k, 1], w_f[k, 2] = s0, s1, xwz
    return roll, pitch, acc_f, w_f


def run_paper_ekf(acc_m_s2: np.ndarray, gyr_rad_s: np.ndarray, t_s: np.ndarray,
                  params: PaperEkfParams | None = None, bias_rad_s: np.ndarray | None = None,
                  roll0_rad: float = 0.0, pitch0_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (rad) of one segment from its (aligned) acc and gyro.

    The bias defaults to the trial mean of the gyro, as in the paper; the parameters to the paper's.
    """
    params = params or PaperEkfParams()
    acc = np.ascontiguousarray(acc_m_s2, dtype=np.float64)
    gyr = np.ascontiguousarray(gyr_rad_s, dtype=np.float64)
    bias = gyr.mean(axis=0) if bias_rad_s is None else np.asarray(bias_rad_s, dtype=np.float64)
    dt = np.empty(len(t_s))
    dt[1:] = np.diff(t_s)
    dt[0] = dt[1] if len(t_s) > 1 else 0.0
    roll, pitch, _, _ = paper_ekf_kernel(
        acc, gyr, bias, dt, params.sigma_u_acc, params.sigma_u_gyr, params.r, params.p0,
        float(roll0_rad), float(pitch0_rad),
    )
    return roll, pitch
