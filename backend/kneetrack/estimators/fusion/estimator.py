"""Causal knee-angle estimator with one core for streams and batches.

``StreamingKneeEstimator.step`` takes any packet of samples (1 to millions) and returns the
knee angle of each; ``batch`` is one ``step`` over a whole recording, so the two give the
same numbers for any split of the data into packets (tests/test_fusion.py checks it).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from kneetrack.calibration import Calibration
from kneetrack.estimators.fusion.params import FusionParams
from kneetrack.estimators.fusion.verticals import CHUNK as _CHUNK
from kneetrack.estimators.fusion.verticals import SensorVerticals, _rotate_rows
from kneetrack.recording import Recording

__all__ = ["StreamingKneeEstimator", "flexion_from_sensor_verticals"]


def flexion_from_sensor_verticals(g_thigh_sensor: np.ndarray, g_shank_sensor: np.ndarray, R_thigh: np.ndarray,
                                  R_shank: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hinge knee angle (rad) and the verticals' squared length off the flexion axis (for the
    health flag) from the verticals in each sensor's frame and the rotations from those frames
    to the segment frames (row 0 = flexion axis): only the segment y and z components are needed."""
    # segment y and z of each vertical, both at once (element-wise sums, no BLAS: any packet split gives the same bits)
    yz1, yz2 = _rotate_rows(R_thigh[1:3], g_thigh_sensor), _rotate_rows(R_shank[1:3], g_shank_sensor)
    y1, z1, y2, z2 = yz1[:, 0], yz1[:, 1], yz2[:, 0], yz2[:, 1]  # (views; reused as scratch below)
    cross, dot, tmp = y1 * z2, z1 * z2, z1 * y2  # in place from here: fewer fresh pages
    cross -= tmp
    np.multiply(y1, y2, out=tmp)
    dot += tmp
    eta = np.arctan2(cross, dot, out=cross)
    np.multiply(y1, y1, out=tmp)
    np.multiply(z1, z1, out=dot)
    tmp += dot  # |thigh vertical off the axis|^2
    np.multiply(y2, y2, out=dot)
    np.multiply(z2, z2, out=y1)
    dot += y1
    return eta, np.minimum(tmp, dot, out=tmp)


