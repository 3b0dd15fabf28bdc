"""Functional sensor-to-segment alignment (Jakob et al. 2013, section 2.2, after Favre 2009).

Still standing (10 s, straight legs) gives the vertical of each sensor: R_Z1, R_Z2
map the mean specific force (gravity, pointing up) onto Z = (0, 0, 1). The straight-leg
lateral AA-rotation (20 s) rotates thigh and shank together about one antero-posterior
axis: eq. 2 gives the Favre-weighted misalignment beta between the two sensors' horizontal
frames and eq. 3 the rotation R_XY that aligns the shank with the thigh.

Deviation from the paper (written down in docs/method.md): the paper leaves the heading of
the joint coordinate system (JCS) implicit. We define it from the AA-rotation axis: that
axis is antero-posterior, so it becomes +Y (anterior) and X = Y x Z is medio-lateral, as
eq. 15 (projection on the Y-Z plane) assumes. The sign of Y comes from the first movement
of the AA trial, which is an abduction (the foot moves laterally): for a right leg the
angular rate of an abduction points posterior, for a left leg anterior. So the final
sensor-to-JCS rotations are ``C_thigh = R_H @ R_Z1`` and ``C_shank = R_H @ R_XY @ R_Z2``.

All functions are pure (numpy in, numbers out) and return JSON-safe quality reports.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np

from kneetrack.errors import CalibrationError
from kneetrack.recording import Recording, Side
from kneetrack.rotations import rot_z, rotation_aligning

Z_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class CalibrationLimits:
    """Thresholds for refusing a calibration motion (documented in docs/method.md)."""

    still_min_duration_s: float = 3.0
    still_max_gyr_rms_deg_s: float = 6.0  # gyro RMS about its mean; quiet standing is ~1-2 deg/s
    still_max_acc_norm_sd_m_s2: float = 0.35
    aa_min_duration_s: float = 5.0
    aa_min_peak_rate_deg_s: float = 20.0
    aa_min_range_deg: float = 10.0
    aa_min_axis_consistency: float = 0.80
    aa_max_beta_spread_deg: float = 20.0
    aa_max_rate_ratio_mismatch: float = 0.35  # | |w_shank|/|w_thigh| - 1 | when rigidly coupled
    swap_acc_ratio: float = 0.7  # thigh dynamic acc / shank dynamic acc above 1/0.7 -> swapped


@dataclass(frozen=True)
class StillCalibration:
    R_Z_thigh: np.ndarray
    R_Z_shank: np.ndarray
    gyr_mean_thigh_rad_s: np.ndarray
    gyr_mean_shank_rad_s: np.ndarray
    quality: dict[str, Any]


def _floats(v: Any) -> tuple[float, ...]:
    return tuple(float(x) for x in v)


# The quality keys other code decides on: typed fields of Calibration, each with how it is read from
# the report's JSON value and written back to it (same key, same value as the report always had).
_DECIDED_ON: dict[str, tuple[Callable[[Any], Any], Callable[[Any], Any]]] = {
    "confidence": (float, float),
    "zero_deg": (float, float),
    "standing_s": (_floats, list),
    "on_leg_from_s": (float, float),
    "on_leg_until_s": (float, float),
    "segments": (dict, dict),
    "warnings": (lambda v: tuple(str(w) for w in v), list),
    "axis_sign_rule": (str, str),
    "axis_sign_margin": (float, float),
    "sensor_roles_margin": (float, float),
    "hinge_fit_relative": (float, float),
    "axis_split_half_deg": (_floats, list),
    "axis_horizontal_prior": (str, str),
}


@dataclass(frozen=True)
class Calibration:
    """Sensor-to-JCS rotations for thigh and shank plus the quality of the motions used.

    ``R_jcs_thigh`` maps thigh-sensor coordinates to the JCS (X medio-lateral = flexion axis,
    Y anterior, Z up); likewise ``R_jcs_shank``. ``source`` says how it was obtained
    ("still+aa", "auto", "motion").

    ``quality`` is the report (JSON-safe, shown and stored as it is). What code decides on is in
    typed fields (None: not known for this calibration), which the report carries under the same
    keys: a field given wins over the report's copy, a field not given is read from the report
    (so ``from_dict`` loads any stored calibration). Change them with ``dataclasses.replace(cal,
    zero_deg=...)``, never through ``quality``.

    Typed fields: ``confidence`` (0-1, a calibration from the motion), ``zero_deg`` (the zero built
    into ``R_jcs_shank``, ``with_zero``), ``standing_s`` (t0, t1 of the standing period that gave
    the zero), ``on_leg_from_s``/``on_leg_until_s`` (the span the sensors were on the leg),
    ``segments`` (the still and AA segments found inside the trial, ``--calibration auto``),
    ``warnings``, and the motion fit's ``axis_sign_rule``, ``axis_sign_margin``,
    ``sensor_roles_margin``, ``hinge_fit_relative``, ``axis_split_half_deg`` (thigh, shank) and
    ``axis_horizontal_prior``.
    """

    R_jcs_thigh: np.ndarray
    R_jcs_shank: np.ndarray
    side: Side
    quality: dict[str, Any] = field(default_factory=dict)
    source: str = "still+aa"
    gyr_bias_thigh_rad_s: np.ndarray | None = None
    gyr_bias_shank_rad_s: np.ndarray | None = None
    _: KW_ONLY
    confidence: float | None = None
    zero_deg: float | None = None
    standing_s: tuple[float, float] | None = None
    on_leg_from_s: float | None = None
    on_leg_until_s: float | None = None
    segments: dict[str, Any] | None = None
    warnings: tuple[str, ...] | None = None
    axis_sign_rule: str | None = None
    axis_sign_margin: float | None = None
    sensor_roles_margin: float | None = None
    hinge_fit_relative: float | None = None
    axis_split_half_deg: tuple[float, float] | None = None
    axis_horizontal_prior: str | None = None

    def __post_init__(self) -> None:
        report = dict(self.quality)  # a copy: the caller's dict is left alone
        for name, (read, write) in _DECIDED_ON.items():
            value = getattr(self, name)
            if value is None:
                if report.get(name) is not None:
                    object.__setattr__(self, name, read(report[name]))
            else:
                value = read(value)
                object.__setattr__(self, name, value)
                report[name] = write(value)
        object.__setattr__(self, "quality", report)

    @property
    def flexion_axis_thigh(self) -> np.ndarray:
        """The JCS X axis (flexion axis) in thigh-sensor coordinates."""
        return self.R_jcs_thigh[0].copy()

    @property
    def flexion_axis_shank(self) -> np.ndarray:
        return self.R_jcs_shank[0].copy()

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "R_jcs_thigh": np.asarray(self.R_jcs_thigh).tolist(),
            "R_jcs_shank": np.asarray(self.R_jcs_shank).tolist(),
            "side": self.side,
            "quality": self.quality,
            "source": self.source,
        }
        for seg in ("thigh", "shank"):
            b = getattr(self, f"gyr_bias_{seg}_rad_s")
            d[f"gyr_bias_{seg}_rad_s"] = None if b is None else np.asarray(b).tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Calibration:
        def opt(key: str) -> np.ndarray | None:
            return None if d.get(key) is None else np.asarray(d[key], float)

        return cls(
            R_jcs_thigh=np.asarray(d["R_jcs_thigh"], float),
            R_jcs_shank=np.asarray(d["R_jcs_shank"], float),
            side=d.get("side", "right"),
            quality=dict(d.get("quality", {})),
            source=d.get("source", "still+aa"),
            gyr_bias_thigh_rad_s=opt("gyr_bias_thigh_rad_s"),
            gyr_bias_shank_rad_s=opt("gyr_bias_shank_rad_s"),
        )


# --------------------------------------------------------------------- still standing
def still_quality(rec: Recording) -> dict[str, Any]:
    """Stillness numbers for each sensor: gyro RMS about its mean (deg/s), spread of |acc|."""
    q: dict[str, Any] = {"duration_s": round(rec.duration_s, 3)}
    for seg in ("thigh", "shank"):
        gyr, acc = rec.gyr(seg), rec.acc(seg)
        q[f"{seg}_gyr_rms_deg_s"] = float(np.degrees(np.sqrt(np.mean(np.sum((gyr - gyr.mean(0)) ** 2, 1)))))
        norm = np.linalg.norm(acc, axis=1)
        q[f"{seg}_acc_norm_sd_m_s2"] = float(norm.std())
        q[f"{seg}_acc_norm_mean_m_s2"] = float(norm.mean())
    return q


def calibrate_still(rec: Recording, limits: CalibrationLimits = CalibrationLimits()) -> StillCalibration:
    """R_Z1, R_Z2 from a still-standing trial; refuses a trial in which the athlete moved."""
    q = still_quality(rec)
    if rec.duration_s < limits.still_min_duration_s:
        raise CalibrationError(
            f"the still-standing trial lasts {rec.duration_s:.1f} s; record at least "
            f"{limits.still_min_duration_s:.0f} s (10 s recommended) of quiet standing with straight legs.",
            quality=q,
        )
    for seg in ("thigh", "shank"):
        if q[f"{seg}_gyr_rms_deg_s"] > limits.still_max_gyr_rms_deg_s or (
            q[f"{seg}_acc_norm_sd_m_s2"] > limits.still_max_acc_norm_sd_m_s2
        ):
            raise CalibrationError(
                f"the athlete moved during still standing ({seg} gyro RMS {q[f'{seg}_gyr_rms_deg_s']:.1f} deg/s, "
                f"|acc| spread {q[f'{seg}_acc_norm_sd_m_s2']:.2f} m/s^2; limits "
                f"{limits.still_max_gyr_rms_deg_s} deg/s and {limits.still_max_acc_norm_sd_m_s2} m/s^2). "
                "Repeat it: stand still with straight legs for 10 s.",
                quality=q,
            )
    g1 = rec.thigh_acc_m_s2.mean(axis=0)
    g2 = rec.shank_acc_m_s2.mean(axis=0)
    q["status"] = "ok"
    return StillCalibration(
        R_Z_thigh=rotation_aligning(g1, Z_UP),
        R_Z_shank=rotation_aligning(g2, Z_UP),
        gyr_mean_thigh_rad_s=rec.thigh_gyr_rad_s.mean(axis=0),
        gyr_mean_shank_rad_s=rec.shank_gyr_rad_s.mean(axis=0),
        quality=q,
    )


# ------------------------------------------------------------------------ AA-rotation
def favre_beta(w_thigh_xy: np.ndarray, w_shank_xy: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Eq. 2: weighted mean of the per-sample signed angle beta_k from the shank's to the
    thigh's horizontal angular-rate vector (weights |w_thigh_xy|).

    Returns (beta_rad, beta_k_rad, weights). beta_k is signed (atan2 of the cross and dot
    products, not the arccos of the paper's text, which loses the sign) and unwrapped about
    the circular mean so that the arithmetic mean of eq. 2 is meaningful near +-pi.
    Deviation: the paper's denominator is sum |w^1_k| (full 3-D norm); we use the same
    horizontal norm as in the numerator so that beta is a true weighted mean.
    """
    cross = w_shank_xy[:, 0] * w_thigh_xy[:, 1] - w_shank_xy[:, 1] * w_thigh_xy[:, 0]
    dot = np.sum(w_shank_xy * w_thigh_xy, axis=1)
    beta_k = np.arctan2(cross, dot)
    weights = np.linalg.norm(w_thigh_xy, axis=1)
    ref = np.angle(np.sum(weights * np.exp(1j * beta_k)))
    beta_k = ref + np.angle(np.exp(1j * (beta_k - ref)))
    beta = float(np.sum(weights * beta_k) / np.sum(weights))
    return beta, beta_k, weights


