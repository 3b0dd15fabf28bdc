"""Causal knee-angle estimator with one core for streams and batches.

``StreamingKneeEstimator.step`` takes any packet of samples (1 to millions) and returns the
knee angle of each; ``batch`` is one ``step`` over a whole recording, so the two give the
same numbers for any split of the data into packets (tests/test_fusion.py checks it).
"""

from __future__ import annotations

import copy
import os
import sys
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from vqf import VQF

from kneetrack.calibration import Calibration
from kneetrack.recording import GRAVITY_M_S2, Recording
from kneetrack.rotations import rotation_aligning

Z_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class FusionParams:
    """Parameters of the fusion estimator (defaults used everywhere unless stated)."""

    tau_acc_s: float = 3.0  # VQF accelerometer time constant
    converging_s: float = 3.0  # health: the filter is still converging this long after start
    impact_threshold_m_s2: float = 3.0 * GRAVITY_M_S2  # |acc| above: impact
    free_fall_threshold_m_s2: float = 0.3 * GRAVITY_M_S2  # |acc| below: flight / free fall
    min_axis_tilt_sin: float = 0.3  # |flexion axis x vertical| below: angle ill-defined
    initial_bias_sigma_deg_s: float = 0.2  # confidence in the calibration's gyro bias
    parallel_min_samples: int = 200_000  # packets this long run thigh and shank on two cores


class _SegmentInclination:
    """One segment: VQF 6-D on the sensor data rotated into the segment frame.

    The data are pre-rotated by ``R_pre @ R_seg_sensor`` where R_pre levels the first
    accelerometer sample, so VQF starts close to the truth and needs no long convergence.
    Returns the world vertical in segment coordinates, (n, 3).
    """

    def __init__(self, R_seg_sensor: np.ndarray, sampling_rate_hz: float, params: FusionParams,
                 gyr_bias_rad_s: np.ndarray | None = None):
        self.R_seg_sensor = np.asarray(R_seg_sensor, float)
        self.vqf = VQF(1.0 / sampling_rate_hz, tauAcc=params.tau_acc_s, magDistRejectionEnabled=False)
        self.R_pre: np.ndarray | None = None
        self.gyr_bias_rad_s = None if gyr_bias_rad_s is None else np.asarray(gyr_bias_rad_s, float)
        self.bias_sigma_deg_s = params.initial_bias_sigma_deg_s

    def step(self, acc_m_s2: np.ndarray, gyr_rad_s: np.ndarray) -> np.ndarray:
        if self.R_pre is None:
            self.R_pre = rotation_aligning(self.R_seg_sensor @ acc_m_s2[0], Z_UP)
            self.R_in_sensor = self.R_pre @ self.R_seg_sensor  # sensor -> VQF input frame
            if self.gyr_bias_rad_s is not None:  # known from the still-standing calibration
                b_in = self.R_in_sensor @ self.gyr_bias_rad_s
                self.vqf.setBiasEstimate(np.ascontiguousarray(b_in), self.bias_sigma_deg_s)
        R_in = self.R_pre
        out = self.vqf.updateBatch(
            _rotate_rows(self.R_in_sensor, gyr_rad_s), _rotate_rows(self.R_in_sensor, acc_m_s2)
        )
        q = out["quat6D"]  # input frame -> earth
        w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
        # vertical in input-frame coordinates = third row of R(q)
        g_in = np.empty((len(q), 3))
        g_in[:, 0] = 2 * (x * z - w * y)
        g_in[:, 1] = 2 * (y * z + w * x)
        g_in[:, 2] = 1 - 2 * (x * x + y * y)
        return _rotate_rows(R_in.T, g_in)  # back to segment coordinates (R_pre^T g)

    def get_state(self) -> dict[str, Any]:
        return {"vqf": copy.deepcopy(self.vqf.state), "R_pre": None if self.R_pre is None else self.R_pre.copy()}

    def set_state(self, state: dict[str, Any]) -> None:
        self.vqf.state = copy.deepcopy(state["vqf"])
        self.R_pre = None if state["R_pre"] is None else np.array(state["R_pre"], float)
        if self.R_pre is not None:
            self.R_in_sensor = self.R_pre @ self.R_seg_sensor


def _can_fork() -> bool:
    """Fork only on Linux and only from a single-threaded process (the CLI): forking a server
    with other threads running could copy a lock some thread holds."""
    import threading

    return hasattr(os, "fork") and sys.platform.startswith("linux") and threading.active_count() == 1


