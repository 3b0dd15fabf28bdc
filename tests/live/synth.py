"""A small continuous session for the live tests: still 10 s, AA 20 s, then knee flexion
(hinge about the flexion axis X), gravity + noise only, sensors mounted at fixed odd angles.
The full simulator (kneetrack.simulate) is used where it exists."""

from __future__ import annotations

import numpy as np

from kneetrack.bilateral import LEGS, BilateralRecording
from kneetrack.recording import Recording

G = np.array([0.0, 0.0, 9.81])


def _rot(axis: int, a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.zeros((len(a), 3, 3))
    R[:, axis, axis] = 1
    R[:, i, i], R[:, i, j], R[:, j, i], R[:, j, j] = c, -s, s, c
    return R


def _mount(yaw: float, roll: float) -> np.ndarray:
    return _rot(2, np.array([yaw]))[0] @ _rot(0, np.array([roll]))[0]


def continuous_session(rate_hz: float = 500.0, motion_s: float = 12.0, seed: int = 0,
                       still_moves: bool = False, impacts: bool = False) -> tuple[Recording, dict]:
    """-> (recording, segments {name: (t0, t1)} plus the truth angle under key 'truth_deg').
    ``impacts``: a 6 ms shock (4 g on top) on the shank at the start of every motion cycle."""
    rng = np.random.default_rng(seed)
    seg = {"still": (0.0, 10.0), "aa": (11.0, 31.0), "motion": (32.0, 32.0 + motion_s)}
    n = int(round((seg["motion"][1] + 0.5) * rate_hz))
    t = np.arange(n) / rate_hz
    abd = np.where((t >= 11.0) & (t < 31.0), np.radians(15) * (1 - np.cos(2 * np.pi * 0.5 * (t - 11.0))), 0.0)
    in_motion = t >= 32.0
    phase = 2 * np.pi * (t - 32.0) / 1.1
    thigh = np.where(in_motion, np.radians(20) * np.sin(phase), 0.0)
    knee = np.where(in_motion, np.radians(30) * (1 - np.cos(phase)), 0.0)  # 0..60 deg flexion
    if still_moves:
        knee = knee + np.where((t > 4) & (t < 5), np.radians(20) * np.sin(np.pi * (t - 4)), 0.0)
    # segment -> world: abduction about Y (anterior), then pitch about X
    R_thigh = _rot(1, -abd) @ _rot(0, thigh)  # -Y rotation: the right foot moves laterally (+X)
    R_shank = _rot(1, -abd) @ _rot(0, thigh - knee)
    out = {}
    for name, R_seg, mount in (("thigh", R_thigh, _mount(0.4, 0.3)), ("shank", R_shank, _mount(-0.7, -0.2))):
        R = R_seg @ mount  # sensor -> world
        acc = np.einsum("nji,j->ni", R, G)  # R^T g: specific force at rest
        dR = np.gradient(R, t, axis=0)
        W = np.einsum("nji,njk->nik", R, dR)  # R^T dR/dt = [w]x in the sensor frame
        gyr = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
        if impacts and name == "shank":
            shock = in_motion & (np.mod(t - 32.0, 1.1) < 0.006)
            acc = acc + np.where(shock[:, None], 4.0 * 9.81 * acc / np.linalg.norm(acc, axis=1)[:, None], 0.0)
        out[name] = (acc + rng.normal(0, 0.02, acc.shape), gyr + rng.normal(0, 0.002, gyr.shape))
    rec = Recording(t, out["thigh"][0], out["thigh"][1], out["shank"][0], out["shank"][1], side="right")
    seg["truth_deg"] = np.degrees(knee)
    return rec, seg


def _joined(trials, rate_hz: float) -> tuple[BilateralRecording, dict, dict]:
    """The trials one after the other on one clock -> (recording, {motion: (t0, t1)}, truth {leg: deg})."""
    ts, sensors, truth, spans, t0 = [], {}, {leg: [] for leg in LEGS}, {}, 0.0
    for motion in ("still", "aa", "walking"):
        tr = trials[motion]
        t = tr.t_s - tr.t_s[0] + t0
        spans[motion] = (float(t[0]), float(t[-1]))
        ts.append(t)
        for leg in LEGS:
            r = tr.recording.leg(leg)
            for seg in ("thigh", "shank"):
                acc, gyr = sensors.setdefault(f"{leg}_{seg}", ([], []))
                acc.append(r.acc(seg))
                gyr.append(r.gyr(seg))
            truth[leg].append(tr.knee_flexion_deg[leg])
        t0 = float(t[-1]) + 1.0 / rate_hz
    arrays = {k: (np.concatenate(a), np.concatenate(g)) for k, (a, g) in sensors.items()}
    rec = BilateralRecording.from_arrays(np.concatenate(ts), arrays, {"source": "test"})
    return rec, spans, {leg: np.concatenate(v) for leg, v in truth.items()}


def limping_stream(rate_hz: float = 200.0, limp_deg: float = 15.0, walking_s: float = 16.0):
    """A simulated bilateral athlete (kneetrack.simulate) limping on the left (swing peak ``limp_deg``
    lower): still 11 s, the left leg's AA then the right's (21 s each), walking, on one clock
    -> (BilateralRecording, {motion: (t0, t1)}, true knee angles {leg: (N,)})."""
    from kneetrack.simulate.bilateral import simulate_bilateral_session

    trials = simulate_bilateral_session(seed=3, sampling_rate_hz=rate_hz, limp_side="left", limp_swing_deg=limp_deg,
                                        durations={"still": 11.0, "aa": 21.0, "walking": walking_s},
                                        motions=("still", "aa", "walking"))
    return _joined(trials, rate_hz)
