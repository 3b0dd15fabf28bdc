"""Strides during the live phase: run ``kneetrack.strides`` on the last seconds of the
stream now and then (in a worker thread) and publish each newly completed stride once."""

from __future__ import annotations

import asyncio
import logging
import random
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

# imported here, not in the first worker thread: that import stalled every live session once
from kneetrack import strides as S
from kneetrack.service.live import protocol as P

log = logging.getLogger(__name__)

WINDOW_S = 8.0  # seconds of history segmented each time
RUN_EVERY_S = 2.0  # device time between segmentations (a stride is reported 0.3-2.3 s after it ends)
# one shared thread: segmentations of many sessions queue up instead of fighting the event loop for the GIL
_POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="live-strides")
MAX_RATE_HZ = 250.0  # the window is decimated to at most this rate (CPU: 20 sessions on 2 cores)
MARGIN_S = 0.3  # a stride ending this close to the window's end may still change: wait
MAX_BACKLOG_RUNS = 11  # a late worker catches up on at most this many missed runs (22 s of stream)
SAME_END_S = 0.1  # ends this close: the same stride seen again (windows decimate on different grids)


def segment_window(t_s: np.ndarray, knee_deg: np.ndarray, shank_gyr_rad_s: np.ndarray,
                   shank_acc_m_s2: np.ndarray | None = None, shank_axis: np.ndarray | None = None) -> list[dict]:
    """Strides/repetitions in one window as JSON-safe dicts with ``kind`` "gait" or "repetition"."""
    res = S.analyse("auto", t_s, knee_deg, shank_gyr_rad_s, shank_acc_m_s2=shank_acc_m_s2, shank_axis=shank_axis)
    kind = {"gait": "gait", "repetitions": "repetition"}.get(res.get("kind"))
    if kind is None:
        return []
    # an excursion cut by the window's start is not a whole repetition
    t_first = float(t_s[0]) + 0.05
    return [{**item, "kind": kind} for item in res["items"] if item["t_start_s"] >= t_first]


class LiveStrides:
    """Keeps the recent live angle and shank gyro; emits ``stride`` messages."""

    def __init__(self, publish: Callable[[str], None], segment: Callable[..., list[dict]] = segment_window):
        self.publish = publish
        self.segment = segment
        self.shank_axis: np.ndarray | None = None  # flexion axis in shank-sensor coordinates
        self.on_window: Callable[[np.ndarray], None] | None = None  # sees each window's angles (cheap checks)
        self.reset()

    def reset(self) -> None:
        self._t: list[np.ndarray] = []
        self._deg: list[np.ndarray] = []
        self._gyr: list[np.ndarray] = []
        self._acc: list[np.ndarray] = []
        self._last_run_t: float | None = None
        self._last_end_t = -np.inf
        self._running = False
        self.count = 0

    def add(self, t_s: np.ndarray, deg: np.ndarray, shank_gyr_rad_s: np.ndarray, shank_acc_m_s2: np.ndarray) -> None:
        self._t.append(np.asarray(t_s, float))
        self._deg.append(np.asarray(deg, float))
        self._gyr.append(np.asarray(shank_gyr_rad_s, float))
        self._acc.append(np.asarray(shank_acc_m_s2, float))

    def _window(self, start_s: float) -> tuple[np.ndarray, ...]:
        """The samples from ``start_s`` on (the history before it is dropped), decimated."""
        t, d = np.concatenate(self._t), np.concatenate(self._deg)
        g, a = np.concatenate(self._gyr), np.concatenate(self._acc)
        keep = t >= start_s
        t, d, g, a = t[keep], d[keep], g[keep], a[keep]
        self._t, self._deg, self._gyr, self._acc = [t], [d], [g], [a]
        if len(t) > 2:
            step = max(1, int(MAX_RATE_HZ and round((len(t) - 1) / (t[-1] - t[0]) / MAX_RATE_HZ)))
            t, d, g, a = t[::step], d[::step], g[::step], a[::step]
        return t, d, g, a

    def maybe_run(self, spawn: Callable[[Any], Any]) -> None:
        if self._running or not self._t:
            return
        t_end = float(self._t[-1][-1])
        if self._last_run_t is None:  # sessions started together must not segment all at once
            self._last_run_t = float(self._t[0][0]) - random.uniform(0.0, RUN_EVERY_S)
        if t_end - self._last_run_t < RUN_EVERY_S:
            return
        # the runs a worker keeping up would have made, every RUN_EVERY_S, and this one: when the stream
        # outran the worker (a gateway sending a backlog faster than real time) each missed window is
        # segmented as it would have been, so no stride falls out and none is classified differently
        missed = np.arange(self._last_run_t + RUN_EVERY_S, t_end - 0.5 * RUN_EVERY_S, RUN_EVERY_S)
        ends = [float(e) for e in missed[-MAX_BACKLOG_RUNS:]] + [t_end]
        self._last_run_t = t_end
        self._running = True
        window = self._window(ends[0] - WINDOW_S)
        if self.on_window is not None:
            self.on_window(window[1])
        spawn(self._run(*window, ends=ends))

    def _segment_runs(self, t: np.ndarray, d: np.ndarray, g: np.ndarray, a: np.ndarray,
                      ends: list[float]) -> list[tuple[list[dict], float]]:
        """Each run's strides (its ``WINDOW_S`` up to its end) and the end they may reach."""
        out = []
        for end in ends:
            sel = (t >= end - WINDOW_S) & (t <= end)
            if sel.sum() > 2:
                out.append((self.segment(t[sel], d[sel], g[sel], a[sel], self.shank_axis), end - MARGIN_S))
        return out

    async def _run(self, t: np.ndarray, d: np.ndarray, g: np.ndarray, a: np.ndarray,
                   ends: list[float] | None = None) -> None:
        try:
            runs = await asyncio.get_running_loop().run_in_executor(
                _POOL, self._segment_runs, t, d, g, a, ends or [float(t[-1])])
        except Exception:
            log.exception("live stride segmentation failed")
            runs = []
        finally:
            self._running = False
        for items, limit in runs:
            for item in sorted(items, key=lambda s: s["t_end_s"]):
                if self._last_end_t + SAME_END_S < item["t_end_s"] <= limit:
                    self._last_end_t = item["t_end_s"]
                    self.count += 1
                    self.publish(P.dumps(P.json_safe({"type": "stride", **item, "index": self.count - 1})))
