"""What instant a sample describes.

Every :class:`~kneetrack.recording.Recording` holds the angular rate and specific force *at* its
time stamps, as a sensor that samples them does (a MEMS chip read at its output rate; the
simulator). Xsens devices do not: an MTw, MTi or DOT integrates its high-rate signals on board
(strapdown integration, SDI) and its exported ``Gyr``/``Acc`` are that interval's orientation and
velocity change divided by its length (the manuals: "calibrated data has been going through
Strapdown Integration and Inverse Strapdown Integration"), i.e. the *mean* over the interval that
ends at the time stamp, which describes the instant half a sample earlier. On the real MTw walk and
a DOT recording, the devices' own orientation increments match the exported rates as interval means
10-30 times better than as rates at the time stamps (tests/test_io_timing.py). The readers mark
such streams ``meta["sample_timing"] = "interval_mean"``, and :func:`at_sample_times` moves them to
their time stamps (the derivative of their exact running integral) before anything else sees them.
Left as they are, the fusion filters, which integrate each interval with the trapezoid of its two
samples, would run half a sample late: 5 ms at 100 Hz, where a running knee turns at up to
~1000 deg/s. ``--columns timing=interval|samples`` (:func:`declared_timing`) overrides the reader.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from kneetrack.errors import InputError
from kneetrack.io.stream import SensorStream

INTERVAL_MEAN = "interval_mean"
AT_TIME_STAMPS = "at_time_stamps"
_DECLARED = {"interval": INTERVAL_MEAN, "interval_mean": INTERVAL_MEAN, "interval_means": INTERVAL_MEAN,
             "samples": AT_TIME_STAMPS, "sample": AT_TIME_STAMPS, "at_time_stamps": AT_TIME_STAMPS}
_GAP_FACTOR = 1.5  # an interval this much longer than the median is a gap: no interpolation across it
REGULAR_TOLERANCE = 0.01  # intervals within 1 % of the typical one count as regular (the five-point difference)


def interval_means_to_time_stamps(t_s: np.ndarray, x: np.ndarray, typical_s: float | None = None) -> np.ndarray:
    """Values at the time stamps from means over the intervals ending at them, (N, k).

    Sample k is the mean over (t[k-1], t[k]], so the running sum of the means times the intervals
    is the signal's integral C at the time stamps, exactly. The value at t[k] is C's derivative
    there: where the four intervals around t[k] are regular, the five-point central difference
    (exact for a signal up to cubic), which is (-x[k-1] + 7 x[k] + 7 x[k+1] - x[k+2]) / 12;
    elsewhere the three-point one, i.e. linear interpolation between the midpoints of interval k
    and k+1. The first sample's interval is taken as the median one; at a gap, and at the last
    sample, the next interval is unknown and the sample is kept as it is.

    ``typical_s`` is the sample interval that counts as regular (default: the median one; a live
    stream gives its declared rate, so that :class:`IntervalMeanMover` can give the same values).

    The five points matter at low rates: the three-point difference averages two neighbours and
    smooths (gain 0.94 at a fifth of the Nyquist frequency, against 0.995), and running at 50 Hz
    then scored 0.63 deg instead of 0.23 (benchmarks/sample_timing.py).
    """
    t_s = np.asarray(t_s, float)
    x = np.asarray(x, float)
    n = len(t_s)
    out = x.copy()
    if n < 2:
        return out
    dt = np.diff(t_s)
    typical = float(np.median(dt)) if typical_s is None else float(typical_s)
    own = np.concatenate([[typical], dt])  # the length of the interval each sample averages
    own = np.where(own > _GAP_FACTOR * typical, typical, own)  # after a gap: one ordinary interval
    nxt = dt  # the next sample's interval (samples 0..n-2)
    ok = nxt <= _GAP_FACTOR * typical
    w = (0.5 * own[:-1] / (0.5 * own[:-1] + 0.5 * nxt))[:, None]
    out[:-1][ok] = x[:-1][ok] + w[ok] * (x[1:][ok] - x[:-1][ok])
    if n >= 4:
        regular = np.abs(dt - typical) <= REGULAR_TOLERANCE * typical  # dt[j] = t[j+1] - t[j]
        k = np.arange(1, n - 2)
        k = k[regular[k - 1] & regular[k] & regular[k + 1]]
        out[k] = (7.0 * (x[k] + x[k + 1]) - x[k - 1] - x[k + 2]) / 12.0
    return out


class IntervalMeanMover:
    """:func:`interval_means_to_time_stamps` for a stream that arrives in packets (live).

    A sample comes out once the two after it are in (the five-point difference needs them), with
    the values the whole stream gets from :func:`interval_means_to_time_stamps` with the same
    ``typical_s``, for any split into packets; :meth:`finish` gives the last two. One sample that
    is already out stays as context: the interval before a sample decides how it is moved.
    """

    HOLD = 2

    def __init__(self, typical_s: float):
        if not typical_s > 0:
            raise ValueError("typical_s must be a positive sample interval")
        self.typical_s = float(typical_s)
        self.n_out = 0  # samples given out so far
        self._t = np.empty(0)
        self._x: np.ndarray | None = None
        self._context = 0  # leading held samples that are already out

    def push(self, t_s: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Add samples (n,), (n, k); returns the samples that are final now, moved."""
        t_s, x = np.asarray(t_s, float), np.asarray(x, float)
        bt = np.concatenate([self._t, t_s])
        bx = x if self._x is None else np.concatenate([self._x, x])
        end = len(bt) - self.HOLD
        if end <= self._context:
            self._t, self._x = bt, bx
            return bt[:0], bx[:0]
        moved = interval_means_to_time_stamps(bt, bx, self.typical_s)
        t_out, x_out = bt[self._context:end], moved[self._context:end]
        self.n_out += end - self._context
        self._t, self._x, self._context = bt[end - 1:], bx[end - 1:], 1
        return t_out, x_out

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        """The held samples, moved as the end of the stream (the mover starts over afterwards)."""
        if self._x is None or len(self._t) <= self._context:
            out = self._t[:0], (np.empty((0, 0)) if self._x is None else self._x[:0])
        else:
            moved = interval_means_to_time_stamps(self._t, self._x, self.typical_s)
            out = self._t[self._context:], moved[self._context:]
        self.n_out += len(out[0])
        self._t, self._x, self._context = np.empty(0), None, 0
        return out


