"""Simulated trials, sessions and continuous recordings with ground truth.

A trial is made of one or more *parts* (a motion over a time range). The kinematics of
all parts are evaluated at every output sample and at its two neighbours on an internal
grid of >= 4 kHz (a multiple of the output rate), postural sway is added over the whole
recording, and the IMU signals are derived from the resulting poses by central differences
in one pass, so part boundaries are as smooth as the motions themselves
(each part starts and ends in quiet standing).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from kneetrack.errors import InputError
from kneetrack.recording import Recording
from kneetrack.simulate import drills, exercises, gait
from kneetrack.simulate.athlete import Athlete, random_athlete
from kneetrack.simulate.imu import add_errors, concat_truths, oversampling, sensor_truths
from kneetrack.simulate.kinematics import Kinematics, add_postural_sway, forward_kinematics

MOTIONS = ("still", "aa", "walking", "jogging", "running", "squats", "jumps")
DEFAULT_DURATIONS_S = {"still": 10.0, "aa": 20.0, "walking": 30.0, "jogging": 30.0, "running": 30.0,
                       "squats": 30.0, "jumps": 30.0}
CONTINUOUS_MOTIONS = ("walking", "jogging", "running", "squats", "jumps")
DRILLS = drills.DRILLS  # single trials beyond the session's motions (simulate_trial, --motion)
MAX_RATE_HZ = 20000.0
MAX_OUTPUT_SAMPLES = 20_000_000  # ~2.5 GB of kinematics; beyond that, split the trial
CHUNK_SAMPLES = 50_000  # output samples per pass of forward kinematics + IMU

Generator = Callable[[np.ndarray, float, Athlete, np.random.Generator], Kinematics]


def _generator(motion: str) -> Generator:
    if motion in ("walking", "jogging", "running"):
        return lambda t, d, a, r: gait.gait(motion, t, d, a, r)
    if motion in DRILLS:
        return drills.GENERATORS[motion]
    return {"still": exercises.still, "aa": exercises.aa, "squats": exercises.squats,
            "jumps": exercises.jumps, "standing": exercises.still}[motion]


@dataclass(frozen=True, eq=False)
class SimulatedTrial:
    """A simulated recording and its ground truth.

    recording: the IMU data (kneetrack.Recording, side of the athlete).
    t_s: (N,) sample times (same as recording.t_s).
    knee_flexion_deg, hip_flexion_deg: (N,) true joint angles.
    events: e.g. ``initial_contact_s``, ``toe_off_s``, ``steady_cycles`` [(t0, t1)] (gait),
        ``repetitions`` [(t0, t1)] (aa, squats, jumps), ``flight`` [(t0, t1)], ``take_off_s``,
        ``landing_s`` (jumps); all in recording time. In a continuous recording the lists of
        all parts are merged in time order (select a part's events with ``segments``).
    segments: [(label, t0_s, t1_s)] the true time range of each part.
    """

    recording: Recording
    t_s: np.ndarray
    knee_flexion_deg: np.ndarray
    hip_flexion_deg: np.ndarray
    motion: str
    athlete: Athlete
    events: dict[str, Any]
    segments: list[tuple[str, float, float]]
    seed: int = 0
    sampling_rate_hz: float = 1000.0
    extras: dict[str, Any] = field(default_factory=dict)


def _check_args(duration_s: float, sampling_rate_hz: float) -> None:
    for name, val in (("duration_s", duration_s), ("sampling_rate_hz", sampling_rate_hz)):
        if not isinstance(val, (int, float, np.floating, np.integer)) or not np.isfinite(val) or val <= 0:
            raise InputError(f"{name} must be a positive number, got {val!r}.")
    if sampling_rate_hz > MAX_RATE_HZ:
        raise InputError(f"sampling_rate_hz {sampling_rate_hz:g} is above {MAX_RATE_HZ:g} Hz; choose a lower rate.")
    if round(duration_s * sampling_rate_hz) < 2:
        raise InputError(
            f"{duration_s:g} s at {sampling_rate_hz:g} Hz is fewer than 2 samples; give a longer duration."
        )


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}.")
    return int(seed)


def _check_motion(motion: str) -> None:
    if motion not in MOTIONS + DRILLS:
        raise InputError(f"unknown motion {motion!r}; choose one of {', '.join(MOTIONS + DRILLS)}.")


def _shift_events(events: dict[str, Any], dt: float) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, items in events.items():
        out[key] = [tuple(x + dt for x in it) if isinstance(it, tuple) else it + dt for it in items]
    return out


def _motion_code(motion: str) -> int:
    """Seeds each part's random streams: the session's motions 0-6, standing 7, drills 8 on."""
    if motion in MOTIONS:
        return MOTIONS.index(motion)
    return len(MOTIONS) + 1 + DRILLS.index(motion) if motion in DRILLS else len(MOTIONS)


def _evaluation_times(n_out: int, fs: float) -> tuple[np.ndarray, float]:
    """(3 n_out,) times relative to the first sample: each output sample t with its neighbours
    t -+ h, h = 1 / (k fs) <= 0.25 ms, so derivatives are those of a >= 4 kHz grid."""
    h_s = 1.0 / (oversampling(fs) * fs)
    return (np.arange(n_out)[:, None] / fs + np.array([-h_s, 0.0, h_s])[None, :]).ravel(), h_s


def _kinematics(parts: Sequence[tuple[str, str, float]], t_rel: np.ndarray, athlete: Athlete, seed: int,
                t0_s: float) -> tuple[Kinematics, dict[str, Any]]:
    """Every part's kinematics on its share of the evaluation times, plus postural sway."""
    n = len(t_rel)
    bounds = np.cumsum([0.0] + [p[2] for p in parts])
    which = np.searchsorted(bounds[1:-1], t_rel, side="right")
    kin = Kinematics(t_rel + t0_s, np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n))
    events: dict[str, Any] = {}
    for i, (_, motion, dur) in enumerate(parts):
        sel = which == i
        rng = np.random.default_rng([seed, i, _motion_code(motion)])
        part = _generator(motion)(t_rel[sel] - bounds[i], dur, athlete, rng)
        kin.pelvis_pos_m[sel], kin.pelvis_rad[sel] = part.pelvis_pos_m, part.pelvis_rad
        kin.hip_rad[sel], kin.knee_rad[sel] = part.hip_rad, part.knee_rad
        shift = t0_s + bounds[i]
        kin.impacts.extend((t + shift, a, b) for t, a, b in part.impacts)
        for key, items in _shift_events(part.events, shift).items():
            events.setdefault(key, []).extend(items)
    add_postural_sway(kin, kin.t_s, np.random.default_rng([seed, 1000, _motion_code(parts[0][1])]))
    return kin, events