class StreamingKneeEstimator:
    """Causal knee flexion from thigh and shank samples, packet by packet."""

    def __init__(self, calibration: Calibration, sampling_rate_hz: float, params: FusionParams | dict | None = None,
                 filters: SensorVerticals | None = None):
        if isinstance(params, dict):
            params = FusionParams(**params)
        self.params = params or FusionParams()
        self.calibration = calibration
        self.sampling_rate_hz = float(sampling_rate_hz)
        self.filters = filters or SensorVerticals(sampling_rate_hz, self.params, calibration.gyr_bias_thigh_rad_s,
                                                  calibration.gyr_bias_shank_rad_s,
                                                  bias_from_standing=calibration.source == "motion")
        self._n = 0
        self._counts = {"acc_rejected": 0, "axis_ill_defined": 0}
        self.last_flags: dict[str, np.ndarray] = {}

    def step(self, thigh_acc_m_s2: np.ndarray, thigh_gyr_rad_s: np.ndarray, shank_acc_m_s2: np.ndarray,
             shank_gyr_rad_s: np.ndarray, t_s: np.ndarray | None = None) -> np.ndarray:
        """Knee flexion (deg) for each sample of the packet, (n,). With the samples' times ``t_s``,
        holes in the stream are integrated over their length (``SensorVerticals.step``)."""
        ta, tg, sa, sg = (np.asarray(v, dtype=np.float64).reshape(-1, 3) for v in
                          (thigh_acc_m_s2, thigh_gyr_rad_s, shank_acc_m_s2, shank_gyr_rad_s))
        if len(ta) == 0:
            return np.empty(0)
        g1, g2 = self.filters.step(ta, tg, sa, sg, t_s=t_s)
        return self.angles(g1, g2, ta, sa)

    def angles(self, g_thigh_sensor: np.ndarray, g_shank_sensor: np.ndarray, thigh_acc_m_s2: np.ndarray,
               shank_acc_m_s2: np.ndarray) -> np.ndarray:
        """Knee flexion (deg) from the verticals ``self.filters`` gave for these samples (in their
        levelled frames; the filters may have run before the calibration was known, e.g. to
        calibrate from the motion)."""
        cal, f = self.calibration, self.filters
        R1, R2 = f.thigh.segment_rows(cal.R_jcs_thigh), f.shank.segment_rows(cal.R_jcs_shank)
        n = len(g_thigh_sensor)
        eta, tilt_sq = np.empty(n), np.empty(n)
        for start in range(0, n, _CHUNK):  # in chunks: the temporaries are reused, not faulted in anew
            sl = slice(start, min(n, start + _CHUNK))
            eta[sl], tilt_sq[sl] = flexion_from_sensor_verticals(g_thigh_sensor[sl], g_shank_sensor[sl], R1, R2)
        self._update_flags(thigh_acc_m_s2, shank_acc_m_s2, tilt_sq)
        self._n += n
        return np.degrees(eta, out=eta)

    def _update_flags(self, ta: np.ndarray, sa: np.ndarray, tilt_sq: np.ndarray) -> None:
        p = self.params
        hi, lo = p.impact_threshold_m_s2**2, p.free_fall_threshold_m_s2**2
        rejected = np.empty(len(ta), bool)
        for start in range(0, len(ta), _CHUNK):
            sl = slice(start, start + _CHUNK)
            n1, n2 = np.einsum("ij,ij->i", ta[sl], ta[sl]), np.einsum("ij,ij->i", sa[sl], sa[sl])  # squared norms
            rejected[sl] = (np.maximum(n1, n2) > hi) | (np.minimum(n1, n2) < lo)
        ill = tilt_sq < p.min_axis_tilt_sin**2
        converging = np.zeros(len(ta), bool)  # the samples with index < the converging phase
        converging[: max(0, self._converging_samples() - self._n)] = True
        # (count_nonzero, not .sum(): on a 20-sample live packet the reduction's call cost 5x as much)
        self._counts["acc_rejected"] += int(np.count_nonzero(rejected))
        self._counts["axis_ill_defined"] += int(np.count_nonzero(ill))
        self.last_flags = {"acc_rejected": rejected, "converging": converging, "axis_ill_defined": ill}

    def _converging_samples(self) -> int:
        """A filter that started at rest knows its inclination (the averaged rest); one that
        started in motion converges for ``converging_s`` (on the simulator its error falls from
        ~12 deg in the first 2 s to ~2 deg by 5 s: docs/accuracy.md, recordings that start mid-motion)."""
        f = self.filters
        if f.thigh.started_at_rest is not False and f.shank.started_at_rest is not False:
            return 0
        return int(np.ceil(self.params.converging_s * self.sampling_rate_hz))

    @property
    def health(self) -> dict[str, Any]:
        n = max(self._n, 1)
        return {
            "n_samples": self._n,
            "converging": self._n < self._converging_samples(),
            "converging_s": self._converging_samples() / self.sampling_rate_hz,
            "acc_rejected_fraction": self._counts["acc_rejected"] / n,
            "axis_ill_defined_fraction": self._counts["axis_ill_defined"] / n,
            "calibration_source": self.calibration.source,
            "calibration_confidence": self.calibration.confidence,
        }

    def get_state(self) -> dict[str, Any]:
        """A copy of everything needed to resume (e.g. after a server restart)."""
        return {
            "filters": self.filters.get_state(),
            "n": self._n,
            "counts": dict(self._counts),
            "params": asdict(self.params),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self.filters.set_state(state["filters"])
        self._n = int(state["n"])
        self._counts = dict(state["counts"])

    def batch(self, rec: Recording) -> np.ndarray:
        """The whole recording in one packet (same numbers as any packetisation)."""
        return self.step(rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s, rec.t_s)
