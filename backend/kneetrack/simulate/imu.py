"""IMU signals from segment poses.

For a sensor with ``R_world_sensor = R_world_segment @ R_skin(t) @ R_segment_sensor`` at
``p = segment_origin + R_world_segment @ (position_m + soft_tissue(t))`` (``R_skin`` the
rotational soft-tissue artefact, identity unless the athlete has one):

* gyroscope = body angular rate in the sensor frame, ``log(R(t-h)^T R(t+h)) / (2 h)``
  (central difference, h <= 0.25 ms), + bias + white noise, clipped at the range;
* accelerometer = ``R_world_sensor^T @ (d2p/dt2 + [0, 0, 9.81])`` with d2p/dt2 the central
  second difference with the same h (an internal grid of >= 4 kHz), + bias + white noise, clipped.

White noise is drawn with the rms given at 1000 Hz scaled by sqrt(rate / 1000) (constant
noise density). Values are point samples of the internal grid (no anti-alias filter).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from kneetrack.simulate.athlete import Athlete, SoftTissue
from kneetrack.simulate.kinematics import GRAVITY_M_S2, Poses

INTERNAL_RATE_MIN_HZ = 4000.0
TISSUE_RISE_S = 0.006  # onset time constant of the soft-tissue oscillation


@dataclass
class SensorTruth:
    """Noise-free signals and the pose of one sensor at the output samples."""

    acc_m_s2: np.ndarray  # (N, 3) specific force, sensor frame
    gyr_rad_s: np.ndarray  # (N, 3) angular rate, sensor frame
    R_world_sensor: np.ndarray  # (N, 3, 3)
    position_m: np.ndarray  # (N, 3)


def oversampling(sampling_rate_hz: float) -> int:
    """Internal grid points per output sample (internal rate >= 4 kHz)."""
    return max(1, int(np.ceil(INTERNAL_RATE_MIN_HZ / sampling_rate_hz - 1e-9)))


def _impact_oscillation(t_s: np.ndarray, impacts: list[tuple[float, float]], tissue: SoftTissue,
                        amplitude: float) -> np.ndarray:
    """(N,) damped oscillations of ``amplitude`` after each impact (t_impact_s, scale). The
    onset is smooth (zero displacement and velocity at impact)."""
    out = np.zeros_like(t_s)
    w = 2.0 * np.pi * tissue.frequency_hz
    span = 30.0 * tissue.decay_s  # e^-30: no step at the cut
    for t_hit, scale in impacts:
        i0, i1 = np.searchsorted(t_s, [t_hit, t_hit + span])
        tau = t_s[i0:i1] - t_hit
        env = (1.0 - np.exp(-tau / TISSUE_RISE_S)) ** 2 * np.exp(-tau / tissue.decay_s)
        out[i0:i1] += scale * amplitude * env * np.sin(w * tau)
    return out


def soft_tissue_m(t_s: np.ndarray, impacts: list[tuple[float, float]], tissue: SoftTissue) -> np.ndarray:
    """(N,) displacement along ``tissue.direction``: damped oscillations after each impact."""
    return _impact_oscillation(t_s, impacts, tissue, tissue.amplitude_m)


def soft_tissue_rotation(t_s: np.ndarray, impacts: list[tuple[float, float]], tissue: SoftTissue,
                         knee_rad: np.ndarray | None) -> np.ndarray | None:
    """(N, 3, 3) rotation of the sensor relative to its bone (segment frame), or None when the
    tissue has no rotational artefact: ``rotation_per_knee`` x knee flexion (``knee_rad`` at
    ``t_s``), plus the wobble about ``wobble_axis`` in phase with the position's oscillation."""
    if not tissue.rotates:
        return None
    rotvec = np.zeros((len(t_s), 3))
    if tissue.rotation_per_knee is not None:
        if knee_rad is None:
            raise ValueError("a soft tissue that turns with the knee needs knee_rad")
        rotvec += np.asarray(knee_rad)[:, None] * tissue.rotation_per_knee[None, :]
    if tissue.wobble_rad:
        rotvec += _impact_oscillation(t_s, impacts, tissue, tissue.wobble_rad)[:, None] * tissue.wobble_axis[None, :]
    return Rotation.from_rotvec(rotvec).as_matrix()


