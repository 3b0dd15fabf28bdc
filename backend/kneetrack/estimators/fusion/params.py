"""Parameters of the fusion estimator (one frozen object, defaults used everywhere)."""

from __future__ import annotations

from dataclasses import dataclass

from kneetrack.recording import GRAVITY_M_S2


@dataclass(frozen=True)
class FusionParams:
    """Parameters of the fusion estimator (defaults used everywhere unless stated)."""

    tau_acc_s: float = 3.0  # VQF accelerometer time constant
    converging_s: float = 5.0  # health: a filter that started in motion converges this long
    impact_threshold_m_s2: float = 3.0 * GRAVITY_M_S2  # |acc| above: impact
    free_fall_threshold_m_s2: float = 0.3 * GRAVITY_M_S2  # |acc| below: flight / free fall
    min_axis_tilt_sin: float = 0.3  # |flexion axis x vertical| below: angle ill-defined
    initial_bias_sigma_deg_s: float = 0.5  # uncertainty of a gyro bias from a still calibration trial (VQF's biasSigmaInit)
    standing_bias_sigma_deg_s: float = 2.0  # ... of one from the trial's own quiet periods (docs/method.md)
    quiet_start_acc_m_s2: float = 0.5  # first sample within this of gravity ...
    quiet_start_gyr_rad_s: float = 0.1  # ... and turning slower than this: the filter starts at rest
    rest_end_acc_m_s2: float = 1.0  # after a start at rest, the first sample this far from gravity ...
    rest_end_gyr_rad_s: float = 0.3  # ... or turning this fast ends the averaging of the rest
    rest_max_average_s: float = 10.0  # ... and so does this much time
    moving_start_bias_hold_s: float = 10.0  # a start in motion: no motion bias estimation this long
    motion_bias_with_known_bias: bool = True  # VQF's motion bias estimation also when the bias is known
    bias_sigma_motion_deg_s: float = 0.1  # VQF biasSigmaMotion: converged bias uncertainty in motion
    bias_forgetting_time_s: float = 1000.0  # VQF biasForgettingTime (its default: 100)
    bias_clip_deg_s: float = 5.0  # VQF biasClip: largest gyro bias it estimates, per axis (its default: 2) ...
    bias_clip_margin_deg_s: float = 2.0  # ... and at least a known bias's magnitude plus this
    parallel_min_samples: int = 200_000  # packets this long run thigh and shank on two cores
