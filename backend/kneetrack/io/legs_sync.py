"""The time offset between two legs whose loggers share no clock, from the turns of the body.

Within a leg, thigh and shank obey the knee's hinge (:mod:`kneetrack.io.sync`). Between the legs
there is no such joint, and steady gait is periodic: any signal of the stride (each leg's swing,
the pelvis' bounce at every heel strike) matches as well half a stride off as at the true offset.
What both thighs share and gait does not repeat is the heading of the pelvis: in a turn both
thighs turn about the vertical together. So each thigh's angular rate about its own vertical
(the mean direction of its accelerometer, which is gravity's over a recording) is low-passed
(below ``cutoff_hz``, which removes the stride's oscillations) and the two are cross-correlated.
This needs turns (or other changes of heading) in the recording; on a treadmill there are none,
and the result says so (``ok`` False) rather than guess. Pure numpy/scipy, no I/O.
"""

from __future__ import annotations

import numpy as np

from kneetrack.io.sync import xcorr_offset

_MIN_TURN_RATE_RAD_S = 0.25  # peak heading rate of the low-passed signal: a walking turn is 1-2 rad/s
_MIN_R = 0.8


def heading_rate(t_s: np.ndarray, acc_m_s2: np.ndarray, gyr_rad_s: np.ndarray, cutoff_hz: float = 0.4) -> np.ndarray:
    """The sensor's angular rate about its mean vertical, low-passed below ``cutoff_hz`` (rad/s)."""
    up = np.mean(acc_m_s2, axis=0)
    up = up / max(float(np.linalg.norm(up)), 1e-9)
    rate = gyr_rad_s @ up
    fs = 1.0 / float(np.median(np.diff(t_s)))
    from scipy import signal

    b, a = signal.butter(2, min(0.99, cutoff_hz / (0.5 * fs)))
    return signal.filtfilt(b, a, rate) if len(rate) > 12 else rate


def legs_offset_from_turns(left_t: np.ndarray, left_thigh_acc: np.ndarray, left_thigh_gyr: np.ndarray,
                           right_t: np.ndarray, right_thigh_acc: np.ndarray, right_thigh_gyr: np.ndarray,
                           *, max_lag_s: float = 60.0) -> dict:
    """Offset (s) to add to ``right_t`` so that the right thigh's heading rate matches the left's.

    Returns ``{"offset_s", "r", "ok", "peak_turn_rate_rad_s", "reason"}``; ``ok`` only when both
    thighs turned (low-passed heading rate above 0.25 rad/s) and the correlation is at least 0.8."""
    hl = heading_rate(left_t, left_thigh_acc, left_thigh_gyr)
    hr = heading_rate(right_t, right_thigh_acc, right_thigh_gyr)
    peak = float(min(np.max(np.abs(hl)), np.max(np.abs(hr))))
    out = {"offset_s": 0.0, "r": 0.0, "ok": False, "peak_turn_rate_rad_s": peak, "reason": ""}
    if peak < _MIN_TURN_RATE_RAD_S:
        out["reason"] = (f"the recording has no turn to align the legs by (heading rate at most {peak:.2f} rad/s); "
                         "on a treadmill or a straight line the legs cannot be told apart in time")
        return out
    est = xcorr_offset(left_t, hl, right_t, hr, max_lag_s=max_lag_s, rate=20.0)
    out.update(offset_s=float(est["offset_s"]), r=float(est["r"]))
    if est["r"] < _MIN_R:
        out["reason"] = f"the two thighs' turns do not match well (r = {est['r']:.2f} < {_MIN_R})"
        return out
    out["ok"] = True
    return out
