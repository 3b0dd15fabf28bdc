"""The knee's flexion axes from the two gyroscopes: the hinge constraint
|w_thigh x j_thigh| = |w_shank x j_shank| (Seel, Schauer & Raisch 2012), least squares.

One fit for every user: the calibration from the motion (``fit_hinge_axes``, with the verticals'
terms and the horizontal prior) and the time offset of two unsynchronised sensors
(``kneetrack.io.sync``: ``fit_gyro_hinge``, the gyroscopes alone, warm-started across candidate
offsets). Each axis is two parameters, its elevation and azimuth (``sph``). The calibration's
minimiser is a small Levenberg-Marquardt with the analytic Jacobian (numpy only); the offset's,
scipy's least squares (see ``fit_gyro_hinge``). No I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kneetrack.rotations import unit


def levenberg_marquardt(residual, x0: np.ndarray, iterations: int = 40, tol: float = 1e-8, jacobian=None):
    """Minimise sum(residual(x)^2) (a few parameters; ``jacobian(x)`` or a forward-difference
    one). Returns (x, residual vector). Small and dependency-free: scipy's import alone costs
    more than this fit."""
    x = np.asarray(x0, float).copy()
    r = residual(x)
    cost = float(r @ r)
    lam = 1e-3
    for _ in range(iterations):
        if jacobian is not None:
            J = jacobian(x)
        else:
            h = 1e-6
            J = np.empty((len(r), len(x)))
            for k in range(len(x)):
                dx = np.zeros_like(x)
                dx[k] = h
                J[:, k] = (residual(x + dx) - r) / h
        g = J.T @ r
        A = J.T @ J
        improved = False
        for _ in range(10):
            step = np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), -g)
            r_new = residual(x + step)
            c_new = float(r_new @ r_new)
            if c_new < cost:
                x, r, lam, improved = x + step, r_new, max(lam / 3, 1e-9), True
                done = cost - c_new < tol * max(cost, 1e-300)
                cost = c_new
                break
            lam *= 4
        if not improved or done:
            break
    return x, r


def sph(p: np.ndarray) -> np.ndarray:
    """The unit axis of elevation p[0] and azimuth p[1] (rad)."""
    return np.array([np.cos(p[0]) * np.cos(p[1]), np.cos(p[0]) * np.sin(p[1]), np.sin(p[0])])


def _sph_derivatives(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """d_sph/d(elevation), d_sph/d(azimuth)."""
    ce, se, ca, sa = np.cos(p[0]), np.sin(p[0]), np.cos(p[1]), np.sin(p[1])
    return np.array([-se * ca, -se * sa, ce]), np.array([-ce * sa, ce * ca, 0.0])


def _elevation_azimuth(j: np.ndarray) -> np.ndarray:
    return np.array([np.arcsin(np.clip(j[2], -1, 1)), np.arctan2(j[1], j[0])])


def to_sph(j: np.ndarray) -> np.ndarray:
    """Elevation and azimuth (rad) of the axis ``j`` (the parameters of ``sph``)."""
    return _elevation_azimuth(unit(j))


def principal_axis(w: np.ndarray, k: int = 1) -> np.ndarray:
    """The k-th principal axis of the (N, 3) rates ``w`` (1: the dominant rotation axis)."""
    return np.linalg.eigh(w.T @ w)[1][:, -k]


def hinge_problem(w1: np.ndarray, w2: np.ndarray, g1: np.ndarray | None, g2: np.ndarray | None,
                  vertical_weight_rad_s: float, horizontal_weight_rad_s: float,
                  horizontal_at: tuple[np.ndarray, np.ndarray] | None = None):
    """Residual and Jacobian functions of the axis fit (parameters: elevation and azimuth of
    j1, then of j2; see ``fit_hinge_axes``). ``g1`` None: the hinge residual of the gyroscopes alone."""
    n1, n2 = np.einsum("ij,ij->i", w1, w1), np.einsum("ij,ij->i", w2, w2)
    if horizontal_at is None or g1 is None:
        h1, h2, hw = g1, g2, horizontal_weight_rad_s
    else:  # one row per segment, weighted like the per-sample rows it replaces
        h1, h2 = (unit(np.asarray(v, float))[None, :] for v in horizontal_at)
        hw = horizontal_weight_rad_s * np.sqrt(len(g1))

    def residual(p: np.ndarray) -> np.ndarray:
        j1, j2 = sph(p[:2]), sph(p[2:])
        # |w x j| = sqrt(|w|^2 - (w.j)^2) for a unit j
        e = np.sqrt(np.maximum(n1 - (w1 @ j1) ** 2, 0.0)) - np.sqrt(np.maximum(n2 - (w2 @ j2) ** 2, 0.0))
        if g1 is None:
            return e
        return np.concatenate([e, vertical_weight_rad_s * (g1 @ j1 - g2 @ j2), hw * (h1 @ j1), hw * (h2 @ j2)])

    def jacobian(p: np.ndarray) -> np.ndarray:
        cols = []
        for w, nn, q, sign in ((w1, n1, p[:2], 1.0), (w2, n2, p[2:], -1.0)):
            wj = w @ sph(q)
            cross = np.maximum(np.sqrt(np.maximum(nn - wj**2, 0.0)), 1e-9)
            cols += [sign * (-wj * (w @ d) / cross) for d in _sph_derivatives(q)]
        J = np.stack(cols, axis=1)
        if g1 is None:
            return J
        d1, d2 = _sph_derivatives(p[:2]), _sph_derivatives(p[2:])
        vert = np.stack([g1 @ d1[0], g1 @ d1[1], -(g2 @ d2[0]), -(g2 @ d2[1])], axis=1) * vertical_weight_rad_s
        z1, z2 = np.zeros(len(h1)), np.zeros(len(h2))
        rows1 = np.stack([h1 @ d1[0], h1 @ d1[1], z1, z1], axis=1) * hw
        rows2 = np.stack([z2, z2, h2 @ d2[0], h2 @ d2[1]], axis=1) * hw
        return np.concatenate([J, vert, rows1, rows2])

    return residual, jacobian


def fit_hinge_axes(w1: np.ndarray, w2: np.ndarray, g1: np.ndarray | None = None, g2: np.ndarray | None = None,
                   vertical_weight_rad_s: float = 2.0, horizontal_weight_rad_s: float = 3.0,
                   horizontal_at: tuple[np.ndarray, np.ndarray] | None = None, more_starts: bool = False,
                   ) -> tuple[np.ndarray, np.ndarray, float]:
    """Unit flexion axes (j1, j2) in the two sensor frames and the RMS gyro residual (rad/s).

    Residuals: |w1 x j1| - |w2 x j2| (Seel 2012) and, when the verticals g1, g2 (unit, in
    each sensor frame) are given, w (g1.j1 - g2.j2): for a hinge both segments see the same
    vertical component along the common axis. The second term removes the near-ambiguous
    solutions of the first that tilt the axes out of the horizontal. A weak prior keeps the
    axis near horizontal (``horizontal_weight_rad_s`` * g.j): the knee's flexion axis is
    medio-lateral, horizontal in upright postures. On the real gait recordings the pure
    hinge cost prefers axes tilted 20-40 deg (soft tissue, non-hinge knee motion, turns).
    ``horizontal_at`` = (v1, v2), the verticals of a standing period: the axes horizontal there
    only (one row per segment, weighted like all the per-sample rows), for motions that tilt them
    (the hip abducted: jumping jacks, side hops). ``more_starts``: also start from the second
    principal rate axes, which the flexion axis is when another rotation dominates (abduction).
    """
    residual, jacobian = hinge_problem(w1, w2, g1, g2, vertical_weight_rad_s, horizontal_weight_rad_s, horizontal_at)

    def fit_from(j1: np.ndarray, j2: np.ndarray):
        runs = [levenberg_marquardt(residual, np.concatenate([to_sph(j1), to_sph(s2 * j2)]), jacobian=jacobian)
                for s2 in (1.0, -1.0)]
        return min(runs, key=lambda xr: float(xr[1] @ xr[1]))

    pairs = ((1, 1), (2, 1), (1, 2), (2, 2)) if more_starts else ((1, 1),)
    best = min((fit_from(principal_axis(w1, a), principal_axis(w2, b)) for a, b in pairs),
               key=lambda xr: float(xr[1] @ xr[1]))
    rng = None
    for _ in range(2):  # extra starts only when the principal-axis start fits poorly
        if np.sqrt(np.mean(best[1][: len(w1)] ** 2)) < 0.1 * np.sqrt(np.mean(np.sum(w1**2, axis=1))):
            break
        rng = rng or np.random.default_rng(0)
        cand = fit_from(unit(principal_axis(w1) + 0.3 * rng.standard_normal(3)),
                        unit(principal_axis(w2) + 0.3 * rng.standard_normal(3)))
        if cand[1] @ cand[1] < best[1] @ best[1]:
            best = cand
    e = best[1][: len(w1)]
    rms = float(np.sqrt(np.mean(e**2)))
    return sph(best[0][:2]), sph(best[0][2:]), rms



def perp_rate(w: np.ndarray, j: np.ndarray) -> np.ndarray:
    """|w x j|: the (N,) rate of the (N, 3) ``w`` about axes perpendicular to the unit ``j``."""
    return np.linalg.norm(np.cross(w, j), axis=1)


@dataclass(frozen=True)
class GyroHingeFit:
    """The axes (unit, in each sensor frame) fitted to the gyroscopes alone, the RMS hinge residual
    (rad/s) and the parameters (elevation, azimuth of j1 then j2), to warm-start the next fit."""

    j1: np.ndarray
    j2: np.ndarray
    rms_rad_s: float
    params: np.ndarray


def gyro_hinge_start(w1: np.ndarray, w2: np.ndarray) -> np.ndarray:
    """The parameters of the dominant rotation axes of ``w1`` and ``w2``: ``fit_gyro_hinge``'s default start."""
    return np.r_[_elevation_azimuth(principal_axis(w1)), _elevation_azimuth(principal_axis(w2))]


