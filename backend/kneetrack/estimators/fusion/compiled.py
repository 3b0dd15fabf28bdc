"""The fusion estimator with its per-packet work compiled (issue 24): the live service's
estimator. Same state, same filters (VQF's C++ ``updateBatch``, two calls per packet), same
switches at the same samples; what ``SensorVerticals.step`` and ``StreamingKneeEstimator.angles``
do around the filters runs in three compiled kernels (:mod:`.packet_kernels`) instead of a few
dozen numpy calls on 20-sample arrays. The numbers are those of :class:`StreamingKneeEstimator`
(the reference, which offline processing keeps using: it does not import numba)."""

from __future__ import annotations

import math

import numpy as np

from kneetrack.estimators.fusion.estimator import StreamingKneeEstimator
from kneetrack.estimators.fusion.packet_kernels import angles_kernel, interval_spans_kernel, levelled_inputs_kernel
from kneetrack.estimators.fusion.verticals import CHUNK, MAX_SPAN_S, SegmentVertical

__all__ = ["CompiledKneeEstimator"]

_NO_SPANS = np.ones(0)


class CompiledKneeEstimator(StreamingKneeEstimator):
    """:class:`StreamingKneeEstimator` whose ``step`` runs compiled kernels around the filters."""

    def step(self, thigh_acc_m_s2: np.ndarray, thigh_gyr_rad_s: np.ndarray, shank_acc_m_s2: np.ndarray,
             shank_gyr_rad_s: np.ndarray, t_s: np.ndarray | None = None) -> np.ndarray:
        """Knee flexion (deg) for each sample of the packet, (n,), as ``StreamingKneeEstimator.step``."""
        ta, tg, sa, sg = (_as_rows(v) for v in (thigh_acc_m_s2, thigh_gyr_rad_s, shank_acc_m_s2, shank_gyr_rad_s))
        n = len(ta)
        if n == 0:
            return np.empty(0)
        t = None if t_s is None else np.asarray(t_s, dtype=np.float64)
        if n <= CHUNK:
            return self._block(ta, tg, sa, sg, t)
        # a long stretch (the live catch-up) in blocks: the same numbers for any split
        out, flags = np.empty(n), {k: np.empty(n, bool) for k in ("acc_rejected", "converging", "axis_ill_defined")}
        for a in range(0, n, CHUNK):
            sl = slice(a, min(n, a + CHUNK))
            out[sl] = self._block(ta[sl], tg[sl], sa[sl], sg[sl], None if t is None else t[sl])
            for k, v in self.last_flags.items():
                flags[k][sl] = v
        self.last_flags = flags
        return out

    def _block(self, ta, tg, sa, sg, t) -> np.ndarray:
        f, p = self.filters, self.params
        n = len(ta)
        spans = None
        if t is not None:
            last = math.nan if f._last_t is None else f._last_t
            s, hole = interval_spans_kernel(t, last, f.sampling_rate_hz, MAX_SPAN_S)
            spans = s if hole else None
            f._last_t = float(t[-1])
        q1 = _quaternions(f.thigh, ta, tg, spans)
        q2 = _quaternions(f.shank, sa, sg, spans)
        cal = self.calibration
        R1, R2 = f.thigh.segment_rows(cal.R_jcs_thigh), f.shank.segment_rows(cal.R_jcs_shank)
        deg, rejected, converging, ill, n_rejected, n_ill = angles_kernel(
            q1, q2, R1, R2, ta, sa, p.impact_threshold_m_s2**2, p.free_fall_threshold_m_s2**2,
            p.min_axis_tilt_sin**2, max(0, self._converging_samples() - self._n))
        self._counts["acc_rejected"] += int(n_rejected)
        self._counts["axis_ill_defined"] += int(n_ill)
        self.last_flags = {"acc_rejected": rejected, "converging": converging, "axis_ill_defined": ill}
        self._n += n
        return deg


def _as_rows(v) -> np.ndarray:
    """(n, 3) float64 (a view where it can be; the kernels take read-only and writable arrays alike)."""
    a = np.asarray(v, dtype=np.float64)
    return a if a.ndim == 2 and a.shape[1] == 3 else a.reshape(-1, 3)


def _quaternions(seg: SegmentVertical, acc: np.ndarray, gyr: np.ndarray, spans: np.ndarray | None) -> np.ndarray:
    """``SegmentVertical.step`` up to the filter's quaternions (levelled frame -> earth), (n, 4):
    the same start, rest end, switches and chunks; the levelling and interval rates compiled."""
    n = len(acc)
    if seg.R_level is None:
        seg._start(acc[0], gyr[0])
    base = seg.n_samples
    if seg.resting:
        seg._find_rest_end(base, acc, gyr)
    has_spans = spans is not None
    sp = spans if has_spans else _NO_SPANS
    R = np.ascontiguousarray(seg.R_level, dtype=np.float64)
    q = None
    for sl in seg._chunks(base, n):
        seg._switch(base + sl.start)
        prev = seg._prev_gyr
        rates, acc_l, last = levelled_inputs_kernel(R, gyr[sl], acc[sl], _NO_SPANS if prev is None else prev,
                                                    prev is not None, sp[sl] if has_spans else sp, has_spans)
        seg._prev_gyr = last
        qs = seg.vqf.updateBatch(rates, acc_l)["quat6D"]
        if sl.start == 0 and sl.stop == n:
            q = qs
        else:
            if q is None:
                q = np.empty((n, 4))
            q[sl] = qs
    seg.n_samples = base + n
    return q
