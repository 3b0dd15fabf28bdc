"""The paper's pipeline (Jakob et al. 2013) on an aligned recording: sections 2.3-2.4.

Deviation (docs/method.md): the sensor signals are rotated into the JCS-aligned segment
frames (C = R_H R_Z for the thigh, R_H R_XY R_Z for the shank) *before* the EKF, so that
the EKF's yaw axis (whose rate eqs. 6-7 set to zero) is the segment's long axis and eqs.
11-15 then give the segment verticals directly in the JCS. This is eqs. 13-14 with the
rotations applied consistently (R_Z R_i R_Z^T instead of R_Z R_i); with a sensor mounted
exactly upright the two are identical. The initial roll/pitch (not stated in the paper)
come from the first 20 ms of the accelerometer.
"""

from __future__ import annotations

import numpy as np

from kneetrack.calibration import Calibration
from kneetrack.estimators.paper.ekf import PaperEkfParams, run_paper_ekf
from kneetrack.knee_angle import knee_flexion_from_verticals, vertical_from_roll_pitch
from kneetrack.recording import Recording
from kneetrack.vocab import Segment


def initial_roll_pitch(acc_aligned_m_s2: np.ndarray, n: int) -> tuple[float, float]:
    """Roll and pitch of R = Rx(phi) Ry(theta) whose R^T z equals the measured vertical."""
    g = acc_aligned_m_s2[:n].mean(axis=0)
    g = g / np.linalg.norm(g)
    phi = float(np.arcsin(np.clip(g[1], -1.0, 1.0)))
    theta = float(np.arctan2(-g[0], g[2]))
    return phi, theta


def knee_angle_paper(trial: Recording, cal: Calibration, ekf: PaperEkfParams | None = None
                     ) -> tuple[np.ndarray, dict]:
    """Knee flexion (deg) of every sample and the health report, with a still + AA calibration."""
    ekf = ekf or PaperEkfParams()
    n0 = max(1, int(0.02 * trial.sampling_rate_hz))
    verticals = []
    for seg, C in ((Segment.THIGH.value, cal.R_jcs_thigh), (Segment.SHANK.value, cal.R_jcs_shank)):
        acc = trial.acc(seg) @ C.T
        gyr = trial.gyr(seg) @ C.T
        phi0, theta0 = initial_roll_pitch(acc, n0)
        roll, pitch = run_paper_ekf(acc, gyr, trial.t_s, ekf, roll0_rad=phi0, pitch0_rad=theta0)
        verticals.append(vertical_from_roll_pitch(roll, pitch))
    eta = knee_flexion_from_verticals(verticals[0], verticals[1])
    health = {"gyro_bias": "trial mean (paper)", "causal": False}
    return np.degrees(eta), health
