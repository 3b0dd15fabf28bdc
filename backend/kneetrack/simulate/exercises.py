"""Quiet standing, the AA calibration motion, squats and countermovement jumps.

Every motion starts and ends with quiet standing (``gait.margin_s``). Repetitions are built
from C2 pieces (smootherstep, bump, quintic) that start and end at rest, so a repetition
starts from standing and fades back into it.

Squats and jumps keep the measured foot on the ground: the pelvis position is derived from
a fixed ankle through the leg chain, so accelerations are consistent with a planted foot.
Jumps add a heel rise (ankle lifted by the plantar flexion) before take-off and after
landing, and between them a ballistic flight: the pelvis follows p(t) = p_to + v t - g t^2/2
exactly, with v = g * flight_time / 2, so the flight lands where it took off.
"""

from __future__ import annotations

import numpy as np

from kneetrack.simulate.athlete import Athlete
from kneetrack.simulate.gait import margin_s
from kneetrack.simulate.kinematics import (
    GRAVITY_M_S2,
    IMPACT_SCALE,
    Kinematics,
    bump,
    fixed_ankle_pelvis_m,
    quintic,
    ramp_envelope,
    smooth_noise,
    smootherstep,
    standing,
)

REP_CV = 0.04  # repetition-to-repetition variation of durations and amplitudes


def still(t_s: np.ndarray, duration_s: float, athlete: Athlete, rng: np.random.Generator) -> Kinematics:
    """Quiet standing with straight legs (postural sway is added for every motion)."""
    return standing(t_s, athlete)


def _repetition_starts(duration_s: float, period_s: float, rng: np.random.Generator) -> list[tuple[float, float]]:
    m = margin_s(duration_s)
    reps, t = [], m
    while True:
        T = period_s * (1.0 + np.clip(rng.normal(0.0, REP_CV), -0.1, 0.1))
        if t + T > duration_s - m:
            return reps
        reps.append((t, T))
        t += T


def aa(t_s: np.ndarray, duration_s: float, athlete: Athlete, rng: np.random.Generator) -> Kinematics:
    """Straight-leg hip abduction/adduction of the measured leg (0 -> 25-35 deg -> 0)."""
    kin = standing(t_s, athlete)
    ex = athlete.exercise
    reps = _repetition_starts(duration_s, ex.aa_period_s, rng)
    lift = np.zeros_like(t_s)
    abd_deg = np.zeros_like(t_s)
    for t0, T in reps:
        shape = bump((t_s - t0) / T)
        lift += shape
        abd_deg += ex.aa_abduction_deg * (1.0 + np.clip(rng.normal(0.0, REP_CV), -0.1, 0.1)) * shape
    d, lat = np.deg2rad, athlete.lateral_sign
    if reps:
        env = ramp_envelope(t_s, reps[0][0], 0.5, reps[-1][0] + reps[-1][1], 0.5)
    else:
        env = np.zeros_like(t_s)
    kin.hip_rad[:, 1] = d(abd_deg)
    kin.hip_rad[:, 0] = d(2.0) * lift + env * smooth_noise(t_s, rng, d(2.0), 0.1, 0.5, 4)
    kin.hip_rad[:, 2] = env * smooth_noise(t_s, rng, d(1.5), 0.1, 0.5, 4)
    kin.knee_rad = kin.knee_rad + d(rng.uniform(0.5, 1.5)) * lift
    kin.pelvis_rad[:, 1] = -lat * 0.12 * d(abd_deg)  # the lifted side hikes a little
    kin.pelvis_pos_m[:, 0] = -lat * 0.015 * lift  # weight shifts to the standing leg
    kin.events = {"repetitions": [(float(t0), float(t0 + T)) for t0, T in reps]}
    return kin


def _sagittal_from_knee(kin: Kinematics, athlete: Athlete, knee_rad: np.ndarray) -> None:
    """Squat/jump posture from the knee: shank leans forward, trunk (pelvis) tilts forward."""
    ex = athlete.exercise
    dk = knee_rad - np.deg2rad(athlete.standing_knee_deg)
    kin.knee_rad = knee_rad
    kin.pelvis_rad[:, 0] = -ex.trunk_lean_per_knee * dk
    kin.hip_rad[:, 0] = (1.0 - ex.shank_lean_per_knee + ex.trunk_lean_per_knee) * dk


def _squat_profile(t_s: np.ndarray, t0: float, T: float) -> np.ndarray:
    """0 -> 1 -> 0: stand 10 %, descend 40 %, hold 6 %, ascend 36 %, stand 8 % of T."""
    down = smootherstep((t_s - (t0 + 0.10 * T)) / (0.40 * T))
    up = smootherstep((t_s - (t0 + 0.56 * T)) / (0.36 * T))
    return down - up


def squats(t_s: np.ndarray, duration_s: float, athlete: Athlete, rng: np.random.Generator) -> Kinematics:
    kin = standing(t_s, athlete)
    ex = athlete.exercise
    reps = _repetition_starts(duration_s, ex.squat_period_s, rng)
    k0 = np.deg2rad(athlete.standing_knee_deg)
    knee = np.full_like(t_s, k0)
    for t0, T in reps:
        peak = np.deg2rad(ex.squat_knee_deg + np.clip(rng.normal(0.0, 2.0), -4, 4))
        knee += (peak - k0) * _squat_profile(t_s, t0, T)
    _sagittal_from_knee(kin, athlete, knee)
    kin.hip_rad[:, 1] = 0.05 * (knee - k0)  # knees track slightly outwards
    kin.pelvis_pos_m = fixed_ankle_pelvis_m(athlete, kin)
    kin.events = {
        "repetitions": [(float(t0), float(t0 + T)) for t0, T in reps],
        "bottom_s": [float(t0 + 0.53 * T) for t0, T in reps],
    }
    return kin