def fit_gyro_hinge(w1: np.ndarray, w2: np.ndarray, start: np.ndarray | None = None,
                   max_evaluations: int = 200) -> GyroHingeFit:
    """The hinge axes of the (N, 3) rates ``w1``, ``w2`` (rad/s) from the constraint alone, no
    verticals and no prior (the time offset of two sensors, ``kneetrack.io.sync``); ``start``: the
    parameters of a previous fit (default ``gyro_hinge_start``).

    Minimised by scipy's trust-region least squares (finite-difference Jacobian, default
    tolerances), with which the synchronisation's figures were measured (benchmarks/sync_offset.py).
    ``levenberg_marquardt`` with ``hinge_problem``'s Jacobian reaches the same minimum ~3x faster,
    but stops elsewhere in the flat valley of a misaligned pair (0.1 ms on the offsets, up to 2 ms
    on the hinge-constrained correlation of simulated squats), which would move those figures.
    """
    from scipy.optimize import least_squares

    x0 = gyro_hinge_start(w1, w2) if start is None else start
    sol = least_squares(lambda p: perp_rate(w1, sph(p[:2])) - perp_rate(w2, sph(p[2:])), x0,
                        max_nfev=max_evaluations)
    return GyroHingeFit(sph(sol.x[:2]), sph(sol.x[2:]), float(np.sqrt(np.mean(sol.fun**2))), sol.x)