def _principal_horizontal_axis(w_xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit 2-D axis along which the horizontal angular rate mostly points (sign-free),
    and its consistency in [0, 1] (ratio of the first principal value to the total)."""
    cov = w_xy.T @ w_xy
    vals, vecs = np.linalg.eigh(cov)
    consistency = float((vals[1] - vals[0]) / max(vals.sum(), 1e-300))
    return vecs[:, 1], consistency


def _first_movement_sign(rate: np.ndarray, dt_s: np.ndarray) -> float:
    """Sign of the first half-cycle of a signed angular rate (the first swing)."""
    thresh = 0.3 * np.percentile(np.abs(rate), 95)
    start = int(np.argmax(np.abs(rate) > thresh))
    s0 = np.sign(rate[start])
    # integrate until the rate changes sign: the direction of the first swing
    stop = start + int(np.argmax(np.sign(rate[start:]) != s0)) if (np.sign(rate[start:]) != s0).any() else len(rate)
    return float(np.sign(np.sum(rate[start:stop] * dt_s[start:stop])) or s0 or 1.0)


def aa_quality(w_thigh: np.ndarray, w_shank: np.ndarray, acc_thigh: np.ndarray, acc_shank: np.ndarray,
               t_s: np.ndarray) -> dict[str, Any]:
    """Numbers describing an AA-rotation (gyros already vertically aligned)."""
    dt = np.diff(t_s, prepend=t_s[0] - np.median(np.diff(t_s)))
    axis, consistency = _principal_horizontal_axis(w_thigh[:, :2])
    rate = w_thigh[:, :2] @ axis
    angle = np.cumsum(rate * dt)
    n1, n2 = np.linalg.norm(w_thigh, axis=1), np.linalg.norm(w_shank, axis=1)
    moving = n1 > 0.3 * np.percentile(n1, 95)
    dyn1 = np.linalg.norm(acc_thigh, axis=1).std()
    dyn2 = np.linalg.norm(acc_shank, axis=1).std()
    return {
        "duration_s": round(float(t_s[-1] - t_s[0]), 3),
        "peak_rate_deg_s": float(np.degrees(np.percentile(n1, 95))),
        "range_deg": float(np.degrees(np.percentile(angle, 98) - np.percentile(angle, 2))),
        "axis_consistency": consistency,
        "rate_ratio_shank_thigh": float(np.median(n2[moving] / np.maximum(n1[moving], 1e-9))) if moving.any() else 0.0,
        "acc_spread_ratio_thigh_shank": float(dyn1 / max(dyn2, 1e-9)),
        "_axis": axis,
        "_rate": rate,
        "_dt": dt,
    }


def calibrate(still: Recording, aa: Recording, side: Side | None = None,
              limits: CalibrationLimits = CalibrationLimits()) -> Calibration:
    """Full functional calibration: still standing then AA-rotation.

    Raises CalibrationError with a message saying what to repeat when a motion is unusable.
    """
    side = side or aa.side
    sc = calibrate_still(still, limits)
    w1 = (sc.R_Z_thigh @ (aa.thigh_gyr_rad_s - sc.gyr_mean_thigh_rad_s).T).T
    w2 = (sc.R_Z_shank @ (aa.shank_gyr_rad_s - sc.gyr_mean_shank_rad_s).T).T
    qa = aa_quality(w1, w2, aa.thigh_acc_m_s2, aa.shank_acc_m_s2, aa.t_s)
    axis, rate, dt = qa.pop("_axis"), qa.pop("_rate"), qa.pop("_dt")
    _check_aa(qa, limits)
    beta, beta_k, weights = favre_beta(w1[:, :2], w2[:, :2])
    moving = weights > 0.3 * np.percentile(weights, 95)
    spread = float(np.degrees(np.sqrt(np.average((beta_k - beta) ** 2, weights=weights))))
    qa["beta_deg"] = float(np.degrees(beta))
    qa["beta_spread_deg"] = spread
    qa["moving_fraction"] = float(moving.mean())
    if spread > limits.aa_max_beta_spread_deg:
        raise CalibrationError(
            f"during the AA-rotation thigh and shank did not turn together (their horizontal rotation axes "
            f"differ by {spread:.0f} deg RMS; limit {limits.aa_max_beta_spread_deg:.0f}). Keep the knee straight "
            "and locked, check that both sensors are strapped firmly, and repeat the AA-rotation.",
            quality={"still": sc.quality, "aa": qa},
        )
    R_xy = rot_z(beta)
    # Heading: the AA axis is antero-posterior. First swing is an abduction: its rate points
    # posterior for a right leg, anterior for a left leg.
    first = _first_movement_sign(rate, dt)
    anterior_xy = axis * first * (-1.0 if side == "right" else 1.0)
    R_h = rot_z(np.pi / 2 - np.arctan2(anterior_xy[1], anterior_xy[0]))
    quality = {"still": sc.quality, "aa": qa, "status": "ok", "side": side}
    return Calibration(
        R_jcs_thigh=R_h @ sc.R_Z_thigh,
        R_jcs_shank=R_h @ R_xy @ sc.R_Z_shank,
        side=side,
        quality=quality,
        source="still+aa",
        gyr_bias_thigh_rad_s=sc.gyr_mean_thigh_rad_s,
        gyr_bias_shank_rad_s=sc.gyr_mean_shank_rad_s,
    )


def _check_aa(qa: dict[str, Any], limits: CalibrationLimits) -> None:
    redo = " Repeat the AA-rotation: keep the leg straight and lift it sideways and back, about 30 deg, for 20 s."
    if qa["duration_s"] < limits.aa_min_duration_s:
        raise CalibrationError(
            f"the AA-rotation lasts only {qa['duration_s']:.1f} s (at least {limits.aa_min_duration_s:.0f} s, "
            "20 s recommended)." + redo, quality={"aa": qa})
    if qa["peak_rate_deg_s"] < limits.aa_min_peak_rate_deg_s or qa["range_deg"] < limits.aa_min_range_deg:
        raise CalibrationError(
            f"the AA-rotation is too small (peak rate {qa['peak_rate_deg_s']:.0f} deg/s, range "
            f"{qa['range_deg']:.0f} deg; needs at least {limits.aa_min_peak_rate_deg_s:.0f} deg/s and "
            f"{limits.aa_min_range_deg:.0f} deg)." + redo, quality={"aa": qa})
    if qa["axis_consistency"] < limits.aa_min_axis_consistency:
        raise CalibrationError(
            f"the AA-rotation did not turn about one axis (axis consistency {qa['axis_consistency']:.2f}, "
            f"needs {limits.aa_min_axis_consistency:.2f}); it looks like another movement (walking, a swing "
            "forward and back?)." + redo, quality={"aa": qa})
    if abs(qa["rate_ratio_shank_thigh"] - 1.0) > limits.aa_max_rate_ratio_mismatch:
        raise CalibrationError(
            f"thigh and shank did not rotate together during the AA-rotation (shank/thigh angular rate "
            f"ratio {qa['rate_ratio_shank_thigh']:.2f}, should be about 1): the knee bent, or a sensor is "
            "loose." + redo, quality={"aa": qa})
    if qa["acc_spread_ratio_thigh_shank"] > 1.0 / limits.swap_acc_ratio:
        raise CalibrationError(
            f"the thigh sensor moved more than the shank sensor during the AA-rotation (acceleration spread "
            f"ratio thigh/shank {qa['acc_spread_ratio_thigh_shank']:.2f}); the sensor farther from the hip must "
            "be the shank. Thigh and shank look swapped: swap the two files (or the --thigh/--shank options).",
            quality={"aa": qa})
