"""Gateway sockets opened together re-check their tokens at spread-out times (live/ingest.py
``_watch_token``), each within one interval of its opening and then every interval: a row of
treadmills started at once no longer sends its database reads through the thread pool in one
burst every interval (the burst delayed every session's angles; docs/performance.md)."""

from __future__ import annotations

import asyncio
import time

import numpy as np

from kneetrack.service.live.ingest import IngestConnection

INTERVAL_S = 0.4
N_SOCKETS = 40


class _Recheck:
    interval_s = INTERVAL_S

    def __init__(self, t0: float, times: list[float]):
        self.t0, self.times = t0, times

    async def problem(self):
        self.times.append(time.monotonic() - self.t0)
        return None


def test_tokens_of_sockets_opened_together_are_rechecked_spread_out_within_the_interval():
    async def go() -> list[list[float]]:
        t0 = time.monotonic()
        times: list[list[float]] = [[] for _ in range(N_SOCKETS)]
        conns = [IngestConnection(None, None, recheck=_Recheck(t0, times[i])) for i in range(N_SOCKETS)]
        tasks = [asyncio.create_task(c._watch_token()) for c in conns]
        await asyncio.sleep(2.5 * INTERVAL_S)
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        return times

    times = asyncio.run(go())
    first = np.array([t[0] for t in times])
    assert first.max() <= INTERVAL_S + 0.1  # each token checked within an interval (plus scheduling slack)
    # spread over the interval, not in one burst: uniform phases fill it (a burst would be < 10 ms wide)
    assert np.ptp(first) > 0.5 * INTERVAL_S
    assert np.count_nonzero(np.diff(np.sort(first)) < 1e-3) < N_SOCKETS // 2
    # and then once per interval, keeping its phase
    second = np.array([t[1] for t in times])
    np.testing.assert_allclose(second - first, INTERVAL_S, atol=0.1)
