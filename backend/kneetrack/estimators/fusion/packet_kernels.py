"""Compiled per-sample kernels of the fusion estimator's live step (issue 24: less work per
live packet). They do, sample by sample in one call, what ``verticals.py`` and ``estimator.py``
do with a few dozen numpy calls, whose cost on a 20-sample packet is the calls, not the
arithmetic. Each kernel keeps the numpy code's operations in its order (IEEE double, no
fastmath), so the numbers are those of the numpy path (tests/test_fusion_compiled.py: max
|difference| < 1e-9 deg) and any packet split gives the same numbers.

Kernels are plain functions of arrays (the adapter is :mod:`.compiled`). Only the live
service imports this module: ``kneetrack process`` stays free of numba's import time."""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import types

DEG_PER_RAD = 180.0 / np.pi  # np.degrees' factor
# Explicit signatures, compiled (or loaded from the cache) when this module is imported at server
# start, never on the event loop at a session's first packet. The samples are typed as read-only
# arrays of any layout, which takes writable ones too (stored rows, JSON) and read-only ones (a
# decoded binary frame's views) without a second compilation; the kernels' own arrays are writable.
# They keep the GIL (nogil=False): on the event loop's thread, giving it up for a microsecond per
# call can let a worker thread (stride segmentation, the store's writer) take it, and the loop
# would wait up to the switch interval to get it back, three times per packet.
_RO_M, _RO_V = types.Array(types.float64, 2, "A", readonly=True), types.Array(types.float64, 1, "A", readonly=True)
_M, _V = types.float64[:, :], types.float64[:]
_F, _B = types.float64, types.boolean

@numba.njit(types.Tuple((_V, _B))(_RO_V, _F, _F, _F), cache=True, fastmath=False, nogil=False)
def interval_spans_kernel(t_s, prev_t_s, sampling_rate_hz, max_span_s):  # pragma: no cover - compiled
    """``verticals.interval_spans`` in one pass: (spans (n,), any hole). ``prev_t_s`` NaN: no
    sample before (the first interval is then one period)."""
    n = len(t_s)
    spans = np.ones(n)
    prev = t_s[0] - 1.0 / sampling_rate_hz if math.isnan(prev_t_s) else prev_t_s
    hole = False
    limit = max_span_s * sampling_rate_hz
    for i in range(n):
        d = (t_s[i] - prev) * sampling_rate_hz
        prev = t_s[i]
        if d > 1.5 and d <= limit:
            spans[i] = d
            hole = True
    return spans, hole


@numba.njit((_M, _RO_M, _RO_M, _V, _B, _V, _B), cache=True, fastmath=False, nogil=False)
def levelled_inputs_kernel(R_level, gyr, acc, prev_gyr, has_prev, spans, has_spans):  # pragma: no cover - compiled
    """What ``SegmentVertical.step`` hands VQF for a chunk: the accelerations and the mean rates
    over each sample interval (trapezoid; times the hole's length where ``spans`` says so), both
    turned into the levelled frame (``_rotate_rows``: (v0 R_k0 + v1 R_k1) + v2 R_k2).
    ``prev_gyr`` (3,): the last levelled rate before the chunk (``has_prev`` False: none yet).
    Returns (rates (n, 3), acc (n, 3), the chunk's last levelled rate (3,)), C-contiguous."""
    n = gyr.shape[0]
    rates = np.empty((n, 3))
    acc_l = np.empty((n, 3))
    last = np.empty(3)
    g = np.empty(3)
    p = np.empty(3)
    for i in range(n):
        for k in range(3):
            g[k] = gyr[i, 0] * R_level[k, 0] + gyr[i, 1] * R_level[k, 1] + gyr[i, 2] * R_level[k, 2]
            acc_l[i, k] = acc[i, 0] * R_level[k, 0] + acc[i, 1] * R_level[k, 1] + acc[i, 2] * R_level[k, 2]
        if i == 0:
            for k in range(3):
                p[k] = prev_gyr[k] if has_prev else g[k]
        for k in range(3):
            r = (g[k] + p[k]) * 0.5
            if has_spans:
                r *= spans[i]
            rates[i, k] = r
            p[k] = g[k]
    for k in range(3):
        last[k] = p[k]
    return rates, acc_l, last


