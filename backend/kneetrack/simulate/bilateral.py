"""Bilateral sessions: four sensors (both thighs and shanks) with the true angle of both knees.

The two legs share the athlete's body and gait (one draw of ``random_athlete``), and carry their
own sensors (mounting misalignment, biases, noise drawn independently). In gait the right leg
runs the same strides as the left half a stride later (the right initial contact near 50 % of the
left cycle, as in walking and running); squats, jumps and the still standing are done with both
legs together; the AA rotation is done by each leg in turn (left first, the other leg standing).

A limp: the involved leg's knee flexes ``limp_swing_deg`` less at its swing peak, in every gait
(knee_swing_peak_deg lowered), the rest of its motion unchanged; with ``limp_depth_deg`` (0 by
default: squats and jumps symmetric) that knee also squats ``limp_depth_deg`` shallower
(squat_knee_deg) and bends that much less on landing (jump_landing_knee_deg), as an operated knee
unloaded onto the other leg does. Pure numpy, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from kneetrack.bilateral import LEGS, BilateralRecording
from kneetrack.errors import InputError
from kneetrack.simulate.athlete import Athlete, random_athlete
from kneetrack.simulate.session import DEFAULT_DURATIONS_S, MOTIONS, SimulatedTrial, _check_args, _check_seed, _render

GAITS = ("walking", "jogging", "running")
_SENSOR_SEED_OFFSET = 1_000_003  # the left leg's sensors come from another draw than the right leg's
_NOISE_SEED_OFFSET = {"left": 0, "right": 500_009}
_EDGE_S = 0.25  # standing before the leading leg's trial and after the trailing one's


@dataclass(frozen=True, eq=False)
class BilateralTrial:
    """A simulated bilateral recording and the truth of both knees.

    recording: the four sensors (BilateralRecording); t_s: its time stamps.
    knee_flexion_deg: {"left": (N,), "right": (N,)} true knee angles.
    events: {"left": {...}, "right": {...}} each leg's events (kneetrack.simulate.SimulatedTrial).
    limp: {"side", "swing_deg"} or None.
    """

    recording: BilateralRecording
    t_s: np.ndarray
    knee_flexion_deg: dict[str, np.ndarray]
    motion: str
    athletes: dict[str, Athlete]
    events: dict[str, dict[str, Any]]
    limp: dict[str, Any] | None = None
    seed: int = 0
    sampling_rate_hz: float = 1000.0
    legs: dict[str, SimulatedTrial] = field(default_factory=dict)


def bilateral_athletes(seed: int, mounting: str = "default", limp_side: str | None = None,
                       limp_swing_deg: float = 15.0, limp_depth_deg: float = 0.0) -> dict[str, Athlete]:
    """{"left": Athlete, "right": Athlete}: one body and gait, each leg's own sensors; with
    ``limp_side``, that leg's swing peak ``limp_swing_deg`` lower in every gait, and its squat depth
    and landing flexion ``limp_depth_deg`` lower."""
    seed = _check_seed(seed)
    if limp_side not in (None, *LEGS):
        raise InputError(f"the limping leg is 'left' or 'right', got {limp_side!r}.")
    if limp_side and not 0 < limp_swing_deg < 40:
        raise InputError(f"the limp's loss of swing flexion must be between 0 and 40 deg, got {limp_swing_deg}.")
    if not 0 <= limp_depth_deg < 35:
        raise InputError(f"the limp's loss of squat depth must be between 0 and 35 deg, got {limp_depth_deg}.")
    if limp_depth_deg and not limp_side:
        raise InputError("a loss of squat depth needs the limping leg (limp_side 'left' or 'right').")
    right = random_athlete(seed, "right", mounting)  # type: ignore[arg-type]
    left = random_athlete(seed, "left", mounting)  # type: ignore[arg-type]
    sensors = random_athlete(seed + _SENSOR_SEED_OFFSET, "left", mounting)  # type: ignore[arg-type]
    left = replace(left, thigh_mount=sensors.thigh_mount, shank_mount=sensors.shank_mount,
                   thigh_imu=sensors.thigh_imu, shank_imu=sensors.shank_imu)
    athletes = {"left": left, "right": right}
    if limp_side:
        a = athletes[limp_side]
        gaits = {k: replace(g, knee_swing_peak_deg=g.knee_swing_peak_deg - limp_swing_deg) for k, g in a.gaits.items()}
        extra = dict(a.extra, limp_swing_deg=float(limp_swing_deg))
        ex = a.exercise
        if limp_depth_deg:
            ex = replace(ex, squat_knee_deg=ex.squat_knee_deg - limp_depth_deg,
                         jump_landing_knee_deg=ex.jump_landing_knee_deg - limp_depth_deg)
            extra["limp_depth_deg"] = float(limp_depth_deg)
        athletes[limp_side] = replace(a, gaits=gaits, exercise=ex, extra=extra)
    return athletes


def limp_info(side: str | None, swing_deg: float, depth_deg: float = 0.0) -> dict[str, Any] | None:
    """The trial's ``limp`` ({"side", "swing_deg"} and "depth_deg" when the squats are shallower too)."""
    if not side:
        return None
    return {"side": side, "swing_deg": float(swing_deg)} | ({"depth_deg": float(depth_deg)} if depth_deg else {})