def sensor_truth(t_s: np.ndarray, idx: np.ndarray, R_segment: np.ndarray, origin_m: np.ndarray,
                 athlete: Athlete, segment: str, impacts: list[tuple[float, float]],
                 dt_s: float | None = None, knee_rad: np.ndarray | None = None) -> SensorTruth:
    """Noise-free readings at indices ``idx`` of the (sorted) evaluation times ``t_s``; the
    samples idx-1 and idx+1 must lie ``dt_s`` before and after (default: a uniform grid).
    ``knee_rad`` (knee flexion at ``t_s``) is needed only for a tissue that turns with the knee."""
    mount = athlete.mount(segment)
    tissue = athlete.tissue(segment)
    dt = float(t_s[1] - t_s[0]) if dt_s is None else float(dt_s)
    lever = mount.position_m[None, :] + soft_tissue_m(t_s, impacts, tissue)[:, None] * tissue.direction[None, :]
    p = origin_m + np.einsum("nij,nj->ni", R_segment, lever)
    R_skin = soft_tissue_rotation(t_s, impacts, tissue, knee_rad)
    R_ws = np.matmul(R_segment if R_skin is None else np.matmul(R_segment, R_skin), mount.R_segment_sensor)
    acc_world = (p[idx + 1] - 2.0 * p[idx] + p[idx - 1]) / dt**2
    acc_world[:, 2] += GRAVITY_M_S2
    R_out = R_ws[idx]
    acc = np.einsum("nji,nj->ni", R_out, acc_world)
    rel = np.matmul(np.swapaxes(R_ws[idx - 1], 1, 2), R_ws[idx + 1])
    gyr = Rotation.from_matrix(rel).as_rotvec() / (2.0 * dt)
    return SensorTruth(acc, gyr, R_out, p[idx])


def add_errors(truth: SensorTruth, athlete: Athlete, segment: str, sampling_rate_hz: float,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(acc_m_s2, gyr_rad_s) as the sensor reports them: bias, white noise, range clipping."""
    err = athlete.imu(segment)
    k = np.sqrt(sampling_rate_hz / 1000.0)
    n = len(truth.acc_m_s2)
    acc = truth.acc_m_s2 + err.acc_bias_m_s2 + rng.normal(0.0, err.acc_noise_m_s2 * k, (n, 3))
    gyr = truth.gyr_rad_s + err.gyr_bias_rad_s + rng.normal(0.0, err.gyr_noise_rad_s * k, (n, 3))
    if err.gyr_bias_drift_rad_s2 is not None:  # the bias moves during the trial
        gyr += np.outer(np.arange(n) / sampling_rate_hz, err.gyr_bias_drift_rad_s2)
    return (np.clip(acc, -err.acc_range_m_s2, err.acc_range_m_s2),
            np.clip(gyr, -err.gyr_range_rad_s, err.gyr_range_rad_s))


def sensor_truths(t_s: np.ndarray, idx: np.ndarray, dt_s: float, poses: Poses, athlete: Athlete,
                  impacts: list[tuple[float, float, float]], knee_rad: np.ndarray | None = None) -> dict[str, SensorTruth]:
    """{"thigh"|"shank": SensorTruth} at the samples ``idx`` of the evaluation times ``t_s``."""
    out = {}
    for segment, R, origin, col in (("thigh", poses.R_thigh, poses.hip_m, 1), ("shank", poses.R_shank, poses.knee_m, 2)):
        seg_impacts = [(imp[0], imp[col]) for imp in impacts]
        out[segment] = sensor_truth(t_s, idx, R, origin, athlete, segment, seg_impacts, dt_s, knee_rad)
    return out


def concat_truths(parts: list[SensorTruth]) -> SensorTruth:
    return SensorTruth(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                         ("acc_m_s2", "gyr_rad_s", "R_world_sensor", "position_m")))