def _render(parts: Sequence[tuple[str, str, float]], athlete: Athlete, seed: int, sampling_rate_hz: float,
            t0_s: float, keep_truth: bool = False, noise_seed: int | None = None) -> SimulatedTrial:
    """Simulate consecutive parts (label, motion, duration_s) as one recording; ``noise_seed`` (default
    ``seed``) seeds the sensor noise alone (the two legs of one bilateral trial share ``seed``, their motion's
    random draws, and differ in it)."""
    fs = float(sampling_rate_hz)
    total_s = float(sum(p[2] for p in parts))
    n_out = int(round(total_s * fs))
    if n_out > MAX_OUTPUT_SAMPLES:
        raise InputError(f"{total_s:g} s at {fs:g} Hz is too long to simulate at once; split it into shorter trials.")
    t_rel, h_s = _evaluation_times(n_out, fs)
    kin, events = _kinematics(parts, t_rel, athlete, seed, t0_s)
    truths, poses = _sensor_truths_in_chunks(kin, athlete, h_s, keep_truth)
    noise_rng = np.random.default_rng([seed if noise_seed is None else int(noise_seed), 2000, _motion_code(parts[0][1])])
    signals = {seg: add_errors(truths[seg], athlete, seg, fs, noise_rng) for seg in ("thigh", "shank")}

    motion = parts[0][1] if len(parts) == 1 else "continuous"
    bounds = t0_s + np.cumsum([0.0] + [p[2] for p in parts])
    segments = [(label, float(bounds[i]), float(bounds[i + 1])) for i, (label, _, _) in enumerate(parts)]
    meta = {"source": f"simulated {motion} (seed {seed})", "simulated": True, "motion": motion, "seed": int(seed),
            "sampling_rate_hz": fs, "athlete": athlete.summary(), "segments": [list(s) for s in segments]}
    rec = Recording(
        t_s=t0_s + np.arange(n_out) / fs,
        thigh_acc_m_s2=signals["thigh"][0], thigh_gyr_rad_s=signals["thigh"][1],
        shank_acc_m_s2=signals["shank"][0], shank_gyr_rad_s=signals["shank"][1],
        side=athlete.side, meta=meta,
    )
    extras: dict[str, Any] = {}
    if keep_truth:
        extras = {"thigh_truth": truths["thigh"], "shank_truth": truths["shank"], "poses_at_samples": poses}
    idx = 1 + 3 * np.arange(n_out)
    return SimulatedTrial(
        recording=rec, t_s=rec.t_s,
        knee_flexion_deg=_readonly(np.rad2deg(kin.knee_rad[idx])),
        hip_flexion_deg=_readonly(np.rad2deg(kin.hip_rad[idx, 0])),
        motion=motion, athlete=athlete, events=events, segments=segments,
        seed=int(seed), sampling_rate_hz=fs, extras=extras,
    )


