"""Strides during the live phase: run ``kneetrack.strides`` on the last seconds of the
stream now and then (in a worker thread) and publish each newly completed stride once."""

from __future__ import annotations

import asyncio
import logging
from typing import Any, Callable

import numpy as np

from kneetrack.service.live import protocol as P

log = logging.getLogger(__name__)

WINDOW_S = 12.0  # seconds of history segmented each time
RUN_EVERY_S = 1.0  # device time between segmentations
MARGIN_S = 0.3  # a stride ending this close to the window's end may still change: wait


def segment_window(t_s: np.ndarray, knee_deg: np.ndarray, shank_gyr_rad_s: np.ndarray) -> list[dict]:
    """Strides/repetitions in one window as JSON-safe dicts (``kind`` gait|repetition)."""
    try:
        from kneetrack import strides as S
    except ImportError:  # the strides module is not installed in this checkout
        return []
    res = S.analyse(t_s, knee_deg, shank_gyr_rad_s) if hasattr(S, "analyse") else None
    if res is None:
        return []
    return list(res)


class LiveStrides:
    """Keeps the recent live angle and shank gyro; emits ``stride`` messages."""

    def __init__(self, publish: Callable[[str], None], segment: Callable[..., list[dict]] = segment_window):
        self.publish = publish
        self.segment = segment
        self.reset()

    def reset(self) -> None:
        self._t: list[np.ndarray] = []
        self._deg: list[np.ndarray] = []
        self._gyr: list[np.ndarray] = []
        self._last_run_t: float | None = None
        self._last_end_t = -np.inf
        self._running = False
        self.count = 0

    def add(self, t_s: np.ndarray, deg: np.ndarray, shank_gyr_rad_s: np.ndarray) -> None:
        self._t.append(np.asarray(t_s, float))
        self._deg.append(np.asarray(deg, float))
        self._gyr.append(np.asarray(shank_gyr_rad_s, float))

    def _window(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t, d, g = np.concatenate(self._t), np.concatenate(self._deg), np.concatenate(self._gyr)
        keep = t >= t[-1] - WINDOW_S
        t, d, g = t[keep], d[keep], g[keep]
        self._t, self._deg, self._gyr = [t], [d], [g]
        return t, d, g

    def maybe_run(self, spawn: Callable[[Any], Any]) -> None:
        if self._running or not self._t:
            return
        t_end = float(self._t[-1][-1])
        if self._last_run_t is None:
            self._last_run_t = float(self._t[0][0])
        if t_end - self._last_run_t < RUN_EVERY_S:
            return
        self._last_run_t = t_end
        self._running = True
        spawn(self._run(*self._window()))

    async def _run(self, t: np.ndarray, d: np.ndarray, g: np.ndarray) -> None:
        try:
            items = await asyncio.to_thread(self.segment, t, d, g)
        except Exception:
            log.exception("live stride segmentation failed")
            items = []
        finally:
            self._running = False
        limit = float(t[-1]) - MARGIN_S
        for item in sorted(items, key=lambda s: s["t_end_s"]):
            if self._last_end_t + 1e-6 < item["t_end_s"] <= limit:
                self._last_end_t = item["t_end_s"]
                self.count += 1
                self.publish(P.dumps(P.json_safe({"type": "stride", **item, "index": self.count - 1})))
