"""The low-pass filter through which the calibration from the motion sees the segments' own
motion (without the soft-tissue ringing): a Gaussian kernel, numpy only."""

from __future__ import annotations

import numpy as np

from kneetrack.recording import Recording


def low_passed(rec: Recording, cutoff_hz: float) -> Recording:
    """``rec`` with every channel low-passed by a Gaussian kernel that halves the amplitude at
    ``cutoff_hz`` (sigma = sqrt(ln 2 / 2) / (pi cutoff), 1/16 left at twice the cutoff, like a
    2nd-order Butterworth run forwards and backwards); symmetric, so no delay. numpy only:
    scipy.signal would add ~0.5 s of import to every ``kneetrack process``."""
    lp = _gaussian_lowpass(rec, cutoff_hz)
    if lp is None:
        return rec
    return Recording(rec.t_s, lp(rec.thigh_acc_m_s2), lp(rec.thigh_gyr_rad_s), lp(rec.shank_acc_m_s2),
                     lp(rec.shank_gyr_rad_s), side=rec.side, meta=rec.meta, check_units=False)


def low_passed_gyros(rec: Recording, cutoff_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """The thigh and shank gyros of ``low_passed`` (half the work: the accelerometers are left)."""
    lp = _gaussian_lowpass(rec, cutoff_hz)
    if lp is None:
        return rec.thigh_gyr_rad_s, rec.shank_gyr_rad_s
    return lp(rec.thigh_gyr_rad_s), lp(rec.shank_gyr_rad_s)


def _gaussian_lowpass(rec: Recording, cutoff_hz: float):
    """The (N, k) -> (N, k) filter of ``low_passed`` at ``rec``'s rate, or None if too short."""
    fs = rec.sampling_rate_hz
    sigma = np.sqrt(np.log(2.0) / 2.0) / (np.pi * cutoff_hz) * fs  # samples
    half = int(np.ceil(4.0 * sigma))
    if half < 1 or len(rec) <= 2 * half:
        return None
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / sigma) ** 2)
    kernel /= kernel.sum()

    def lp(x: np.ndarray) -> np.ndarray:
        padded = np.pad(x, ((half, half), (0, 0)), mode="reflect")
        return np.stack([np.convolve(padded[:, i], kernel, mode="valid") for i in range(x.shape[1])], axis=1)

    return lp
