"""Simulated athletes: body dimensions, per-motion gait parameters, sensor mounting
and IMU errors, all drawn from realistic ranges by :func:`random_athlete`.

Angles inside the dataclasses are in degrees (``*_deg``), durations in s, lengths in m.
An :class:`Athlete` is immutable (frozen dataclass, read-only arrays); derive
variants with :func:`dataclasses.replace`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from scipy.spatial.transform import Rotation

from kneetrack.errors import InputError

Side = Literal["left", "right"]
Mounting = Literal["default", "aligned", "arbitrary"]
MOUNTINGS = ("default", "aligned", "arbitrary")

GYR_RANGE_RAD_S = np.deg2rad(2000.0)  # +-2000 deg/s = 34.9 rad/s
ACC_RANGE_M_S2 = 16.0 * 9.81  # +-16 g
MISALIGNMENT_MAX_DEG = 20.0


def _frozen(arr: Any) -> np.ndarray:
    out = np.array(arr, dtype=float, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class SensorMount:
    """Where a sensor sits on its segment.

    R_segment_sensor: (3, 3) maps sensor-frame coordinates to segment-frame ones.
    position_m: (3,) sensor origin in the segment frame (lever arm from the joint centre).
    """

    R_segment_sensor: np.ndarray
    position_m: np.ndarray
    placement: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "R_segment_sensor", _frozen(self.R_segment_sensor))
        object.__setattr__(self, "position_m", _frozen(self.position_m))


@dataclass(frozen=True, eq=False)
class ImuErrors:
    """Sensor errors. Noise values are rms per axis at 1000 Hz; white noise is
    scaled with sqrt(rate / 1000 Hz) (constant noise density)."""

    gyr_bias_rad_s: np.ndarray
    acc_bias_m_s2: np.ndarray
    gyr_noise_rad_s: float = float(np.deg2rad(0.2))
    acc_noise_m_s2: float = 0.05
    gyr_range_rad_s: float = float(GYR_RANGE_RAD_S)
    acc_range_m_s2: float = ACC_RANGE_M_S2
    gyr_bias_drift_rad_s2: np.ndarray | None = None  # linear bias change per second of a trial

    def __post_init__(self) -> None:
        object.__setattr__(self, "gyr_bias_rad_s", _frozen(self.gyr_bias_rad_s))
        object.__setattr__(self, "acc_bias_m_s2", _frozen(self.acc_bias_m_s2))
        if self.gyr_bias_drift_rad_s2 is not None:
            object.__setattr__(self, "gyr_bias_drift_rad_s2", _frozen(self.gyr_bias_drift_rad_s2))


@dataclass(frozen=True, eq=False)
class SoftTissue:
    """How the skin and muscle under a sensor move it relative to the bone.

    Always: a damped oscillation of the sensor position after each foot strike;
    amplitude_m is the displacement amplitude for a walking heel strike, other motions
    scale it (see ``kinematics.IMPACT_SCALE``).

    Rotational artefacts (none unless set, see ``with_soft_tissue_rotation``): the sensor
    turns relative to the bone by ``rotation_per_knee`` (a rotation vector in the segment
    frame, rad per rad of knee flexion: skin sliding and muscles bulging as the knee bends)
    and by ``wobble_rad`` about ``wobble_axis`` (segment frame), oscillating with the
    position after each foot strike.
    """

    amplitude_m: float
    frequency_hz: float
    decay_s: float
    direction: np.ndarray  # (3,) unit vector in the segment frame
    rotation_per_knee: np.ndarray | None = None  # (3,) rad per rad of knee flexion
    wobble_rad: float = 0.0
    wobble_axis: np.ndarray | None = None  # (3,) unit vector in the segment frame

    def __post_init__(self) -> None:
        object.__setattr__(self, "direction", _frozen(self.direction))
        for name in ("rotation_per_knee", "wobble_axis"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _frozen(getattr(self, name)))

    @property
    def rotates(self) -> bool:
        return self.wobble_rad != 0.0 or (self.rotation_per_knee is not None and bool(np.any(self.rotation_per_knee)))


@dataclass(frozen=True)
class GaitParams:
    """One gait (walking, jogging or running)."""

    stride_s: float
    knee_contact_deg: float
    knee_stance_peak_deg: float
    knee_swing_peak_deg: float
    hip_contact_deg: float
    hip_extension_deg: float  # negative: peak hip extension
    pelvis_vertical_m: float  # half peak-to-peak (walking) or unused for flight gaits
    stance_fraction: float  # contact time / stride time


@dataclass(frozen=True)
class ExerciseParams:
    """Calibration motion and exercises."""

    aa_abduction_deg: float
    aa_period_s: float
    squat_period_s: float
    squat_knee_deg: float
    jump_period_s: float
    jump_countermove_knee_deg: float
    jump_flight_s: float
    jump_landing_knee_deg: float
    shank_lean_per_knee: float  # shank forward tilt / knee flexion in squats and jumps
    trunk_lean_per_knee: float  # pelvis forward tilt / knee flexion in squats and jumps


@dataclass(frozen=True, eq=False)
class Athlete:
    """A simulated athlete with two IMUs on the measured leg (``side``)."""

    seed: int
    side: Side
    thigh_length_m: float
    shank_length_m: float
    hip_half_width_m: float
    standing_knee_deg: float
    knee_varus_per_flexion: float  # varus/valgus deg per deg flexion (|.| <= 0.03)
    knee_axial_per_flexion: float  # tibial internal rotation deg per deg flexion
    gaits: dict[str, GaitParams]
    exercise: ExerciseParams
    thigh_mount: SensorMount
    shank_mount: SensorMount
    thigh_imu: ImuErrors
    shank_imu: ImuErrors
    thigh_tissue: SoftTissue
    shank_tissue: SoftTissue
    mounting: str = "default"
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def lateral_sign(self) -> float:
        """+1 for the right leg (lateral = +X), -1 for the left."""
        return 1.0 if self.side == "right" else -1.0

    def mount(self, segment: str) -> SensorMount:
        return self.thigh_mount if segment == "thigh" else self.shank_mount

    def imu(self, segment: str) -> ImuErrors:
        return self.thigh_imu if segment == "thigh" else self.shank_imu

    def tissue(self, segment: str) -> SoftTissue:
        return self.thigh_tissue if segment == "thigh" else self.shank_tissue

    def summary(self) -> dict[str, Any]:
        """A JSON-safe description (athlete.json, recording meta)."""
        def mount(m: SensorMount) -> dict[str, Any]:
            return {
                "placement": m.placement,
                "R_segment_sensor": np.round(m.R_segment_sensor, 6).tolist(),
                "position_m": np.round(m.position_m, 4).tolist(),
            }

        def imu(e: ImuErrors) -> dict[str, Any]:
            return {
                "gyr_bias_deg_s": np.round(np.rad2deg(e.gyr_bias_rad_s), 4).tolist(),
                "acc_bias_m_s2": np.round(e.acc_bias_m_s2, 4).tolist(),
                "gyr_noise_deg_s_at_1000hz": round(float(np.rad2deg(e.gyr_noise_rad_s)), 4),
                "acc_noise_m_s2_at_1000hz": round(e.acc_noise_m_s2, 4),
            } | ({} if e.gyr_bias_drift_rad_s2 is None else
                 {"gyr_bias_drift_deg_s_per_min": np.round(np.rad2deg(e.gyr_bias_drift_rad_s2) * 60.0, 4).tolist()})

        def tissue(t: SoftTissue) -> dict[str, Any]:
            if not t.rotates:
                return {}
            per_knee = np.zeros(3) if t.rotation_per_knee is None else t.rotation_per_knee
            return {"rotation_deg_per_deg_knee": np.round(per_knee, 4).tolist(),
                    "wobble_deg_walking": round(float(np.rad2deg(t.wobble_rad)), 3)} | (
                {"wobble_axis": np.round(t.wobble_axis, 4).tolist()} if t.wobble_rad else {})

        rotations = {k: tissue(t) for k, t in (("thigh", self.thigh_tissue), ("shank", self.shank_tissue))}
        return {
            "seed": self.seed,
            "side": self.side,
            "mounting": self.mounting,
            "thigh_length_m": round(self.thigh_length_m, 4),
            "shank_length_m": round(self.shank_length_m, 4),
            "standing_knee_deg": round(self.standing_knee_deg, 3),
            "gaits": {k: {f: round(float(v), 4) for f, v in vars(g).items()} for k, g in self.gaits.items()},
            "exercise": {f: round(float(v), 4) for f, v in vars(self.exercise).items()},
            "thigh_sensor": mount(self.thigh_mount),
            "shank_sensor": mount(self.shank_mount),
            "thigh_imu": imu(self.thigh_imu),
            "shank_imu": imu(self.shank_imu),
        } | ({"soft_tissue_rotation": rotations} if any(rotations.values()) else {})


# ----------------------------------------------------------------- drawing
def axis_aligned_rotations() -> np.ndarray:
    """The 24 proper rotations whose columns are +-unit axes, (24, 3, 3)."""
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            for col, (row, s) in enumerate(zip(perm, signs)):
                m[row, col] = s
            if np.linalg.det(m) > 0:
                mats.append(m)
    return np.array(mats)


def _misalignment(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = np.deg2rad(max_deg) * rng.uniform(0.0, 1.0) ** (1.0 / 3.0)  # more mass near the max
    return Rotation.from_rotvec(axis * angle).as_matrix()


def _mount_rotation(rng: np.random.Generator, mounting: str) -> np.ndarray:
    if mounting == "aligned":
        return np.eye(3)
    if mounting == "arbitrary":
        return Rotation.random(random_state=rng).as_matrix()
    base = axis_aligned_rotations()[rng.integers(24)]
    return base @ _misalignment(rng, MISALIGNMENT_MAX_DEG)


def _thigh_mount(rng: np.random.Generator, lat: float, length_m: float, mounting: str) -> SensorMount:
    radius = rng.uniform(0.065, 0.09)
    z = -rng.uniform(0.4, 0.6) * length_m
    if rng.uniform() < 0.7:
        placement, pos = "lateral thigh", [lat * radius, rng.uniform(-0.02, 0.02), z]
    else:
        placement, pos = "anterior thigh", [lat * rng.uniform(-0.02, 0.02), radius, z]
    return SensorMount(_mount_rotation(rng, mounting), np.array(pos), placement)


def _shank_mount(rng: np.random.Generator, lat: float, length_m: float, mounting: str) -> SensorMount:
    z = -rng.uniform(0.2, 0.35) * length_m
    if rng.uniform() < 0.6:
        placement, pos = "lateral shank", [lat * rng.uniform(0.045, 0.06), rng.uniform(-0.01, 0.015), z]
    else:
        placement, pos = "anterior-medial tibia", [-lat * rng.uniform(0.01, 0.03), rng.uniform(0.035, 0.05), z]
    return SensorMount(_mount_rotation(rng, mounting), np.array(pos), placement)


def _imu_errors(rng: np.random.Generator) -> ImuErrors:
    return ImuErrors(
        gyr_bias_rad_s=np.deg2rad(rng.uniform(-2.0, 2.0, 3)),
        acc_bias_m_s2=rng.uniform(-0.1, 0.1, 3),
        gyr_noise_rad_s=float(np.deg2rad(0.2 * rng.uniform(0.7, 1.3))),
        acc_noise_m_s2=float(0.05 * rng.uniform(0.7, 1.3)),
    )


def _tissue(rng: np.random.Generator, amp_m: float, f_range: tuple[float, float]) -> SoftTissue:
    direction = rng.normal(scale=0.5, size=3) + np.array([0.0, 0.6, 1.0])
    return SoftTissue(
        amplitude_m=amp_m * rng.uniform(0.7, 1.3),
        frequency_hz=rng.uniform(*f_range),
        decay_s=rng.uniform(0.02, 0.04),
        direction=direction / np.linalg.norm(direction),
    )


def _gaits(rng: np.random.Generator) -> dict[str, GaitParams]:
    u = rng.uniform
    return {
        "walking": GaitParams(u(1.05, 1.2), u(3.0, 7.0), u(15.0, 20.0), u(58.0, 65.0), u(25.0, 30.0),
                              u(-15.0, -10.0), u(0.015, 0.025), u(0.6, 0.64)),
        "jogging": GaitParams(u(0.76, 0.84), u(12.0, 18.0), u(30.0, 40.0), u(80.0, 95.0), u(28.0, 34.0),
                              u(-12.0, -8.0), 0.0, u(0.36, 0.40)),
        "running": GaitParams(u(0.66, 0.74), u(15.0, 20.0), u(40.0, 45.0), u(95.0, 110.0), u(30.0, 36.0),
                              u(-12.0, -8.0), 0.0, u(0.32, 0.36)),
    }


def _exercise(rng: np.random.Generator) -> ExerciseParams:
    u = rng.uniform
    return ExerciseParams(
        aa_abduction_deg=u(25.0, 35.0),
        aa_period_s=1.0 / u(0.4, 0.6),
        squat_period_s=u(2.5, 3.5),
        squat_knee_deg=u(80.0, 100.0),
        jump_period_s=u(3.5, 4.5),
        jump_countermove_knee_deg=u(60.0, 90.0),
        jump_flight_s=u(0.35, 0.5),
        jump_landing_knee_deg=u(40.0, 70.0),
        shank_lean_per_knee=u(0.3, 0.4),
        trunk_lean_per_knee=u(0.2, 0.3),
    )


def random_athlete(seed: int, side: Side = "right", mounting: Mounting = "default") -> Athlete:
    """Draw an athlete deterministically from ``seed``.

    mounting: "default" (a plausible axis-aligned base orientation of each sensor plus a
    random misalignment of up to 20 deg), "aligned" (sensor frame = segment frame) or
    "arbitrary" (uniformly random sensor orientation).
    """
    if side not in ("left", "right"):
        raise InputError(f"side must be 'left' or 'right', got {side!r}.")
    if mounting not in MOUNTINGS:
        raise InputError(f"mounting must be one of {', '.join(MOUNTINGS)}, got {mounting!r}.")
    try:
        rng = np.random.default_rng([int(seed), 7919])
    except (TypeError, ValueError):
        raise InputError(f"seed must be a non-negative integer, got {seed!r}.") from None
    lat = 1.0 if side == "right" else -1.0
    thigh_m, shank_m = rng.uniform(0.38, 0.50), rng.uniform(0.36, 0.48)
    return Athlete(
        seed=int(seed),
        side=side,
        thigh_length_m=float(thigh_m),
        shank_length_m=float(shank_m),
        hip_half_width_m=float(rng.uniform(0.075, 0.1)),
        standing_knee_deg=float(rng.uniform(0.0, 1.5)),
        knee_varus_per_flexion=float(rng.uniform(-0.03, 0.03)),
        knee_axial_per_flexion=float(rng.uniform(0.02, 0.05)),
        gaits=_gaits(rng),
        exercise=_exercise(rng),
        thigh_mount=_thigh_mount(rng, lat, thigh_m, mounting),
        shank_mount=_shank_mount(rng, lat, shank_m, mounting),
        thigh_imu=_imu_errors(rng),
        shank_imu=_imu_errors(rng),
        thigh_tissue=_tissue(rng, 0.0004, (15.0, 20.0)),
        shank_tissue=_tissue(rng, 0.0005, (20.0, 30.0)),
        mounting=mounting,
    )


def with_gyro_bias_drift(athlete: Athlete, seed: int, offset_deg_s: float = 0.3,
                         drift_deg_s_per_min: float = 0.5) -> Athlete:
    """The athlete later in a session: each gyroscope's bias has moved by up to ``offset_deg_s``
    per axis since the calibration trials (warm-up, temperature), and keeps moving linearly by
    up to ``drift_deg_s_per_min`` per axis during the trial (uniform, seeded by ``seed``). MEMS
    gyroscopes of body-worn IMUs typically shift by tenths of a deg/s over a session."""
    rng = np.random.default_rng([int(seed), 7919])

    def drifted(err: ImuErrors) -> ImuErrors:
        return replace(err, gyr_bias_rad_s=err.gyr_bias_rad_s + np.deg2rad(rng.uniform(-offset_deg_s, offset_deg_s, 3)),
                       gyr_bias_drift_rad_s2=np.deg2rad(rng.uniform(-drift_deg_s_per_min, drift_deg_s_per_min, 3)) / 60.0)

    return replace(athlete, thigh_imu=drifted(athlete.thigh_imu), shank_imu=drifted(athlete.shank_imu))


# Rotational soft-tissue artefacts at scale 1: how far the skin under a sensor turns
# relative to the bone. Assumed values (the simulator's, not measured ones): per axis, up to
# 0.04 deg per deg of knee flexion on the thigh (2.4 deg at 60 deg of flexion; the thigh's
# muscle mass moves most) and 0.02 on the shank, and a wobble after a walking heel strike
# of about 1 deg (thigh) and 0.5 deg (shank), scaled like the position wobble (3x in running).
TISSUE_ROTATION_PER_KNEE_MAX = {"thigh": 0.04, "shank": 0.02}
TISSUE_WOBBLE_DEG = {"thigh": 1.0, "shank": 0.5}
MAX_TISSUE_ROTATION_SCALE = 10.0  # beyond it the "skin" turns the sensor by tens of degrees per stride


def with_soft_tissue_rotation(athlete: Athlete, seed: int, scale: float = 1.0) -> Athlete:
    """The athlete with rotational soft-tissue artefacts: each sensor turns relative to its
    bone with the knee flexion (uniform per axis up to ``scale`` x TISSUE_ROTATION_PER_KNEE_MAX)
    and wobbles after each foot strike (``scale`` x TISSUE_WOBBLE_DEG, +-30 %, about a random
    axis), seeded by ``seed``. The true knee angle stays the bones' angle, so the sensors
    measure something slightly different from it, as on a real leg. ``scale`` 0 changes nothing."""
    if not np.isfinite(scale) or not 0 <= scale <= MAX_TISSUE_ROTATION_SCALE:
        raise InputError(f"the soft-tissue rotation scale must be between 0 (none) and {MAX_TISSUE_ROTATION_SCALE:g} "
                         f"(1: the simulator's typical amount), got {scale!r}.")
    if scale == 0:
        return athlete
    rng = np.random.default_rng([int(seed), 7927])

    def turned(t: SoftTissue, segment: str) -> SoftTissue:
        axis = rng.normal(size=3)
        return replace(t, rotation_per_knee=scale * rng.uniform(-1.0, 1.0, 3) * TISSUE_ROTATION_PER_KNEE_MAX[segment],
                       wobble_rad=float(np.deg2rad(scale * TISSUE_WOBBLE_DEG[segment] * rng.uniform(0.7, 1.3))),
                       wobble_axis=axis / np.linalg.norm(axis))

    return replace(athlete, thigh_tissue=turned(athlete.thigh_tissue, "thigh"),
                   shank_tissue=turned(athlete.shank_tissue, "shank"))