def _jump_plan(t0: float, T: float, athlete: Athlete, rng: np.random.Generator) -> dict[str, float]:
    ex = athlete.exercise
    jit = lambda: 1.0 + np.clip(rng.normal(0.0, REP_CV), -0.1, 0.1)
    p = {
        "cm": 0.6 * jit(), "push": 0.3 * jit(), "flight": ex.jump_flight_s * jit(),
        "land": 0.3 * jit(), "recover": 0.8 * jit(), "heel_up": 0.13 * jit(),
        "k_cm": np.deg2rad(ex.jump_countermove_knee_deg * jit()),
        "k_land": np.deg2rad(ex.jump_landing_knee_deg * jit()),
        "k_to": np.deg2rad(rng.uniform(5.0, 9.0)), "k_air": np.deg2rad(rng.uniform(1.0, 3.0)),
    }
    rest = T - (p["cm"] + p["push"] + p["flight"] + p["land"] + p["recover"])
    p["t_cm"] = t0 + 0.4 * max(rest, 0.2)
    p["t_to"] = p["t_cm"] + p["cm"] + p["push"]
    p["t_l"] = p["t_to"] + p["flight"]
    p["v_to"] = 0.5 * GRAVITY_M_S2 * p["flight"]
    p["heel_m"] = 0.55 * p["v_to"] * p["heel_up"]
    p["heel_down"] = 1.6 * p["heel_m"] / p["v_to"]
    return p


def _jump_knee(t_s: np.ndarray, p: dict[str, float], k0: float) -> np.ndarray:
    t1 = p["t_cm"] + p["cm"]
    knee = k0 + (p["k_cm"] - k0) * smootherstep((t_s - p["t_cm"]) / p["cm"])
    knee += (p["k_to"] - p["k_cm"]) * smootherstep((t_s - t1) / p["push"])
    knee += p["k_air"] * bump((t_s - p["t_to"]) / p["flight"])
    knee += (p["k_land"] - p["k_to"]) * smootherstep((t_s - p["t_l"]) / p["land"])
    knee += (k0 - p["k_land"]) * smootherstep((t_s - p["t_l"] - p["land"]) / p["recover"])
    return knee - k0


def _heel_rise_m(t_s: np.ndarray, p: dict[str, float]) -> np.ndarray:
    g, v, h = GRAVITY_M_S2, p["v_to"], p["heel_m"]
    up = quintic(t_s, p["t_to"] - p["heel_up"], p["heel_up"], (0.0, 0.0, 0.0), (h, v, -g))
    down = quintic(t_s, p["t_l"], p["heel_down"], (h, -v, -g), (0.0, 0.0, 0.0))
    before = t_s < p["t_to"]
    return np.where(before, up, np.where(t_s >= p["t_l"], down, h))


def jumps(t_s: np.ndarray, duration_s: float, athlete: Athlete, rng: np.random.Generator) -> Kinematics:
    """Countermovement jumps: stand, countermove, push off, ballistic flight, land, stand."""
    kin = standing(t_s, athlete)
    ex = athlete.exercise
    k0 = np.deg2rad(athlete.standing_knee_deg)
    plans = [_jump_plan(t0, T, athlete, rng) for t0, T in _repetition_starts(duration_s, ex.jump_period_s, rng)]
    knee = np.full_like(t_s, k0)
    heel = np.zeros_like(t_s)
    for p in plans:  # each piece is at rest outside its window
        w = (t_s >= p["t_cm"]) & (t_s < p["t_l"] + p["land"] + p["recover"])
        knee[w] += _jump_knee(t_s[w], p, k0)
        w = (t_s >= p["t_to"] - p["heel_up"]) & (t_s < p["t_l"] + p["heel_down"])
        heel[w] += _heel_rise_m(t_s[w], p)
    _sagittal_from_knee(kin, athlete, knee)
    pos = fixed_ankle_pelvis_m(athlete, kin, heel)
    for p in plans:
        pos = _ballistic(pos, t_s, p, athlete, kin)
        kin.impacts.append((p["t_l"], IMPACT_SCALE["jump_landing"], IMPACT_SCALE["jump_landing"]))
    kin.pelvis_pos_m = pos
    kin.events = {
        "repetitions": [(float(p["t_cm"]), float(p["t_l"] + p["land"] + p["recover"])) for p in plans],
        "flight": [(float(p["t_to"]), float(p["t_l"])) for p in plans],
        "take_off_s": [float(p["t_to"]) for p in plans],
        "landing_s": [float(p["t_l"]) for p in plans],
    }
    return kin


def _ballistic(pos: np.ndarray, t_s: np.ndarray, p: dict[str, float], athlete: Athlete, kin: Kinematics) -> np.ndarray:
    """Replace the pelvis path during the flight by the exact free-fall parabola."""
    k_to = np.array([p["k_to"]])
    probe = Kinematics(t_s[:1], np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), k_to)
    _sagittal_from_knee(probe, athlete, k_to)
    start = fixed_ankle_pelvis_m(athlete, probe, np.array([p["heel_m"]]))[0]
    fly = (t_s >= p["t_to"]) & (t_s < p["t_l"])
    tau = t_s[fly] - p["t_to"]
    out = pos.copy()
    out[fly] = start[None, :]
    out[fly, 2] += p["v_to"] * tau - 0.5 * GRAVITY_M_S2 * tau**2
    return out
