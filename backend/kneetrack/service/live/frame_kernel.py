"""A binary samples frame's rows and checks in one compiled call (issue 24: less work per live
packet). ``protocol.parse_binary_samples`` builds the raw store's (n, 1 + channels) rows from the
frame's float64 times and float32 values and checks them (finite, |t| bounded, t increasing) with
about a dozen numpy calls on 20-sample arrays, ~12 % of a live server's loop thread (py-spy); here
that is one pass. A frame that fails a check goes through the numpy path again, which raises the
error the protocol documents, so the compiled path changes no answer (tests/live/test_frame_kernel.py).

Imported only by the live hub (:func:`install`, at server start, before the first packet): the
gateway clients that import ``protocol`` do not load numba."""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import types

OK, BAD = 0, 1

_RO_F8 = types.Array(types.float64, 1, "C", readonly=True)
_RO_F4 = types.Array(types.float32, 1, "C", readonly=True)


@numba.njit(types.int64(_RO_F8, _RO_F4, types.float64[:, ::1], types.float64), cache=True, nogil=False)
def rows_kernel(t_s, values, rows, max_abs_t_s):  # pragma: no cover - compiled
    """Fill ``rows`` ((n, 1 + k): t, then the k values of each sample as float64) -> OK, or BAD at
    the first non-finite number, |t| > ``max_abs_t_s`` or t not strictly increasing."""
    n, k = rows.shape[0], rows.shape[1] - 1
    prev = -math.inf
    for i in range(n):
        t = t_s[i]
        if not math.isfinite(t) or abs(t) > max_abs_t_s or t <= prev:
            return BAD
        prev = t
        rows[i, 0] = t
        base = i * k
        for j in range(k):
            x = np.float64(values[base + j])
            if not math.isfinite(x):
                return BAD
            rows[i, 1 + j] = x
    return OK


def install() -> None:
    """Let ``protocol.parse_binary_samples`` use the kernel (the live hub calls this at start)."""
    from kneetrack.service.live import protocol

    protocol.use_rows_kernel(rows_kernel)
