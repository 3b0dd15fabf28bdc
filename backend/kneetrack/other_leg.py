"""Is a reference (optical) knee angle the other leg's? Two independent signs, either one enough:

* **Its names.** The file's or the angle column's name says the other side (``LKneeFlexion``,
  ``knee_angle_l``, ``..._left.csv``) while the recording is of this leg.
* **Its timing, in gait.** Both knees draw the same curve in walking and running, the other one half
  a stride later. A reference of this knee on the recording's clock matches the estimate best within a
  tenth of a stride of no shift; the other knee's matches best near half a stride (the r at no shift
  is then low, r 0.2, which the comparison used to blame on the reference's clock). So: the estimate's
  stride time T from its autocorrelation (the highest peak between 0.5 and 2.5 s, r > 0.6, else it is
  not gait and this sign says nothing), then the correlation of reference and estimate for every shift
  within ±0.75 T: the other leg when the best shift lies within 0.15 T of ±T/2 with r ≥ 0.8, at least
  0.3 above the best r within 0.1 T of no shift, and 0.05 above the r of the reference turned upside
  down within 0.1 T of no shift (a reference that counts flexion negative matches a near-sinusoidal
  curve half a stride on too: the sign, warned about already). A clock that is merely off puts the best match at any
  shift; only the other leg puts it at half a stride, and squats or jumps (both knees together) never
  trigger it.
"""

from __future__ import annotations

import re

import numpy as np

GRID_HZ = 50.0
MIN_STRIDE_S, MAX_STRIDE_S = 0.5, 2.5
MIN_GAIT_R = 0.6
SAME_TOL, HALF_TOL = 0.10, 0.15  # fractions of the stride time
MIN_HALF_R, MIN_R_GAIN = 0.8, 0.3
MIN_FLIP_MARGIN = 0.05  # the half-stride match must beat the sign-flipped one at no shift by this much


def name_side(name: str) -> str | None:
    """"left", "right" or None: the side a file or column name says (LKneeFlexion, knee_angle_l,
    walk_left.csv, RKneeAngles_X)."""
    stem = re.sub(r"\.[A-Za-z0-9]+$", "", str(name))
    spaced = re.sub(r"^([LR])(?=[A-Z])", r"\1 ", stem)
    spaced = re.sub(r"(?<=[a-z])(?=[A-Z])", " ", spaced).lower()
    tokens = [t for t in re.split(r"[^a-z0-9]+", spaced) if t]
    if any(t in ("l", "left", "links") for t in tokens):
        return "left"
    if any(t in ("r", "right", "rechts") for t in tokens):
        return "right"
    return None


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 10 or np.std(a) < 1e-9 or np.std(b) < 1e-9:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def _lagged_r(x: np.ndarray, y: np.ndarray, lag: int) -> float:
    """r of x[k] with y[k + lag] over the samples both have."""
    if lag >= 0:
        return _corr(x[: len(x) - lag], y[lag:])
    return _corr(x[-lag:], y[: len(y) + lag])


def stride_time_s(t_s: np.ndarray, angle_deg: np.ndarray) -> float | None:
    """The stride time (s) of a gait angle by its autocorrelation, or None when it is not gait."""
    grid = np.arange(t_s[0], t_s[-1], 1.0 / GRID_HZ)
    if len(grid) < 3 * MAX_STRIDE_S * GRID_HZ:
        return None
    x = np.interp(grid, t_s, angle_deg)
    lags = np.arange(int(MIN_STRIDE_S * GRID_HZ), int(MAX_STRIDE_S * GRID_HZ) + 1)
    r = np.array([_lagged_r(x, x, int(k)) for k in lags])
    if not np.isfinite(r).any() or np.nanmax(r) < MIN_GAIT_R:
        return None
    return float(lags[int(np.nanargmax(r))] / GRID_HZ)


def timing_check(t_est: np.ndarray, est_deg: np.ndarray, t_ref: np.ndarray, ref_deg: np.ndarray) -> dict | None:
    """``{stride_time_s, r_same, r_best, best_lag_s, other_leg}`` of the timing sign, or None (not gait, too
    little overlap)."""
    t_est, est_deg = np.asarray(t_est, float), np.asarray(est_deg, float)
    t_ref, ref_deg = np.asarray(t_ref, float), np.asarray(ref_deg, float)
    stride = stride_time_s(t_est, est_deg)
    lo, hi = max(t_est[0], t_ref[0]), min(t_est[-1], t_ref[-1])
    if stride is None or hi - lo < 3 * stride:
        return None
    grid = np.arange(lo, hi, 1.0 / GRID_HZ)
    x, y = np.interp(grid, t_est, est_deg), np.interp(grid, t_ref, ref_deg)
    lags = np.arange(-int(np.ceil(0.75 * stride * GRID_HZ)), int(np.ceil(0.75 * stride * GRID_HZ)) + 1)
    r = np.array([_lagged_r(x, y, int(k)) for k in lags])
    if not np.isfinite(r).any():
        return None
    lag_s = lags / GRID_HZ
    near = np.abs(lag_s) <= SAME_TOL * stride
    r_same = float(np.nanmax(r[near])) if np.isfinite(r[near]).any() else float("nan")
    k = int(np.nanargmax(r))
    r_best, best_lag_s = float(r[k]), float(lag_s[k])
    # a reference counting flexion negative is the estimate upside down: r -1 at no shift, and on a
    # near-sinusoidal curve a good match half a stride on too; that is the sign, not the other leg
    r_flipped = float(np.nanmax(-r[near])) if np.isfinite(r[near]).any() else float("nan")
    at_half = abs(abs(best_lag_s) - stride / 2) <= HALF_TOL * stride
    other = bool(at_half and r_best >= MIN_HALF_R and r_best - (r_same if np.isfinite(r_same) else 0.0) >= MIN_R_GAIN
                 and not r_flipped >= r_best - MIN_FLIP_MARGIN)
    return {"stride_time_s": stride, "r_same": r_same, "r_best": r_best, "best_lag_s": best_lag_s,
            "r_flipped": r_flipped, "other_leg": other}


def other_leg_reason(side: str, names: list[str], t_est: np.ndarray, est_deg: np.ndarray,
                     t_ref: np.ndarray, ref_deg: np.ndarray) -> str | None:
    """Why the reference looks like the other leg's (a sentence for the coach), or None."""
    other = {"left": "right", "right": "left"}.get(side)
    if other is None:
        return None
    named = next((n for n in names if n and name_side(n) == other), None)
    if named is not None:
        return f"its name ({named}) says {other}"
    timing = timing_check(t_est, est_deg, t_ref, ref_deg)
    if timing and timing["other_leg"]:
        return (f"it matches this knee best half a stride later (r {timing['r_best']:.2f}, against "
                f"{timing['r_same']:.2f} at the same time), as the other knee does in gait")
    return None
