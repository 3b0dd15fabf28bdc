"""Putting the sensors on and taking them off: a logger started while the sensors still lie on
a table, or stopped only after they are back on it.

Loggers are often started before they are strapped on. ``with_table_start`` puts in front of a
trial ``table_s`` of both sensors lying still on a table, on their skin side (the vertical then
points along the outward skin normal at the sensor's place: lateral or anterior), and
``strap_s`` of turning each one smoothly into its pose at the trial's start, with gyro readings
consistent with that turn and the trial's own sensor errors. The knee angle is undefined before
the sensors are on the leg: the truth is NaN there. ``with_table_end`` is the same at the end:
taking them off, then the table.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from kneetrack.recording import GRAVITY_M_S2, Recording
from kneetrack.simulate.athlete import ImuErrors, SensorMount
from kneetrack.simulate.session import SimulatedTrial, _shift_events

_QUIET_SAMPLES = 50  # the trial's first samples (quiet standing) give the on-leg vertical


def skin_normal_sensor(mount: SensorMount) -> np.ndarray:
    """The outward skin normal at the sensor's place, in sensor coordinates."""
    n = np.array([mount.position_m[0], mount.position_m[1], 0.0])
    return mount.R_segment_sensor.T @ (n / np.linalg.norm(n))


def _table_part(quiet_acc_m_s2: np.ndarray, mount: SensorMount, errors: ImuErrors, n_table: int, n_strap: int,
                fs: float, rng: np.random.Generator, at_end: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Table then strapping on (or, ``at_end``, taking off then the table); ``quiet_acc_m_s2``:
    the trial's samples next to it (quiet standing)."""
    up_on_leg = quiet_acc_m_s2.mean(0) - errors.acc_bias_m_s2
    R_leg = Rotation.align_vectors([[0.0, 0.0, 1.0]], [up_on_leg / np.linalg.norm(up_on_leg)])[0]  # sensor -> world
    R_table = (Rotation.from_euler("z", rng.uniform(0.0, 2.0 * np.pi))
               * Rotation.align_vectors([[0.0, 0.0, 1.0]], [skin_normal_sensor(mount)])[0])
    s = 0.5 - 0.5 * np.cos(np.pi * np.arange(1, n_strap + 1) / n_strap)  # ends exactly on the leg pose
    R = Rotation.concatenate([Rotation.concatenate([R_table] * n_table),
                              Slerp([0.0, 1.0], Rotation.concatenate([R_table, R_leg]))(s)])
    if at_end:  # the same path backwards: off the leg, onto the table
        R = Rotation.concatenate([Slerp([0.0, 1.0], Rotation.concatenate([R_leg, R_table]))(s),
                                  Rotation.concatenate([R_table] * n_table)])
    w = (R[:-1].inv() * R[1:]).as_rotvec() * fs  # body rates between samples
    w = np.vstack([w[:1], w])
    noise = np.sqrt(fs / 1000.0)
    acc = (R.inv().apply([0.0, 0.0, GRAVITY_M_S2]) + errors.acc_bias_m_s2
           + errors.acc_noise_m_s2 * noise * rng.standard_normal((len(R), 3)))
    gyr = w + errors.gyr_bias_rad_s + errors.gyr_noise_rad_s * noise * rng.standard_normal((len(R), 3))
    return acc, gyr


def _both_sensors(trial: SimulatedTrial, table_s: float, strap_s: float, seed: int, at_end: bool):
    """-> (thigh (acc, gyr), shank (acc, gyr), samples) of the table part of both sensors."""
    fs = trial.sampling_rate_hz
    n_table, n_strap = int(round(table_s * fs)), int(round(strap_s * fs))
    if n_table < 1 or n_strap < 2:
        raise ValueError("the table and the strapping must each cover at least a couple of samples.")
    rng = np.random.default_rng([int(seed), 4271 if at_end else 4243])
    rec, ath = trial.recording, trial.athlete
    q = slice(-_QUIET_SAMPLES, None) if at_end else slice(None, _QUIET_SAMPLES)
    parts = [_table_part(rec.acc(seg)[q], mount, imu, n_table, n_strap, fs, rng, at_end=at_end)
             for seg, mount, imu in (("thigh", ath.thigh_mount, ath.thigh_imu), ("shank", ath.shank_mount, ath.shank_imu))]
    return parts[0], parts[1], n_table + n_strap


def _joined(trial: SimulatedTrial, t_s: np.ndarray, th, sh, n: int, at_end: bool) -> tuple[Recording, dict]:
    rec = trial.recording

    def cat(extra: np.ndarray, own: np.ndarray) -> np.ndarray:
        return np.vstack([own, extra] if at_end else [extra, own])

    new = Recording(t_s, cat(th[0], rec.thigh_acc_m_s2), cat(th[1], rec.thigh_gyr_rad_s), cat(sh[0], rec.shank_acc_m_s2),
                    cat(sh[1], rec.shank_gyr_rad_s), side=rec.side, meta=rec.meta, check_units=False)
    nan = np.full(n, np.nan)
    truths = {k: np.concatenate([getattr(trial, k), nan] if at_end else [nan, getattr(trial, k)])
              for k in ("knee_flexion_deg", "hip_flexion_deg")}
    return new, truths


def with_table_start(trial: SimulatedTrial, table_s: float = 4.0, strap_s: float = 2.0, seed: int = 0) -> SimulatedTrial:
    """``trial`` with ``table_s`` on a table and ``strap_s`` of strapping the sensors on in front
    (times shifted; truth NaN before the trial; ``segments`` gain "table" and "strapping")."""
    th, sh, n = _both_sensors(trial, table_s, strap_s, seed, at_end=False)
    dt, t0 = n / trial.sampling_rate_hz, float(trial.t_s[0])
    new, truths = _joined(trial, np.concatenate([t0 + np.arange(n) / trial.sampling_rate_hz, trial.t_s + dt]),
                          th, sh, n, at_end=False)
    segments = [("table", t0, t0 + table_s), ("strapping", t0 + table_s, t0 + dt)]
    segments += [(label, a + dt, b + dt) for label, a, b in trial.segments]
    return replace(trial, recording=new, t_s=new.t_s, **truths, events=_shift_events(trial.events, dt),
                   segments=segments, extras={})


def with_table_end(trial: SimulatedTrial, table_s: float = 4.0, unstrap_s: float = 2.0, seed: int = 0) -> SimulatedTrial:
    """``trial`` followed by ``unstrap_s`` of taking the sensors off and ``table_s`` on a table
    (the logger stopped later; truth NaN after the trial; ``segments`` gain "unstrapping", "table")."""
    th, sh, n = _both_sensors(trial, table_s, unstrap_s, seed, at_end=True)
    fs, t1 = trial.sampling_rate_hz, float(trial.t_s[-1])
    new, truths = _joined(trial, np.concatenate([trial.t_s, t1 + np.arange(1, n + 1) / fs]), th, sh, n, at_end=True)
    t_off = t1 + 1.0 / fs
    segments = list(trial.segments) + [("unstrapping", t_off, t_off + unstrap_s),
                                       ("table", t_off + unstrap_s, float(new.t_s[-1]))]
    return replace(trial, recording=new, t_s=new.t_s, **truths, segments=segments, extras={})
