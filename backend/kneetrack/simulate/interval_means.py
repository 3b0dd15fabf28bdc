"""A simulated recording as an Xsens-like device exports it: at a lower rate, each value the mean
over the interval that ends at its time stamp (the devices' strapdown integration; kneetrack.io.timing)
instead of the value at the time stamp. Written out (``write_native_csv``), such a recording is read
with ``--columns timing=interval``: a Recording itself does not say which instant its values describe."""

from __future__ import annotations

import numpy as np

from kneetrack.recording import Recording


def as_interval_means(rec: Recording, step: int) -> Recording:
    """Every ``step``-th time stamp of ``rec`` (from the ``step``-th on), with acc and gyr the means
    over (t[k-1], t[k]] of the fine signals (trapezoid rule on the fine samples)."""
    if step < 1:
        raise ValueError("step must be a positive number of fine samples")
    idx = np.arange(step, len(rec), step)

    def means(x: np.ndarray) -> np.ndarray:
        c = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(0.5 * (x[1:] + x[:-1]), axis=0)])
        return (c[idx] - c[idx - step]) / step

    return Recording(rec.t_s[idx], means(rec.thigh_acc_m_s2), means(rec.thigh_gyr_rad_s), means(rec.shank_acc_m_s2),
                     means(rec.shank_gyr_rad_s), side=rec.side, meta=rec.meta)
