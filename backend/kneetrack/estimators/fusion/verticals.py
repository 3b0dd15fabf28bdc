"""The per-segment filters of the fusion estimator: VQF 6-D on each sensor's samples, giving
the world vertical in the sensor frame (docs/method.md, step 1 and "The start")."""

from __future__ import annotations

import copy
import os
import sys
from typing import Any

import numpy as np
from vqf import VQF

from kneetrack.estimators.fusion.params import FusionParams
from kneetrack.recording import GRAVITY_M_S2
from kneetrack.rotations import rotation_aligning

Z_UP = np.array([0.0, 0.0, 1.0])
CHUNK = 16_384  # samples per filter call (the same numbers for any chunking)


class SegmentVertical:
    """One segment: VQF 6-D on the sensor's samples turned into a levelled frame; the world
    vertical in that frame.

    The levelled frame is the sensor frame turned by ``R_level`` (the smallest rotation that
    takes the first accelerometer sample to +Z), so the filter's frame starts level, whatever
    the mounting. It does not depend on the calibration, which is applied to the output
    (``StreamingKneeEstimator``): the filters can run before the calibration is known, and
    calibration from the motion reuses their verticals.
    (Turning the input matters: VQF clips its bias estimate per axis, at 2 deg/s, so it is not
    quite rotation-equivariant, and in a levelled frame its bias estimate behaves as designed;
    in the raw frame of a sensor whose x axis points along the leg it was seen to run away.)

    The start. VQF does not trust its initial orientation: for its first ``tau_acc_s`` it
    corrects towards the running mean of the accelerations, which, once the athlete moves
    within that time, pulls the inclination off (and its bias estimate with it). So:
    - a recording whose first sample is at rest (``quiet_start_*``) averages for as long as
      the rest lasts (until the first sample past ``rest_end_*``, at most
      ``rest_max_average_s``): the best inclination a still sensor gives, and none of the motion;
    - a recording that starts in motion keeps VQF's averaging start, which suits an unknown
      orientation, and, when the gyro bias is known (calibration, standing), has no motion bias
      estimation for ``moving_start_bias_hold_s``: the large corrections of that phase would
      otherwise be read as a change of the bias, which then decays only over minutes.
    The switches depend on the samples up to them only, at fixed sample indices, so any
    packets give the same numbers.
    """

    def __init__(self, sampling_rate_hz: float, params: FusionParams, gyr_bias_rad_s: np.ndarray | None = None,
                 bias_from_standing: bool = False):
        self.vqf = VQF(1.0 / sampling_rate_hz, tauAcc=params.tau_acc_s, magDistRejectionEnabled=False,
                       biasSigmaMotion=params.bias_sigma_motion_deg_s, biasForgettingTime=params.bias_forgetting_time_s,
                       biasClip=bias_clip_deg_s(params, gyr_bias_rad_s))
        self.R_level: np.ndarray | None = None  # sensor -> levelled frame, fixed by the first sample
        self.gyr_bias_rad_s = None if gyr_bias_rad_s is None else np.asarray(gyr_bias_rad_s, float)
        # how well the bias is known: from a still calibration trial, or from a standing period of the trial itself
        self.bias_sigma_deg_s = params.standing_bias_sigma_deg_s if bias_from_standing else params.initial_bias_sigma_deg_s
        self.params = params
        self.n_samples = 0
        self._prev_gyr: np.ndarray | None = None  # the last rate fed in, levelled frame (for the next interval)
        self._segment_rows: tuple | None = None  # (R_seg, R_level, product) of the last segment_rows
        self.hold_until = 0  # sample index up to which motion bias estimation is off
        self.started_at_rest: bool | None = None  # known from the first sample
        self.resting = False  # a start at rest whose end has not been seen yet
        self.rest_end: int | None = None  # sample index at which the averaging of the rest ends
        self._ts = 1.0 / sampling_rate_hz
        self._hold_samples = int(round(params.moving_start_bias_hold_s * sampling_rate_hz))
        self._max_rest_samples = max(1, int(round(params.rest_max_average_s * sampling_rate_hz)))

    def step(self, acc_m_s2: np.ndarray, gyr_rad_s: np.ndarray, out: np.ndarray | None = None,
             spans: np.ndarray | None = None) -> np.ndarray:
        """The world vertical in the levelled frame for each sample, (n, 3) (into ``out`` if given).
        ``spans`` (n,): each sample's interval in sample periods where a stream has holes
        (:func:`interval_spans`; None: all 1)."""
        n = len(acc_m_s2)
        if n == 0:
            return np.empty((0, 3))
        if self.R_level is None:
            self._start(acc_m_s2[0], gyr_rad_s[0])
        g = np.empty((n, 3)) if out is None else out  # the vertical in input coordinates = third row of R(q)
        base = self.n_samples
        if self.resting:
            self._find_rest_end(base, acc_m_s2, gyr_rad_s)
        for sl in self._chunks(base, n):  # chunks: the filter's temporaries are reused, not faulted in anew
            self._switch(base + sl.start)
            rates = self._interval_rates(_rotate_rows(self.R_level, gyr_rad_s[sl]))
            if spans is not None:  # across a hole the mean rate acts for the hole's whole length
                rates *= spans[sl, None]
            q = self.vqf.updateBatch(rates,
                                     _rotate_rows(self.R_level, acc_m_s2[sl]))["quat6D"]  # -> earth
            w, x, y, z, out = q[:, 0], q[:, 1], q[:, 2], q[:, 3], g[sl]
            np.multiply(x, z, out=out[:, 0])
            out[:, 0] -= w * y
            out[:, 0] *= 2.0
            np.multiply(y, z, out=out[:, 1])
            out[:, 1] += w * x
            out[:, 1] *= 2.0
            np.multiply(x, x, out=out[:, 2])
            out[:, 2] += y * y
            out[:, 2] *= -2.0
            out[:, 2] += 1.0
        self.n_samples = base + n
        return g

    def _interval_rates(self, gyr: np.ndarray) -> np.ndarray:
        """The mean rate over each sample interval (t[k-1], t[k]] from the rates at the samples
        (trapezoid rule), in place: what VQF integrates to reach sample k. Fed the rates at the
        samples themselves, it would integrate each interval with its end rate and run half a
        sample early (5 ms at 100 Hz; docs/method.md, step 1). The first sample has no interval
        before it and is kept."""
        last = gyr[-1].copy()
        prev = gyr[0] if self._prev_gyr is None else self._prev_gyr
        gyr[1:] += gyr[:-1].copy()
        gyr[0] += prev
        gyr *= 0.5
        self._prev_gyr = last
        return gyr

    def _start(self, acc0_m_s2: np.ndarray, gyr0_rad_s: np.ndarray) -> None:
        """The levelled frame from the first sample, and how the filter starts (class docs)."""
        p = self.params
        self.R_level = rotation_aligning(acc0_m_s2, Z_UP)
        rate = np.asarray(gyr0_rad_s, float) - (0.0 if self.gyr_bias_rad_s is None else self.gyr_bias_rad_s)
        acc_norm = float(np.linalg.norm(acc0_m_s2))
        if self.gyr_bias_rad_s is not None:  # known: from a still trial or a standing period
            self.vqf.setBiasEstimate(np.ascontiguousarray(self.R_level @ self.gyr_bias_rad_s),
                                     float(np.radians(self.bias_sigma_deg_s)))  # VQF takes rad/s
        self.started_at_rest = bool(abs(acc_norm - GRAVITY_M_S2) < p.quiet_start_acc_m_s2
                                    and np.linalg.norm(rate) < p.quiet_start_gyr_rad_s)
        if self.started_at_rest:
            self.resting = True  # averaging beyond the cap is never ended by VQF itself
            self.vqf.setTauAcc((self._max_rest_samples + 2) * self._ts)
        elif self.gyr_bias_rad_s is not None:  # with no bias known, VQF must estimate it from the start
            self.hold_until = self._hold_samples

    def _find_rest_end(self, base: int, acc: np.ndarray, gyr: np.ndarray) -> None:
        """The first sample of this packet (after ``base`` earlier ones) that moves, or the cap."""
        p = self.params
        k = max(0, self._max_rest_samples - base)  # the samples within the cap
        acc, gyr = acc[:k], gyr[:k]
        rate = gyr if self.gyr_bias_rad_s is None else gyr - self.gyr_bias_rad_s
        moving = ((np.einsum("ij,ij->i", rate, rate) > p.rest_end_gyr_rad_s**2)
                  | (np.abs(np.sqrt(np.einsum("ij,ij->i", acc, acc)) - GRAVITY_M_S2) > p.rest_end_acc_m_s2))
        hits = np.flatnonzero(moving)
        if len(hits):
            self.rest_end, self.resting = base + int(hits[0]), False
        elif base + len(acc) >= self._max_rest_samples:  # (acc was cut at the cap)
            self.rest_end, self.resting = self._max_rest_samples, False

    def _switch(self, i: int) -> None:
        """Filter settings from sample i on (each call is a no-op unless a setting changes)."""
        if i == self.rest_end:
            self._end_averaging()
        known = self.gyr_bias_rad_s is not None
        self.vqf.setMotionBiasEstEnabled(i >= self.hold_until and (self.params.motion_bias_with_known_bias or not known))

    def _end_averaging(self) -> None:
        """VQF's accelerometer low-pass: from the mean of the rest to steady filtering at
        ``tau_acc_s`` (what VQF itself does once its averaging time is over)."""
        self.vqf.setTauAcc(self.params.tau_acc_s)  # while averaging, this changes no state
        state = self.vqf.state
        lp = np.asarray(state["accLpState"], float)  # averaging: (NaN, count, sum x, sum y, sum z, -)
        if not np.isnan(lp[0]) or not lp[1] > 0:
            return
        mean = lp[2:5] / lp[1]
        b, a = self.vqf.coeffs["accLpB"], self.vqf.coeffs["accLpA"]
        new = np.empty(6)  # per axis k, VQF's filterInitialState at (2k, 2k+1)
        new[0::2], new[1::2] = mean * (1.0 - b[0]), mean * (b[2] - a[1])
        state["accLpState"], state["lastAccLp"] = new, mean
        self.vqf.state = state

    def _chunks(self, base: int, n: int):
        """Slices of a packet of n samples that follows ``base`` earlier ones: at most CHUNK
        long, and split where a setting changes (the end of the rest, the bias hold), so any
        packetisation switches the filter at the same sample."""
        switches = [self.hold_until] + ([] if self.rest_end is None else [self.rest_end])
        start = 0
        while start < n:
            stop = min(n, start + CHUNK)
            for k in switches:
                if base + start < k < base + stop:
                    stop = min(stop, k - base)
            yield slice(start, stop)
            start = stop

    def to_sensor(self, g_levelled: np.ndarray) -> np.ndarray:
        """Verticals from ``step`` in sensor coordinates."""
        return np.asarray(g_levelled) @ self.R_level

    def segment_rows(self, R_seg_sensor: np.ndarray) -> np.ndarray:
        """The sensor -> segment rotation expressed on the levelled frame's vectors. Computed once
        per (rotation, levelling) pair of objects: the live estimator asks for it on every packet.
        (Neither is changed in place anywhere: a new calibration or levelling is a new array.)"""
        cached = self._segment_rows
        if cached is None or cached[0] is not R_seg_sensor or cached[1] is not self.R_level:
            cached = (R_seg_sensor, self.R_level, np.asarray(R_seg_sensor) @ self.R_level.T)
            self._segment_rows = cached
        return cached[2]

    def get_state(self) -> dict[str, Any]:
        return {"vqf": copy.deepcopy(self.vqf.state), "R_level": None if self.R_level is None else self.R_level.copy(),
                "n_samples": self.n_samples, "hold_until": self.hold_until, "resting": self.resting,
                "prev_gyr": None if self._prev_gyr is None else self._prev_gyr.copy(),
                "started_at_rest": self.started_at_rest,
                "rest_end": self.rest_end, "tau_acc_s": self.vqf.params["tauAcc"],
                "motion_bias": self.vqf.params["motionBiasEstEnabled"]}

    def set_state(self, state: dict[str, Any]) -> None:
        # VQF's settings are not in its state: set them first (changing them adapts the state)
        self.vqf.setTauAcc(float(state.get("tau_acc_s", self.params.tau_acc_s)))
        self.vqf.setMotionBiasEstEnabled(bool(state.get("motion_bias", True)))
        self.vqf.state = copy.deepcopy(state["vqf"])
        self.R_level = None if state["R_level"] is None else np.array(state["R_level"], float)
        self.n_samples = int(state.get("n_samples", 0))
        self._prev_gyr = None if state.get("prev_gyr") is None else np.array(state["prev_gyr"], float)
        self.hold_until = int(state.get("hold_until", 0))
        self.resting = bool(state.get("resting", False))
        self.started_at_rest = state.get("started_at_rest")
        self.rest_end = None if state.get("rest_end") is None else int(state["rest_end"])