def at_sample_times(stream: SensorStream) -> SensorStream:
    """The stream with acc and gyr at its time stamps (unchanged unless it holds interval means)."""
    if stream.meta.get("sample_timing") != INTERVAL_MEAN or not stream.has_inertial:
        return stream
    acc, gyr = (interval_means_to_time_stamps(stream.t_s, v) for v in (stream.acc_m_s2, stream.gyr_rad_s))
    for arr in (acc, gyr):
        arr.setflags(write=False)
    meta = dict(stream.meta)
    meta["sample_timing"] = AT_TIME_STAMPS
    meta["cleaning"] = list(meta.get("cleaning", [])) + [
        "acc and gyr are the means over each sample interval (the device's strapdown integration); moved to "
        "the time stamps as the derivative of their running integral (half a sample)"
    ]
    return replace(stream, acc_m_s2=acc, gyr_rad_s=gyr, meta=meta)


def declared_timing(value: str | None) -> str | None:
    """The sample timing a user declares with ``--columns timing=interval|samples`` (None: the reader's)."""
    if value is None:
        return None
    timing = _DECLARED.get(str(value).strip().lower())
    if timing is None:
        raise InputError(
            f"timing={value!r} is not 'interval' (each value is the mean over the interval before its time stamp, "
            "as Xsens devices export them) or 'samples' (the value at the time stamp, as most loggers write them)."
        )
    return timing


def with_timing(stream: SensorStream, timing: str) -> SensorStream:
    """The stream with its sample timing as the user declared it (overriding the reader's)."""
    meta = dict(stream.meta)
    if meta.get("sample_timing", AT_TIME_STAMPS) != timing:
        meta["cleaning"] = list(meta.get("cleaning", [])) + [f"sample timing declared by the user: {timing}"]
    meta["sample_timing"] = timing
    return replace(stream, meta=meta)
