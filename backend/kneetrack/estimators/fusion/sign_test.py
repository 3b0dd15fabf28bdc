"""Step 2 of the calibration from the motion (``motion_calibration``): the relative sign of the
two flexion axes, and which sensor is on which segment, from the knee-centre acceleration seen
from both sensors (a rigid-body model of each segment)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kneetrack.recording import Recording
from kneetrack.rotations import unit


def _common_frame(g: np.ndarray, j: np.ndarray) -> np.ndarray:
    """(n, 3, 3): rows j, vertical-perpendicular-to-j, and their cross product."""
    zp = unit(g - np.outer(g @ j, j))
    k = np.cross(j, zp)
    return np.stack([np.broadcast_to(j, zp.shape), zp, k], axis=1)


# The knee lies below the thigh sensor and above the shank sensor: along each segment's long axis
# the fitted lever arm (sensor -> knee centre) may point the wrong way by at most this much (a
# sensor strapped level with the knee). The wrong relative sign fits the accelerations of planar
# motions best with the knee a metre below the shank sensor, or half a metre above the thigh one.
LEVER_ARM_SLACK_M = 0.05


def _bounded_lstsq(A: np.ndarray, b: np.ndarray, upper: dict[int, float], lower: dict[int, float]) -> np.ndarray:
    """Least squares A x ~ b with x[i] <= upper[i] and x[i] >= lower[i] for the listed indices (at most
    a few): the best feasible solution over every set of bounds held active (exact for a convex problem)."""
    bounds = [(i, v) for i, v in upper.items()] + [(i, v) for i, v in lower.items()]
    best, best_cost = None, np.inf
    for mask in range(1 << len(bounds)):
        fixed = {bounds[k][0]: bounds[k][1] for k in range(len(bounds)) if mask >> k & 1}
        free = [i for i in range(A.shape[1]) if i not in fixed]
        x = np.zeros(A.shape[1])
        for i, v in fixed.items():
            x[i] = v
        rhs = b - A @ x
        x[free], *_ = np.linalg.lstsq(A[:, free], rhs, rcond=None)
        if any(x[i] > v + 1e-12 for i, v in upper.items()) or any(x[i] < v - 1e-12 for i, v in lower.items()):
            continue
        cost = float(np.sum((A @ x - b) ** 2))
        if cost < best_cost:
            best, best_cost = x, cost
    return best


# How much better the knee fits between the sensors the other way round (thigh sensor below it, shank
# sensor above) before the files count as swapped: as labelled, real walks fit 0.23-0.64 better
# and simulated trials 0.21-0.93 (soft tissue up to 2x); swapped, the same the other way.
SWAPPED_ROLES_MARGIN = 0.2


def swapped_roles_warning(roles_margin: float) -> str:
    return (f"the thigh and shank sensors look swapped: the accelerations put the knee above the thigh sensor and "
            f"below the shank sensor ({-roles_margin:.0%} better fit than as labelled).")


@dataclass(frozen=True)
class SignTest:
    """The knee-centre acceleration test of the relative sign: RMS mismatch (m/s^2) for the shank
    axis +j2 and -j2, each sign's lever arms along the long axes (thigh, shank; m, negative: the
    knee below the sensor), and how much better the knee fits between the sensors as labelled than
    the other way round (``roles_margin`` > 0; <= -SWAPPED_ROLES_MARGIN: fitted the other way)."""

    res_pos: float
    res_neg: float
    lever_arms_m: dict[float, tuple[float, float]]
    roles_margin: float


def axis_sign_test(rec: Recording, j1: np.ndarray, j2: np.ndarray, g1: np.ndarray, g2: np.ndarray,
                        idx: np.ndarray, long_axes: tuple[np.ndarray, np.ndarray] | None = None) -> SignTest:
    """RMS mismatch (m/s^2) of the knee-centre acceleration seen from both sensors, for the
    shank axis j2 and for -j2. ``g1``, ``g2``: the verticals at the samples ``idx`` of ``rec``.
    The lever arms (sensor -> knee centre, constant in each sensor frame) are fitted by least
    squares for each sign, perpendicular to the flexion axes (along a hinge axis every point is a
    joint centre), with the knee below the thigh sensor and above the shank sensor along each
    segment's long axis (``long_axes``, the upward direction in each sensor frame; default the
    mean vertical), to within ``LEVER_ARM_SLACK_M`` -- or, when that fits clearly worse for both
    signs than the other way round, the other way round (the files swapped)."""
    fs = rec.sampling_rate_hz

    i = np.clip(idx, 1, len(rec) - 2)

    def gamma(w: np.ndarray) -> np.ndarray:
        dw = (w[i + 1] - w[i - 1]) * (0.5 * fs)  # central difference at the selected samples only
        w = w[i]

        def skew(v):
            z = np.zeros(len(v))
            return np.stack([np.stack([z, -v[:, 2], v[:, 1]], -1), np.stack([v[:, 2], z, -v[:, 0]], -1),
                             np.stack([-v[:, 1], v[:, 0], z], -1)], 1)
        W = skew(w)
        return skew(dw) + W @ W

    G1, G2 = gamma(rec.thigh_gyr_rad_s), gamma(rec.shank_gyr_rad_s)
    a1, a2 = rec.thigh_acc_m_s2[i], rec.shank_acc_m_s2[i]
    up1, up2 = long_axes if long_axes is not None else (g1.mean(0), g2.mean(0))
    B1 = _common_frame(g1, j1)

    def plane(j: np.ndarray, up: np.ndarray) -> np.ndarray:  # (3, 2): the long axis and the third axis, perpendicular to j
        u = unit(up - (up @ j) * j)
        return np.stack([u, np.cross(j, u)], axis=1)

    fits, rms = {}, {}
    for s in (1.0, -1.0):
        B2 = _common_frame(g2, s * j2)
        A = np.concatenate([B1 @ G1 @ plane(j1, up1), -(B2 @ G2 @ plane(s * j2, up2))], axis=2).reshape(-1, 4)
        b = (np.einsum("nij,nj->ni", B2, a2) - np.einsum("nij,nj->ni", B1, a1)).reshape(-1)
        for roles, (below, above) in (("as given", (0, 2)), ("swapped", (2, 0))):
            x = _bounded_lstsq(A, b, upper={below: LEVER_ARM_SLACK_M}, lower={above: -LEVER_ARM_SLACK_M})
            fits[s, roles], rms[s, roles] = (float(x[0]), float(x[2])), float(np.sqrt(np.mean((A @ x - b) ** 2)))
    # which way round: decided over both signs first, so that the wrong sign cannot escape its bounds
    # by taking the other roles
    best = {roles: min(rms[1.0, roles], rms[-1.0, roles]) for roles in ("as given", "swapped")}
    margin = (best["swapped"] - best["as given"]) / max(best["swapped"], best["as given"], 1e-9)
    roles = "swapped" if margin <= -SWAPPED_ROLES_MARGIN else "as given"
    return SignTest(rms[1.0, roles], rms[-1.0, roles], {s: fits[s, roles] for s in (1.0, -1.0)}, margin)