def _rotate_rows(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(R @ v_i) for each row v_i, element-wise (no BLAS), so any packet split of the
    data gives bit-identical results. Returns a C-contiguous (n, 3) array."""
    out = np.empty((len(v), 3))
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    for i in range(3):
        out[:, i] = x * R[i, 0] + y * R[i, 1] + z * R[i, 2]
    return out


def flexion_from_verticals(g_thigh: np.ndarray, g_shank: np.ndarray) -> np.ndarray:
    """Hinge knee angle (rad) from the world vertical in each segment frame (x = flexion axis).

    alpha = atan2(g_y, g_z) is the angle of the vertical about x; for a hinge about x the
    shank sees the vertical turned by -flexion, so flexion = alpha_thigh - alpha_shank.
    """
    # a1 - a2 in one atan2 of the 2-D cross and dot products of (g_y, g_z), in (-pi, pi]
    y1, z1, y2, z2 = g_thigh[:, 1], g_thigh[:, 2], g_shank[:, 1], g_shank[:, 2]
    return np.arctan2(y1 * z2 - z1 * y2, z1 * z2 + y1 * y2)


class StreamingKneeEstimator:
    """Causal knee flexion from thigh and shank samples, packet by packet."""

    def __init__(self, calibration: Calibration, sampling_rate_hz: float, params: FusionParams | dict | None = None):
        if isinstance(params, dict):
            params = FusionParams(**params)
        self.params = params or FusionParams()
        self.calibration = calibration
        self.sampling_rate_hz = float(sampling_rate_hz)
        self._thigh = _SegmentInclination(calibration.R_jcs_thigh, sampling_rate_hz, self.params,
                                          calibration.gyr_bias_thigh_rad_s)
        self._shank = _SegmentInclination(calibration.R_jcs_shank, sampling_rate_hz, self.params,
                                          calibration.gyr_bias_shank_rad_s)
        self._n = 0
        self._counts = {"acc_rejected": 0, "axis_ill_defined": 0}
        self.last_flags: dict[str, np.ndarray] = {}

    def step(self, thigh_acc_m_s2: np.ndarray, thigh_gyr_rad_s: np.ndarray, shank_acc_m_s2: np.ndarray,
             shank_gyr_rad_s: np.ndarray) -> np.ndarray:
        """Knee flexion (deg) for each sample of the packet, (n,)."""
        ta, tg, sa, sg = (np.asarray(v, dtype=np.float64).reshape(-1, 3) for v in
                          (thigh_acc_m_s2, thigh_gyr_rad_s, shank_acc_m_s2, shank_gyr_rad_s))
        n = len(ta)
        if n == 0:
            return np.empty(0)
        if n >= self.params.parallel_min_samples and _can_fork():
            g1, g2 = self._both_segments_in_parallel(ta, tg, sa, sg)
        else:
            g1 = self._thigh.step(ta, tg)
            g2 = self._shank.step(sa, sg)
        angle_deg = np.degrees(flexion_from_verticals(g1, g2))
        self._update_flags(ta, sa, g1, g2)
        self._n += n
        return angle_deg

    def _both_segments_in_parallel(self, ta, tg, sa, sg) -> tuple[np.ndarray, np.ndarray]:
        """The shank filter in a forked child while the thigh runs here (VQF holds the GIL, so
        threads would not overlap). Same arithmetic as the serial path, so the same numbers; the
        child also hands back the shank filter's state, so streaming can continue afterwards."""
        import pickle

        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # child: compute, send, leave without running any parent cleanup
            try:
                g2 = self._shank.step(sa, sg)
                payload = pickle.dumps((g2, self._shank.get_state()), protocol=5)
                with os.fdopen(w, "wb") as fh:
                    fh.write(payload)
            finally:
                os._exit(0)
        os.close(w)
        try:
            g1 = self._thigh.step(ta, tg)
            with os.fdopen(r, "rb") as fh:
                payload = fh.read()
        finally:
            os.waitpid(pid, 0)
        try:
            g2, state = pickle.loads(payload)
        except Exception:  # the child failed: the shank filter here is untouched, run it here
            return g1, self._shank.step(sa, sg)
        self._shank.set_state(state)
        return g1, g2

    def _update_flags(self, ta: np.ndarray, sa: np.ndarray, g1: np.ndarray, g2: np.ndarray) -> None:
        p = self.params
        n1, n2 = np.linalg.norm(ta, axis=1), np.linalg.norm(sa, axis=1)
        rejected = (np.maximum(n1, n2) > p.impact_threshold_m_s2) | (np.minimum(n1, n2) < p.free_fall_threshold_m_s2)
        tilt = np.minimum(np.hypot(g1[:, 1], g1[:, 2]), np.hypot(g2[:, 1], g2[:, 2]))
        ill = tilt < p.min_axis_tilt_sin
        idx = self._n + np.arange(len(ta))
        converging = idx < p.converging_s * self.sampling_rate_hz
        self._counts["acc_rejected"] += int(rejected.sum())
        self._counts["axis_ill_defined"] += int(ill.sum())
        self.last_flags = {"acc_rejected": rejected, "converging": converging, "axis_ill_defined": ill}

    @property
    def health(self) -> dict[str, Any]:
        n = max(self._n, 1)
        conf = self.calibration.quality.get("confidence")
        return {
            "n_samples": self._n,
            "converging": self._n < self.params.converging_s * self.sampling_rate_hz,
            "acc_rejected_fraction": self._counts["acc_rejected"] / n,
            "axis_ill_defined_fraction": self._counts["axis_ill_defined"] / n,
            "calibration_source": self.calibration.source,
            "calibration_confidence": conf,
        }

    def get_state(self) -> dict[str, Any]:
        """A copy of everything needed to resume (e.g. after a server restart)."""
        return {
            "thigh": self._thigh.get_state(),
            "shank": self._shank.get_state(),
            "n": self._n,
            "counts": dict(self._counts),
            "params": asdict(self.params),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self._thigh.set_state(state["thigh"])
        self._shank.set_state(state["shank"])
        self._n = int(state["n"])
        self._counts = dict(state["counts"])

    def batch(self, rec: Recording) -> np.ndarray:
        """The whole recording in one packet (same numbers as any packetisation)."""
        return self.step(rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s)