def _sensor_truths_in_chunks(kin: Kinematics, athlete: Athlete, h_s: float, keep_poses: bool):
    """Forward kinematics and noise-free sensor signals, CHUNK_SAMPLES output samples at a
    time (bounded memory). Returns ({segment: SensorTruth}, {pose name: (N, ...) at samples})."""
    n_out = len(kin.t_s) // 3
    parts: dict[str, list] = {"thigh": [], "shank": []}
    pose_parts: dict[str, list] = {}
    for j0 in range(0, n_out, CHUNK_SAMPLES):
        j1 = min(n_out, j0 + CHUNK_SAMPLES)
        sl = slice(3 * j0, 3 * j1)
        sub = Kinematics(kin.t_s[sl], kin.pelvis_pos_m[sl], kin.pelvis_rad[sl], kin.hip_rad[sl], kin.knee_rad[sl])
        poses = forward_kinematics(athlete, sub)
        idx = 1 + 3 * np.arange(j1 - j0)
        for seg, truth in sensor_truths(sub.t_s, idx, h_s, poses, athlete, kin.impacts, sub.knee_rad).items():
            parts[seg].append(truth)
        if keep_poses:
            for name in vars(poses):
                pose_parts.setdefault(name, []).append(getattr(poses, name)[idx])
    truths = {seg: concat_truths(p) for seg, p in parts.items()}
    return truths, {name: np.concatenate(p) for name, p in pose_parts.items()}


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def simulate_trial(motion: str, duration_s: float, sampling_rate_hz: float = 1000.0, athlete: Athlete | None = None,
                   seed: int = 0, t0_s: float = 0.0, keep_truth: bool = False) -> SimulatedTrial:
    """Simulate one trial of ``motion`` ("still", "aa", "walking", "jogging", "running",
    "squats", "jumps", or one of the ``DRILLS``: "figure_eight", "high_knees", "jumping_jacks",
    "side_hops") lasting ``duration_s`` (the whole trial, including ~1 s of quiet
    standing at each end). ``athlete`` defaults to ``random_athlete(seed)``. Deterministic
    for a given (motion, duration, rate, athlete, seed). ``keep_truth`` adds the noise-free
    signals and poses to ``extras`` (for tests)."""
    _check_motion(motion)
    _check_args(duration_s, sampling_rate_hz)
    seed = _check_seed(seed)
    if athlete is None:
        athlete = random_athlete(seed)
    return _render([(motion, motion, float(duration_s))], athlete, int(seed), sampling_rate_hz, float(t0_s), keep_truth)


def simulate_session(athlete: Athlete | None = None, seed: int = 0, durations: dict[str, float] | None = None,
                     sampling_rate_hz: float = 1000.0) -> dict[str, SimulatedTrial]:
    """All seven motions of one athlete: motion -> SimulatedTrial (still 10 s, aa 20 s,
    the others 30 s unless ``durations`` says otherwise)."""
    seed = _check_seed(seed)
    if athlete is None:
        athlete = random_athlete(seed)
    durs = dict(DEFAULT_DURATIONS_S)
    for motion, dur in (durations or {}).items():
        _check_motion(motion)
        durs[motion] = float(dur)
    return {m: simulate_trial(m, durs[m], sampling_rate_hz, athlete, seed) for m in MOTIONS}


def simulate_continuous(athlete: Athlete | None = None, seed: int = 0, motions: Sequence[str] = CONTINUOUS_MOTIONS,
                        sampling_rate_hz: float = 1000.0, still_s: float = 10.0, aa_s: float = 20.0,
                        motion_s: float = 30.0, settle_s: float = 3.0, transition_s: float = 2.0) -> SimulatedTrial:
    """One recording: still, a short settle (standing), AA, then each motion preceded by a
    standing transition. ``segments`` gives each part's true time range; every part itself
    begins and ends with quiet standing."""
    if athlete is None:
        athlete = random_athlete(seed)
    seed = _check_seed(seed)
    for m in motions:
        _check_motion(m)
    for _name, val in (("still_s", still_s), ("aa_s", aa_s), ("motion_s", motion_s)):
        _check_args(val, sampling_rate_hz)
    parts: list[tuple[str, str, float]] = [("still", "still", still_s)]
    if settle_s > 0:
        parts.append(("settle", "standing", settle_s))
    parts.append(("aa", "aa", aa_s))
    for m in motions:
        if transition_s > 0:
            parts.append(("transition", "standing", transition_s))
        parts.append((m, m, motion_s))
    trial = _render(parts, athlete, int(seed), sampling_rate_hz, 0.0)
    return replace(trial, segments=_active_segments(trial))


def _active_segments(trial: SimulatedTrial) -> list[tuple[str, float, float]]:
    """Segments of a continuous session as the motions really happen: the AA part is trimmed to
    its lifts (first to last), every other moving part to where the knee leaves its standing
    angle by more than 2 deg; the quiet standing around them becomes "standing" segments.
    Still keeps its own range."""
    t, knee = trial.t_s, trial.knee_flexion_deg
    out: list[tuple[str, float, float]] = []
    for label, t0, t1 in trial.segments:
        if label in ("still", "settle", "transition"):
            out.append(("standing" if label != "still" else label, t0, t1))
            continue
        if label == "aa":
            reps = [r for r in trial.events.get("repetitions", []) if t0 <= r[0] < t1]
            a, b = (float(reps[0][0]), float(reps[-1][1])) if reps else (t0, t1)
        else:
            m = (t >= t0) & (t < t1)
            moving = np.abs(knee[m] - knee[m][0]) > 2.0
            a, b = (float(t[m][moving][0]), float(t[m][moving][-1])) if moving.any() else (t0, t1)
        out += [("standing", t0, a), (label, a, b), ("standing", b, t1)]
    return [s for s in out if s[2] > s[1]]
