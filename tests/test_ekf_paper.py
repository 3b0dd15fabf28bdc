"""The paper's EKF (eqs. 4-10): the compiled block kernel equals a dense 8-state EKF,
and a known rotation integrates to the known angle."""

import numpy as np
import pytest

from kneetrack.estimators.paper.ekf import PaperEkfParams, paper_ekf_kernel, run_paper_ekf


def dense_ekf(acc, gyr, bias, dt, qa, qw, r, p0, phi0, theta0):
    """Textbook 8x8 EKF written straight from eqs. 4-10 (numpy, slow)."""
    n = len(acc)
    x = np.concatenate([acc[0], gyr[0] - bias, [phi0, theta0]])
    P = np.diag([p0] * 6 + [0.0, 0.0])
    Q = np.diag([qa] * 3 + [qw] * 3 + [0.0, 0.0])
    R = r * np.eye(6)
    H = np.hstack([np.eye(6), np.zeros((6, 2))])
    out = np.empty((n, 2))
    out[0] = phi0, theta0
    for k in range(1, n):
        h = dt[k]
        wx, wy = x[3], x[4]
        ph, th = x[6], x[7]
        F = np.eye(8)
        F[6, 3] = h
        F[6, 4] = h * np.tan(th) * np.sin(ph)
        F[6, 6] = 1 + h * np.tan(th) * np.cos(ph) * wy
        F[6, 7] = h * wy * np.sin(ph) / np.cos(th) ** 2
        F[7, 4] = h * np.cos(ph)
        F[7, 6] = -h * np.sin(ph) * wy
        x = x.copy()
        x[6] = ph + h * (wx + np.tan(th) * wy * np.sin(ph))  # eq. 6
        x[7] = th + h * wy * np.cos(ph)  # eq. 7
        P = F @ P @ F.T + Q
        z = np.concatenate([acc[k], gyr[k]])
        hx = np.concatenate([x[:3], x[3:6] + bias])
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (z - hx)
        P = (np.eye(8) - K @ H) @ P
        out[k] = x[6], x[7]
    return out


def test_block_kernel_equals_dense_ekf():
    rng = np.random.default_rng(5)
    n = 400
    acc = rng.standard_normal((n, 3)) + [0, 0, 9.81]
    gyr = np.cumsum(0.05 * rng.standard_normal((n, 3)), axis=0)
    bias = np.array([0.01, -0.02, 0.03])
    dt = np.full(n, 0.005)
    p = PaperEkfParams()
    ref = dense_ekf(acc, gyr, bias, dt, p.sigma_u_acc, p.sigma_u_gyr, p.r, p.p0, 0.1, -0.05)
    roll, pitch, _, _ = paper_ekf_kernel(acc, gyr, bias, dt, p.sigma_u_acc, p.sigma_u_gyr, p.r, p.p0, 0.1, -0.05)
    assert np.allclose(roll, ref[:, 0], atol=1e-10)
    assert np.allclose(pitch, ref[:, 1], atol=1e-10)


def test_constant_roll_rate_integrates_to_known_angle():
    fs, dur, rate = 1000.0, 2.0, np.radians(45.0)
    t = np.arange(int(fs * dur)) / fs
    gyr = np.tile([rate, 0.0, 0.0], (len(t), 1)) + [0.02, -0.01, 0.0]  # plus a bias
    acc = np.tile([0.0, 0.0, 9.81], (len(t), 1))
    roll, pitch = run_paper_ekf(acc, gyr, t, bias_rad_s=np.array([0.02, -0.01, 0.0]))
    assert np.degrees(roll[-1]) == pytest.approx(45.0 * t[-1], abs=0.1)
    assert np.abs(pitch).max() < 1e-9


def test_bias_defaults_to_trial_mean():
    """A cyclic motion with a constant gyro bias: the trial mean removes it."""
    fs = 500.0
    t = np.arange(int(10 * fs)) / fs
    w = np.radians(60) * 2 * np.pi * np.cos(2 * np.pi * t)  # 10 whole cycles
    gyr = np.column_stack([w, np.zeros_like(t), np.zeros_like(t)]) + [0.05, 0, 0]
    roll, _ = run_paper_ekf(np.tile([0, 0, 9.81], (len(t), 1)), gyr, t)
    truth = np.radians(60) * np.sin(2 * np.pi * t)
    assert np.degrees(np.abs(roll - truth)).max() < 1.5