@numba.njit((_M, _M, _M, _M, _RO_M, _RO_M, _F, _F, _F, types.int64), cache=True, fastmath=False, nogil=False)
def angles_kernel(q_thigh, q_shank, R_thigh, R_shank, thigh_acc, shank_acc, impact_sq, free_fall_sq,
                  min_tilt_sq, n_converging):  # pragma: no cover - compiled
    """Knee flexion and health flags from the two filters' quaternions (levelled frame -> earth,
    (n, 4) w x y z): the vertical (third row of R(q)), its segment y and z through ``R_*`` (sensor
    -> segment on the levelled frame, (3, 3); row 0 the flexion axis), the hinge angle
    (``flexion_from_sensor_verticals``), then ``StreamingKneeEstimator._update_flags``.
    Returns (flexion deg (n,), acc_rejected, converging, axis_ill_defined (n,) bool, the number
    rejected, the number ill-defined); ``n_converging``: how many leading samples converge."""
    n = q_thigh.shape[0]
    deg = np.empty(n)
    rejected = np.empty(n, np.bool_)
    converging = np.empty(n, np.bool_)
    ill = np.empty(n, np.bool_)
    n_rejected = 0
    n_ill = 0
    for i in range(n):
        w, x, y, z = q_thigh[i, 0], q_thigh[i, 1], q_thigh[i, 2], q_thigh[i, 3]
        a0, a1, a2 = (x * z - w * y) * 2.0, (y * z + w * x) * 2.0, (x * x + y * y) * -2.0 + 1.0
        w, x, y, z = q_shank[i, 0], q_shank[i, 1], q_shank[i, 2], q_shank[i, 3]
        b0, b1, b2 = (x * z - w * y) * 2.0, (y * z + w * x) * 2.0, (x * x + y * y) * -2.0 + 1.0
        y1 = a0 * R_thigh[1, 0] + a1 * R_thigh[1, 1] + a2 * R_thigh[1, 2]
        z1 = a0 * R_thigh[2, 0] + a1 * R_thigh[2, 1] + a2 * R_thigh[2, 2]
        y2 = b0 * R_shank[1, 0] + b1 * R_shank[1, 1] + b2 * R_shank[1, 2]
        z2 = b0 * R_shank[2, 0] + b1 * R_shank[2, 1] + b2 * R_shank[2, 2]
        deg[i] = math.atan2(y1 * z2 - z1 * y2, z1 * z2 + y1 * y2) * DEG_PER_RAD
        t1 = y1 * y1 + z1 * z1
        t2 = y2 * y2 + z2 * z2
        tilt = t1 if (t1 < t2 or t1 != t1) else t2  # np.minimum: NaN wins
        ill[i] = tilt < min_tilt_sq
        ta0, ta1, ta2 = thigh_acc[i, 0], thigh_acc[i, 1], thigh_acc[i, 2]
        sa0, sa1, sa2 = shank_acc[i, 0], shank_acc[i, 1], shank_acc[i, 2]
        n1 = ta0 * ta0 + ta1 * ta1 + ta2 * ta2
        n2 = sa0 * sa0 + sa1 * sa1 + sa2 * sa2
        hi = n1 if (n1 > n2 or n1 != n1) else n2  # np.maximum / np.minimum: NaN wins
        lo = n1 if (n1 < n2 or n1 != n1) else n2
        rejected[i] = hi > impact_sq or lo < free_fall_sq
        converging[i] = i < n_converging
        n_rejected += rejected[i]
        n_ill += ill[i]
    return deg, rejected, converging, ill, n_rejected, n_ill
