"""The repetitions' hysteresis spans (peaks.hysteresis_spans) found with array operations are
the spans of the sample loop they replaced (kept as ``hysteresis_spans_loop``, also for
thresholds with enter < leave): random signals, plateaus at the thresholds, NaN, the edges."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.peaks import hysteresis_spans, hysteresis_spans_loop


def _signals():
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 8.0, 2000)
    yield 30.0 + 30.0 * np.sin(2 * np.pi * 0.9 * t) + rng.normal(0, 3, t.size)  # squats with noise
    for _ in range(200):
        n = int(rng.integers(1, 60))
        x = np.round(rng.normal(0, 1, n).cumsum(), 1)  # ties at the thresholds
        if rng.random() < 0.3:
            x[rng.integers(0, n)] = np.nan
        yield x
    yield np.full(10, 1.0)  # one run over the whole signal: cut by both edges
    yield np.array([0.0, 2.0, 0.0])  # the shortest whole repetition


@pytest.mark.parametrize("enter,leave,min_spans", [(1.0, 0.0, 50), (0.5, 0.5, 50), (0.0, -1.0, 50), (40.0, 20.0, 5)])
def test_array_spans_equal_the_sample_loop(enter, leave, min_spans):
    n_spans = 0
    for x in _signals():
        got, want = hysteresis_spans(x, enter, leave), hysteresis_spans_loop(x, enter, leave)
        assert got == want, x
        assert all(isinstance(i, int) for span in got for i in span)
        n_spans += len(want)
    assert n_spans >= min_spans  # the signals do hold repetitions (the squats: 7 at 40/20)


def test_enter_below_leave_keeps_the_loop():
    x = np.array([0.0, 0.6, 0.4, 0.6, 0.0])
    assert hysteresis_spans(x, 0.3, 0.5) == hysteresis_spans_loop(x, 0.3, 0.5)
