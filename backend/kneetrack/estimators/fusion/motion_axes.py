"""Step 1 of the calibration from the motion (``motion_calibration``): the flexion axis of each
segment in its sensor frame, from the hinge constraint (``kneetrack.hinge_fit``) with the
horizontal prior the motion allows, and the sensor -> segment rotation it gives."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kneetrack.hinge_fit import fit_hinge_axes
from kneetrack.rotations import angle_between_deg, unit

# RMS tilt (deg) of the per-sample prior's axes above which the motion tilts the flexion axis (fit_motion_axes):
# jumping jacks and side hops 6.3-9.3 on the simulator (soft tissue 0-3), the real walks up to 4.3, the paper's
# motions up to 3.3, high knees up to 5.2 (docs/method.md)
AXIS_TILTED_DEG = 5.5


def planarity(w: np.ndarray, j: np.ndarray) -> float:
    """Share of the angular-rate energy about axis j (1 = every rotation is about j)."""
    return float(np.sum((w @ j) ** 2) / max(np.sum(w * w), 1e-12))


@dataclass(frozen=True)
class AxisFit:
    """The flexion axes fitted to a motion, and which horizontal prior held them (``prior``:
    "every sample", "standing" or "none"). ``tilt_deg``: how far the per-sample prior's axes still
    leave the horizontal over the motion (RMS, the less tilted segment): above
    ``AXIS_TILTED_DEG`` the motion tilts the axis and the per-sample prior is not used."""

    j1: np.ndarray
    j2: np.ndarray
    prior: str
    tilt_deg: float

    def kwargs(self, standing_verticals: tuple[np.ndarray, np.ndarray] | None) -> dict:
        """fit_hinge_axes arguments that fit another part of the motion the same way."""
        return _prior_kwargs(self.prior, standing_verticals)


def _prior_kwargs(prior: str, standing_verticals: tuple[np.ndarray, np.ndarray] | None) -> dict:
    """fit_hinge_axes arguments of a horizontal prior ("every sample", "standing", "none")."""
    if prior == "every sample":
        return {}
    if prior == "standing":
        return {"horizontal_at": standing_verticals, "more_starts": True}
    return {"horizontal_weight_rad_s": 0.0, "more_starts": True}


def axis_tilt_deg(g: np.ndarray, j: np.ndarray) -> float:
    """RMS elevation (deg) of the axis ``j`` above the horizontal, over the unit verticals ``g``."""
    return float(np.degrees(np.sqrt(np.mean(np.arcsin(np.clip(g @ j, -1.0, 1.0)) ** 2))))


def fit_motion_axes(w1: np.ndarray, w2: np.ndarray, g1: np.ndarray, g2: np.ndarray,
                    standing_verticals: tuple[np.ndarray, np.ndarray] | None) -> AxisFit:
    """The flexion axes of a motion (``fit_hinge_axes``), with the horizontal prior the motion allows.

    The knee's axis is horizontal while the thigh is not abducted: in gait, squats and jumps at
    every sample, and the per-sample prior then also pins the axis as the segment's vertical
    sweeps the sagittal plane. Jumping jacks and side hops abduct the hip by 15-25 deg and the
    axis tilts with it: the per-sample prior pulls it 20-40 deg off, and still leaves it tilted
    by 6.3-9.3 deg RMS on both segments (simulator, with or without soft tissue; the paper's
    motions 0.3-3.3, high knees up to 5.2; the real walks 3.0-4.3 on the less tilted segment).
    Such a motion is fitted with the axes horizontal in its standing period only (or, without
    one, with no prior)."""
    j1, j2, _ = fit_hinge_axes(w1, w2, g1, g2)
    tilt = min(axis_tilt_deg(g1, j1), axis_tilt_deg(g2, j2))
    if tilt <= AXIS_TILTED_DEG:
        return AxisFit(j1, j2, "every sample", tilt)
    prior = "none" if standing_verticals is None else "standing"
    j1, j2, _ = fit_hinge_axes(w1, w2, g1, g2, **_prior_kwargs(prior, standing_verticals))
    return AxisFit(j1, j2, prior, tilt)


def split_half_deg(w1: np.ndarray, w2: np.ndarray, g1: np.ndarray, g2: np.ndarray, idx: np.ndarray,
                    min_samples: int = 200, **fit_kwargs) -> list[float] | None:
    """How precisely the motion gives the axes: the angle (deg) between the thigh axes, and between
    the shank axes, fitted to the first and the second half of the fitted samples (in time), or
    None when a half has fewer than ``min_samples``."""
    half = len(idx) // 2
    if half < min_samples:
        return None
    fits = [fit_hinge_axes(w1[part], w2[part], unit(g1[part]), unit(g2[part]), **fit_kwargs)
            for part in (idx[:half], idx[half:])]
    return [angle_between_deg(a, b, lines=True) for a, b in zip(fits[0][:2], fits[1][:2])]


def segment_rotation(j: np.ndarray, vertical: np.ndarray) -> np.ndarray:
    """Sensor -> segment rotation with rows x = j, y = z x x, z = vertical perpendicular to j."""
    z = unit(vertical - np.dot(vertical, j) * j)
    return np.stack([j, np.cross(z, j), z])