def bias_clip_deg_s(params: FusionParams, gyr_bias_rad_s: np.ndarray | None) -> float:
    """VQF's ``biasClip``: the largest gyro bias it estimates, per axis of the levelled frame. A
    bias beyond it is clipped, and the rest of it is then read from the accelerometer as a tilt
    (bias error x tau_acc; docs/method.md, step 1). At least ``params.bias_clip_deg_s``, and room
    for a known bias plus ``params.bias_clip_margin_deg_s`` of change."""
    known = 0.0 if gyr_bias_rad_s is None else float(np.degrees(np.linalg.norm(gyr_bias_rad_s)))
    return max(params.bias_clip_deg_s, known + params.bias_clip_margin_deg_s)


def _rotate_rows(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(R @ v_i) for each row v_i, element-wise (no BLAS), so any packet split of the
    data gives bit-identical results. Returns a C-contiguous (n, len(R)) array.

    Each element is ``(v_i0 R_k0 + v_i1 R_k1) + v_i2 R_k2`` (R's rows may be fewer than 3),
    computed for all rows and outputs at once by broadcasting: 5 numpy calls per packet, not 15
    (on 20-sample live packets the calls, not the arithmetic, are the cost)."""
    Rt = R.T  # (3, k): column j of R as a row
    out = v[:, 0:1] * Rt[0]
    out += v[:, 1:2] * Rt[1]
    out += v[:, 2:3] * Rt[2]
    return out


class SensorVerticals:
    """The two segments' filters; long packets run thigh and shank on two cores."""

    def __init__(self, sampling_rate_hz: float, params: FusionParams, gyr_bias_thigh_rad_s: np.ndarray | None = None,
                 gyr_bias_shank_rad_s: np.ndarray | None = None, bias_from_standing: bool = False):
        self.params = params
        self.sampling_rate_hz = float(sampling_rate_hz)
        self._last_t: float | None = None  # the last sample's time, when times are given (holes)
        self.thigh = SegmentVertical(sampling_rate_hz, params, gyr_bias_thigh_rad_s, bias_from_standing)
        self.shank = SegmentVertical(sampling_rate_hz, params, gyr_bias_shank_rad_s, bias_from_standing)

    def step(self, ta: np.ndarray, tg: np.ndarray, sa: np.ndarray, sg: np.ndarray,
             t_s: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """With the samples' times ``t_s``, a hole in the stream (samples that never arrived, a
        reported gap of a live stream) is integrated over its real length (:func:`interval_spans`)
        instead of as one sample period: no sample is made up, the rotation during the hole is the
        mean rate of its two ends times its length."""
        spans = None
        if t_s is not None and len(t_s):
            spans = interval_spans(np.asarray(t_s, float), self._last_t, self.sampling_rate_hz)
            self._last_t = float(t_s[-1])
        if len(ta) >= self.params.parallel_min_samples and _can_fork():
            return self._in_parallel(ta, tg, sa, sg, spans)
        return self.thigh.step(ta, tg, spans=spans), self.shank.step(sa, sg, spans=spans)

    def _in_parallel(self, ta, tg, sa, sg, spans=None) -> tuple[np.ndarray, np.ndarray]:
        """The shank filter in a forked child while the thigh runs here (VQF holds the GIL, so
        threads would not overlap). Same arithmetic as the serial path, so the same numbers. The
        child writes the verticals into shared memory and hands back the shank filter's state
        through a pipe, so streaming can continue afterwards."""
        import mmap
        import pickle

        shared = mmap.mmap(-1, max(1, len(sa)) * 3 * 8)
        g2 = np.frombuffer(shared, dtype=np.float64, count=len(sa) * 3).reshape(-1, 3)
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # child: compute, send, leave without running any parent cleanup
            try:
                self.shank.step(sa, sg, out=g2, spans=spans)
                payload = pickle.dumps(self.shank.get_state(), protocol=5)
                with os.fdopen(w, "wb") as fh:
                    fh.write(payload)
            finally:
                os._exit(0)
        os.close(w)
        try:
            g1 = self.thigh.step(ta, tg, spans=spans)
            with os.fdopen(r, "rb") as fh:
                payload = fh.read()
        finally:
            os.waitpid(pid, 0)
        try:
            state = pickle.loads(payload)
        except Exception:  # the child failed: the shank filter here is untouched, run it here
            return g1, self.shank.step(sa, sg, spans=spans)
        self.shank.set_state(state)
        return g1, g2

    def get_state(self) -> dict[str, Any]:
        return {"thigh": self.thigh.get_state(), "shank": self.shank.get_state(), "last_t": self._last_t}

    def set_state(self, state: dict[str, Any]) -> None:
        self.thigh.set_state(state["thigh"])
        self.shank.set_state(state["shank"])
        self._last_t = state.get("last_t")


MAX_SPAN_S = 0.5  # a longer hole is not bridged (the filters start over from what follows, as before)


def interval_spans(t_s: np.ndarray, last_t_s: float | None, sampling_rate_hz: float) -> np.ndarray | None:
    """Each sample's interval since the one before it, in sample periods, where that is a hole
    (more than 1.5 periods, at most ``MAX_SPAN_S``): (n,) with 1 elsewhere; None when there is no
    hole (the filters then run exactly as without times)."""
    prev = t_s[0] - 1.0 / sampling_rate_hz if last_t_s is None else last_t_s
    dt_periods = np.diff(t_s, prepend=prev) * sampling_rate_hz
    hole = (dt_periods > 1.5) & (dt_periods <= MAX_SPAN_S * sampling_rate_hz)
    if not hole.any():
        return None
    return np.where(hole, dt_periods, 1.0)


def _can_fork() -> bool:
    """Fork only on Linux, only from a single-threaded process (the CLI: forking a server with
    other threads running could copy a lock some thread holds), and only when this process may
    use a second CPU (pinned to one, the child would only take turns with the parent)."""
    import threading

    return (hasattr(os, "fork") and sys.platform.startswith("linux") and threading.active_count() == 1
            and len(os.sched_getaffinity(0)) > 1)
