"""Physically consistent thigh/shank IMU signals with the true knee flexion angle.

Quick use::

    from kneetrack.simulate import simulate_trial, random_athlete
    trial = simulate_trial("walking", 30.0, sampling_rate_hz=1000.0, athlete=random_athlete(3), seed=1)
    trial.recording            # kneetrack.Recording (IMU data)
    trial.knee_flexion_deg     # (N,) truth
    trial.events["initial_contact_s"]

Harder athletes: ``with_gyro_bias_drift`` (biases that moved since the calibration trials) and
``with_soft_tissue_rotation`` (sensors that turn on the skin with the knee and wobble after foot
strikes; the truth stays the bones' angle).

Modules: ``athlete`` (random athletes, mounting, IMU errors), ``kinematics`` (conventions,
forward kinematics), ``gait`` (walking/jogging/running), ``exercises`` (still, AA, squats,
jumps), ``drills`` (figures of eight, high knees, jumping jacks, side hops), ``imu`` (sensor signals), ``session`` (trials, sessions, continuous recordings),
``donning`` (a logger started with the sensors still on a table, or stopped after they are back on it),
``interval_means`` (a recording as an Xsens-like device exports it: interval means at a lower rate).
Pure numpy/scipy, no I/O.
"""

from kneetrack.simulate.athlete import (
                                       Athlete,
                                       ImuErrors,
                                       SensorMount,
                                       SoftTissue,
                                       random_athlete,
                                       with_gyro_bias_drift,
                                       with_soft_tissue_rotation,
)
from kneetrack.simulate.donning import with_table_end, with_table_start
from kneetrack.simulate.interval_means import as_interval_means
from kneetrack.simulate.session import (
                                       CONTINUOUS_MOTIONS,
                                       DEFAULT_DURATIONS_S,
                                       DRILLS,
                                       MOTIONS,
                                       SimulatedTrial,
                                       simulate_continuous,
                                       simulate_session,
                                       simulate_trial,
)

__all__ = [
    "Athlete", "ImuErrors", "SensorMount", "SoftTissue", "random_athlete", "with_gyro_bias_drift",
    "with_soft_tissue_rotation", "with_table_start", "with_table_end", "SimulatedTrial", "simulate_trial",
    "simulate_session", "simulate_continuous", "MOTIONS", "DEFAULT_DURATIONS_S", "CONTINUOUS_MOTIONS",
    "DRILLS", "as_interval_means",
]
