"""Live strides: each completed stride is published once, although consecutive windows see it
again with its end a decimation step (a few ms) off."""

from __future__ import annotations

import asyncio
import json

import numpy as np

from kneetrack.service.live.strides_live import WINDOW_S, LiveStrides


def test_a_stride_seen_again_a_few_ms_off_is_published_once():
    windows = iter([
        [{"t_start_s": 1.0, "t_end_s": 2.1}, {"t_start_s": 2.1, "t_end_s": 3.2}],
        [{"t_start_s": 2.104, "t_end_s": 3.204}, {"t_start_s": 3.204, "t_end_s": 4.3}],  # 4 ms later grid
        [{"t_start_s": 3.2, "t_end_s": 4.296}, {"t_start_s": 4.296, "t_end_s": 5.4}],
    ])
    sent: list[dict] = []
    strides = LiveStrides(lambda m: sent.append(json.loads(m)),
                          segment=lambda *a: [dict(x, kind="repetition") for x in next(windows)])

    async def main():
        for t_end in (4.0, 6.0, 8.0):
            t = np.arange(t_end - 2.0, t_end, 0.01)
            strides.add(t, np.zeros_like(t), np.zeros((len(t), 3)), np.zeros((len(t), 3)))
            strides._last_run_t = t_end - 2.0 - 1e-9
            await strides._run(*strides._window(t_end - 8.0))

    asyncio.run(main())
    ends = [m["t_end_s"] for m in sent]
    assert ends == [2.1, 3.2, 4.3, 5.4] and [m["index"] for m in sent] == [0, 1, 2, 3]


def test_no_stride_is_lost_when_the_stream_outruns_the_segmentation():
    """A gateway sending a backlog faster than real time: the segmentation (a worker thread)
    finishes only after 7 s more of stream have arrived. Every repetition is still published
    once and in order, because the late worker segments each window it missed."""
    period = 1.1
    sent: list[dict] = []

    spans: list[float] = []

    def segment(t, *_):  # every whole repetition inside the window
        spans.append(float(t[-1] - t[0]))
        k = np.arange(np.ceil(t[0] / period), np.floor(t[-1] / period))
        return [{"t_start_s": a * period, "t_end_s": (a + 1) * period, "kind": "repetition"} for a in k]

    strides = LiveStrides(lambda m: sent.append(json.loads(m)), segment=segment)
    pending: list = []

    async def main():
        for i in range(400):  # 40 s in packets of 0.1 s
            t = np.arange(i * 0.1, (i + 1) * 0.1, 0.01)
            strides.add(t, np.zeros_like(t), np.zeros((len(t), 3)), np.zeros((len(t), 3)))
            strides.maybe_run(pending.append)
            if pending and i % 70 == 69:  # the worker is slow: it finishes 7 s of stream later
                await pending.pop()
        while pending:
            await pending.pop()

    asyncio.run(main())
    ends = [m["t_end_s"] for m in sent]
    assert len(ends) >= 25
    np.testing.assert_allclose(np.diff(ends), period)  # none lost, none twice
    assert ends[0] == period and [m["index"] for m in sent] == list(range(len(sent)))
    # each window is the 8 s a worker keeping up would have segmented (a longer one could be
    # classified differently, e.g. as repetitions when it reaches back into the AA-rotation)
    assert max(spans) <= WINDOW_S + 1e-9 and len(spans) >= 15  # about one per 2 s of the 40 s