def _parts(motion: str, duration_s: float, athletes: dict[str, Athlete]) -> dict[str, list[tuple[str, str, float]]]:
    if motion in GAITS:
        half = 0.5 * athletes["left"].gaits[motion].stride_s
        return {"left": [("standing", "standing", _EDGE_S), (motion, motion, duration_s),
                         ("standing", "standing", half + _EDGE_S)],
                "right": [("standing", "standing", _EDGE_S + half), (motion, motion, duration_s),
                          ("standing", "standing", _EDGE_S)]}
    if motion == "aa":  # each leg in turn, left first
        return {"left": [("aa", "aa", duration_s), ("standing", "standing", duration_s)],
                "right": [("standing", "standing", duration_s), ("aa", "aa", duration_s)]}
    return {leg: [(motion, motion, duration_s)] for leg in LEGS}


def simulate_bilateral_trial(motion: str, duration_s: float, sampling_rate_hz: float = 1000.0,
                             athletes: dict[str, Athlete] | None = None, seed: int = 0,
                             limp: dict[str, Any] | None = None) -> BilateralTrial:
    """One bilateral trial of ``motion`` (see the module doc). In gait the trial is half a stride
    (plus 0.5 s) longer than ``duration_s``; the AA trial is twice ``duration_s`` (each leg's AA)."""
    if motion not in MOTIONS:
        raise InputError(f"unknown motion {motion!r} for both legs; choose one of {', '.join(MOTIONS)}.")
    _check_args(duration_s, sampling_rate_hz)
    seed = _check_seed(seed)
    athletes = athletes or bilateral_athletes(seed)
    parts = _parts(motion, float(duration_s), athletes)
    legs = {leg: _render(parts[leg], athletes[leg], seed, sampling_rate_hz, 0.0,
                         noise_seed=seed + _NOISE_SEED_OFFSET[leg]) for leg in LEGS}
    rec = {leg: legs[leg].recording for leg in LEGS}
    n = min(len(rec["left"]), len(rec["right"]))
    sensors = {f"{leg}_{seg}": (rec[leg].acc(seg)[:n], rec[leg].gyr(seg)[:n]) for leg in LEGS for seg in ("thigh", "shank")}
    meta = {"source": f"simulated bilateral {motion} (seed {seed})", "simulated": True, "motion": motion,
            "seed": seed, "sampling_rate_hz": float(sampling_rate_hz), "limp": limp}
    recording = BilateralRecording.from_arrays(rec["left"].t_s[:n], sensors, meta)
    return BilateralTrial(
        recording=recording, t_s=recording.t_s,
        knee_flexion_deg={leg: legs[leg].knee_flexion_deg[:n] for leg in LEGS},
        motion=motion, athletes=athletes, events={leg: legs[leg].events for leg in LEGS}, limp=limp,
        seed=seed, sampling_rate_hz=float(sampling_rate_hz), legs=legs)


def simulate_bilateral_session(seed: int = 0, sampling_rate_hz: float = 1000.0, *, limp_side: str | None = None,
                               limp_swing_deg: float = 15.0, limp_depth_deg: float = 0.0, mounting: str = "default",
                               durations: dict[str, float] | None = None,
                               motions: tuple[str, ...] = MOTIONS) -> dict[str, BilateralTrial]:
    """motion -> BilateralTrial for ``motions`` (still 10 s, each leg's AA 20 s, the others 30 s
    unless ``durations`` says otherwise), of one athlete (a limp on ``limp_side``, if given)."""
    athletes = bilateral_athletes(seed, mounting, limp_side, limp_swing_deg, limp_depth_deg)
    limp = limp_info(limp_side, limp_swing_deg, limp_depth_deg)
    durs = dict(DEFAULT_DURATIONS_S) | dict(durations or {})
    return {m: simulate_bilateral_trial(m, durs[m], sampling_rate_hz, athletes, seed, limp) for m in motions}
