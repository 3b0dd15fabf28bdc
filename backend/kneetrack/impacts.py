"""Impacts a camera also sees: foot contacts of a stomp or a jump landing, found in the
acceleration norm, to synchronise a video with the sensors.

A landing is the largest acceleration of a recording: the norm, near 0 in the flight (free fall)
or near g when standing, rises within a few milliseconds to several g and peaks 50-100 ms later
as the knee absorbs it. The peak is late for a video frame (2-3 frames at 30 fps), so the
contact is the onset: where the norm first rises a quarter of the way from its lowest value in
the ``onset_window_s`` before the peak (the flight, or standing) to the peak, interpolated between
samples. Numpy and scipy, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from kneetrack.recording import GRAVITY_M_S2


@dataclass(frozen=True)
class ImpactParams:
    min_peak_m_s2: float = 2.5 * GRAVITY_M_S2  # a walking heel strike stays below; a landing or stomp is above
    min_separation_s: float = 0.5  # two impacts closer than this are one (the rebound of one landing)
    onset_window_s: float = 0.2  # the contact is searched this long before the peak
    onset_fraction: float = 0.25  # the contact: where the norm crosses low + fraction * (peak - low)
    max_impacts: int = 10  # the strongest this many are reported
    flight_below_m_s2: float = 0.3 * GRAVITY_M_S2  # a norm this low before the impact: free fall, a landing


@dataclass(frozen=True)
class Impact:
    contact_t_s: float  # the foot contact (onset of the impact), recording time
    peak_t_s: float  # the largest acceleration of the impact
    peak_m_s2: float  # the acceleration norm at the peak
    landing: bool  # free fall just before it (a jump landing; else a stomp, or a push-off)

    def to_dict(self) -> dict[str, float | bool]:
        return {"contact_t_s": self.contact_t_s, "peak_t_s": self.peak_t_s, "peak_m_s2": self.peak_m_s2,
                "landing": self.landing}


def acc_norm_m_s2(acc_m_s2: np.ndarray) -> np.ndarray:
    """(N,) norm of an (N, 3) acceleration in m/s^2."""
    acc = np.asarray(acc_m_s2, dtype=float)
    return np.sqrt(np.einsum("ij,ij->i", acc, acc))


def _impact(t_s: np.ndarray, norm: np.ndarray, i_peak: int, p: ImpactParams) -> Impact:
    """The contact is the first crossing of the onset threshold in the window before the peak
    (linear interpolation between samples)."""
    i0 = int(np.searchsorted(t_s, t_s[i_peak] - p.onset_window_s))
    low = float(np.min(norm[i0:i_peak + 1]))
    threshold = low + p.onset_fraction * (norm[i_peak] - low)
    i = i0 + int(np.flatnonzero(norm[i0:i_peak + 1] >= threshold)[0])
    contact_t_s = float(t_s[i])
    if i > 0 and norm[i - 1] < threshold:
        frac = (threshold - norm[i - 1]) / (norm[i] - norm[i - 1])
        contact_t_s = float(t_s[i - 1] + frac * (t_s[i] - t_s[i - 1]))
    return Impact(contact_t_s=contact_t_s, peak_t_s=float(t_s[i_peak]), peak_m_s2=float(norm[i_peak]),
                  landing=low < p.flight_below_m_s2)


def find_impacts(t_s: np.ndarray, acc_m_s2: np.ndarray, params: ImpactParams | None = None) -> list[Impact]:
    """The impacts of one sensor's (N, 3) acceleration in m/s^2 sampled at ``t_s`` (N,) in s:
    the strongest ``max_impacts`` (in time order); empty when nothing reaches ``min_peak_m_s2``."""
    p = params or ImpactParams()
    t_s = np.asarray(t_s, dtype=float)
    norm = acc_norm_m_s2(acc_m_s2)
    if len(t_s) != len(norm):
        raise ValueError(f"t_s has {len(t_s)} samples and the acceleration {len(norm)}; they must be the same.")
    if len(t_s) < 3:
        return []
    dt_s = float(np.median(np.diff(t_s)))
    finite = np.where(np.isfinite(norm), norm, 0.0)
    peaks, props = find_peaks(finite, height=p.min_peak_m_s2, distance=max(1, int(round(p.min_separation_s / dt_s))))
    largest = peaks[np.argsort(props["peak_heights"])[::-1][:p.max_impacts]]
    return [_impact(t_s, finite, int(i), p) for i in np.sort(largest)]


def best_impact(impacts: list[Impact]) -> int | None:
    """The index of the impact to synchronise on first: the largest landing (a contact after a
    flight is the sharpest event a camera sees), else the largest impact; None when there is none."""
    if not impacts:
        return None
    landings = [i for i, imp in enumerate(impacts) if imp.landing]
    pool = landings or list(range(len(impacts)))
    return max(pool, key=lambda i: impacts[i].peak_m_s2)
