"""Live strides: each completed stride is published once, although consecutive windows see it
again with its end a decimation step (a few ms) off."""

from __future__ import annotations

import asyncio
import json

import numpy as np

from kneetrack.service.live.strides_live import LiveStrides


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
            await strides._run(*strides._window())

    asyncio.run(main())
    ends = [m["t_end_s"] for m in sent]
    assert ends == [2.1, 3.2, 4.3, 5.4] and [m["index"] for m in sent] == [0, 1, 2, 3]
