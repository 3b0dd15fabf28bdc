"""Both knees at once: a bilateral recording (four sensors: left thigh, left shank, right thigh,
right shank) on one time base, and the calibration motions found in it.

A :class:`BilateralRecording` is two one-leg :class:`~kneetrack.recording.Recording` s with the
same time stamps, so each leg goes through the one-leg pipeline unchanged
(:mod:`kneetrack.bilateral_pipeline`). :func:`leg_aa_windows` finds each leg's AA rotation in a
recording that holds both, one after the other (the athlete stands on one leg and swings the
other). Pure numpy, no I/O.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kneetrack.errors import CalibrationError, InputError
from kneetrack.recording import Recording

LEGS = ("left", "right")


@dataclass(frozen=True)
class BilateralRecording:
    """The two legs of one recording on one time base.

    Attributes:
        left, right: one-leg recordings (``side`` "left" and "right") with identical ``t_s``.
        meta: provenance (source files, the synchronisation report).
    """

    left: Recording
    right: Recording
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        src = str(self.meta.get("source")) if self.meta.get("source") else None
        for leg in LEGS:
            rec = getattr(self, leg)
            if not isinstance(rec, Recording):
                raise InputError(f"the {leg} leg must be a Recording, got {type(rec).__name__}.", source=src)
            if rec.side != leg:
                raise InputError(f"the {leg} leg's recording says side {rec.side!r}.", source=src)
        if len(self.left) != len(self.right) or not np.array_equal(self.left.t_s, self.right.t_s):
            raise InputError("the left and right legs must share one time base (the same time stamps); "
                             "read four sensor files with kneetrack.io.bilateral.load_bilateral, which "
                             "synchronises them.", source=src)
        object.__setattr__(self, "meta", dict(self.meta))

    @classmethod
    def from_arrays(cls, t_s: np.ndarray, sensors: Mapping[str, tuple[np.ndarray, np.ndarray]],
                    meta: Mapping[str, Any] | None = None, check_units: bool = True) -> BilateralRecording:
        """From ``t_s`` (N,) and ``sensors["left_thigh"] = (acc_m_s2, gyr_rad_s)`` ... for the four
        sensors ``left_thigh, left_shank, right_thigh, right_shank`` ((N, 3) each, SI)."""
        missing = [f"{leg}_{seg}" for leg in LEGS for seg in ("thigh", "shank") if f"{leg}_{seg}" not in sensors]
        if missing:
            raise InputError(f"a bilateral recording needs four sensors; missing {', '.join(missing)}.")
        meta = dict(meta or {})
        legs = {}
        for leg in LEGS:
            (ta, tg), (sa, sg) = sensors[f"{leg}_thigh"], sensors[f"{leg}_shank"]
            legs[leg] = Recording(t_s=t_s, thigh_acc_m_s2=ta, thigh_gyr_rad_s=tg, shank_acc_m_s2=sa,
                                  shank_gyr_rad_s=sg, side=leg, meta=meta | {"leg": leg},
                                  check_units=check_units)
        return cls(legs["left"], legs["right"], meta)

    # ----------------------------------------------------------------- helpers
    def __len__(self) -> int:
        return len(self.left)

    @property
    def t_s(self) -> np.ndarray:
        return self.left.t_s

    @property
    def sampling_rate_hz(self) -> float:
        return self.left.sampling_rate_hz

    @property
    def duration_s(self) -> float:
        return self.left.duration_s

    def leg(self, side: str) -> Recording:
        if side not in LEGS:
            raise InputError(f"a leg is 'left' or 'right', got {side!r}.")
        return getattr(self, side)

    def slice_time(self, t0_s: float, t1_s: float) -> BilateralRecording:
        """Samples with t0_s <= t < t1_s of both legs (time kept as is)."""
        m = (self.t_s >= t0_s) & (self.t_s < t1_s)
        return BilateralRecording(self.left.take(m), self.right.take(m), self.meta)


# ----------------------------------------------------------------- the AA of each leg
@dataclass(frozen=True)
class AAWindowParams:
    """How each leg's AA rotation is told apart in a recording holding both.

    smoothing_s: moving window of the legs' angular-rate magnitudes.
    active_rad_s: a leg moves where its smoothed rate (thigh + shank mean) exceeds this.
    dominance: ... and exceeds the other leg's by this factor (the standing leg sways a little).
    merge_gap_s: moving stretches of one leg closer than this are one AA rotation.
    min_duration_s: an AA rotation lasts at least this long (the calibration needs 5 s).
    pad_s: quiet standing kept on either side of the found AA.
    """

    smoothing_s: float = 1.0
    active_rad_s: float = 0.15
    dominance: float = 2.0
    merge_gap_s: float = 2.0
    min_duration_s: float = 4.0
    pad_s: float = 0.5


def _smoothed_rate(rec: Recording, n: int) -> np.ndarray:
    rate = 0.5 * (np.linalg.norm(rec.thigh_gyr_rad_s, axis=1) + np.linalg.norm(rec.shank_gyr_rad_s, axis=1))
    kernel = np.ones(n) / n
    return np.convolve(rate, kernel, mode="same")


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index runs where ``mask`` is true."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def leg_aa_windows(rec: BilateralRecording, params: AAWindowParams = AAWindowParams()) -> dict[str, tuple[float, float]]:
    """Each leg's AA rotation in a recording holding both legs' AA one after the other:
    ``{"left": (t0_s, t1_s), "right": (t0_s, t1_s)}`` (padded by ``pad_s`` of standing).

    A leg's AA is the longest stretch (gaps under ``merge_gap_s`` bridged) where that leg's
    sensors turn (smoothed rate above ``active_rad_s``) at least ``dominance`` times faster than
    the other leg's. CalibrationError, in the user's words, when a leg has none or the two overlap."""
    n = max(1, int(round(params.smoothing_s * rec.sampling_rate_hz)))
    rate = {leg: _smoothed_rate(rec.leg(leg), n) for leg in LEGS}
    t = rec.t_s
    out: dict[str, tuple[float, float]] = {}
    for leg, other in (("left", "right"), ("right", "left")):
        own = (rate[leg] > params.active_rad_s) & (rate[leg] > params.dominance * rate[other])
        runs = _merge(_runs(own), t, params.merge_gap_s)
        if not runs:
            raise CalibrationError(
                f"no AA rotation of the {leg} leg found in the AA recording: its sensors never turn clearly more "
                f"than the {other} leg's. Record the AA of each leg in turn (stand on one leg, swing the other "
                "sideways, straight, for about 20 s), or give each leg's AA as its own file.")
        i0, i1 = max(runs, key=lambda r: t[r[1] - 1] - t[r[0]])
        t0, t1 = float(t[i0]), float(t[i1 - 1])
        if t1 - t0 < params.min_duration_s:
            raise CalibrationError(
                f"the {leg} leg's AA rotation lasts only {t1 - t0:.1f} s; it needs at least "
                f"{params.min_duration_s:g} s (about 20 s of slow sideways swings is best).")
        out[leg] = (max(float(t[0]), t0 - params.pad_s), min(float(t[-1]) + 1e-9, t1 + params.pad_s))
    (a0, a1), (b0, b1) = out["left"], out["right"]
    if min(a1, b1) - max(a0, b0) > 2 * params.pad_s:
        raise CalibrationError("the two legs' AA rotations overlap in time; record them one after the other "
                               "(first one leg, then the other), with the other leg standing still.")
    return out


def _merge(runs: list[tuple[int, int]], t: np.ndarray, gap_s: float) -> list[tuple[int, int]]:
    merged: list[tuple[int, int]] = []
    for r in runs:
        if merged and t[r[0]] - t[merged[-1][1] - 1] < gap_s:
            merged[-1] = (merged[-1][0], r[1])
        else:
            merged.append(r)
    return merged


def aa_of_leg(rec: BilateralRecording, leg: str, params: AAWindowParams = AAWindowParams()) -> Recording:
    """The ``leg``'s recording cut to its own AA rotation (:func:`leg_aa_windows`)."""
    t0, t1 = leg_aa_windows(rec, params)[leg]
    return rec.leg(leg).slice_time(t0, t1)


def require_calibration_pair(still: BilateralRecording | None, aa: BilateralRecording | None) -> None:
    if (still is None) != (aa is None):
        missing = "the AA-rotation (--aa)" if aa is None else "the still standing (--still)"
        raise CalibrationError(f"a calibration needs both the still standing and the AA rotations; {missing} is "
                               "missing. Give both, or neither to calibrate each leg from the motion itself.")
