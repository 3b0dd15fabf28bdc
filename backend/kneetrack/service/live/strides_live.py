"""Strides during the live phase: run ``kneetrack.strides`` on 8 s windows of the stream (in a
worker thread) and publish each newly completed stride once.

The windows are laid on the stream's own clock: one ends every ``RUN_EVERY_S`` of device time,
whatever the wall clock says. A window is segmented once every sample up to its end has arrived;
a worker that falls behind (a gateway sending a backlog faster than real time, a loaded machine)
segments the windows it missed, in order, before it stops, and Stop segments the tail. So the
same stream gives the same strides however fast it comes."""

from __future__ import annotations

import asyncio
import logging
import random
from collections.abc import Callable
from typing import Any

import numpy as np

# imported here, not in the first worker thread: that import stalled every live session once
from kneetrack import strides as S
from kneetrack.service.live import protocol as P
from kneetrack.service.live import strides_pool
from kneetrack.service.live.recent import RecentStrides

log = logging.getLogger(__name__)

WINDOW_S = 8.0  # seconds of stream segmented each time
RUN_EVERY_S = 2.0  # device time between window ends (a stride is reported 0.3-2.3 s after it ends)
MAX_RATE_HZ = 250.0  # each window is decimated to at most this rate (CPU: 20 sessions on 2 cores)
MARGIN_S = 0.3  # a stride ending this close to the window's end may still change: wait
RUNS_PER_JOB = 4  # windows per worker job; a backlog goes in several jobs so other sessions get turns
MAX_BACKLOG_S = 600.0  # stream a late worker still catches up on (memory: ~20 MB at 500 Hz); older is skipped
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


def decimate(t_s: np.ndarray, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """Every n-th sample from the first, so that the rate is at most ``MAX_RATE_HZ``."""
    if len(t_s) > 2 and t_s[-1] > t_s[0]:
        step = max(1, int(round((len(t_s) - 1) / (t_s[-1] - t_s[0]) / MAX_RATE_HZ)))
        return tuple(x[::step] for x in (t_s, *arrays))
    return (t_s, *arrays)


def windows(t_s: np.ndarray, knee_deg: np.ndarray, shank_gyr_rad_s: np.ndarray, shank_acc_m_s2: np.ndarray,
            due: list[tuple[float, float]]) -> list[tuple[tuple[np.ndarray, ...], float]]:
    """Each due window's samples (its ``WINDOW_S`` up to its end, ``t_s`` increasing), decimated, with
    the latest stride end it may publish; windows of fewer than 3 samples are left out."""
    out = []
    for end, limit in due:
        i0, i1 = np.searchsorted(t_s, end - WINDOW_S, "left"), np.searchsorted(t_s, end, "right")
        if i1 - i0 > 2:
            out.append((decimate(t_s[i0:i1], knee_deg[i0:i1], shank_gyr_rad_s[i0:i1], shank_acc_m_s2[i0:i1]), limit))
    return out


def segment_windows(segment: Callable[..., list[dict]], shank_axis: np.ndarray | None,
                    runs: list[tuple[tuple[np.ndarray, ...], float]]) -> list[tuple[list[dict], float]]:
    """Each window's strides with the end they may reach (run in ``strides_pool``'s helper process)."""
    return [(segment(*arrays, shank_axis), limit) for arrays, limit in runs]


class LiveStrides:
    """Keeps the live angle and shank gyro not yet segmented; emits ``stride`` messages.

    ``first_end_s``: where the first window ends, in seconds after the first sample (default:
    random in (0, ``RUN_EVERY_S``], so that sessions started together do not segment all at once)."""

    def __init__(self, publish: Callable[[str], None], segment: Callable[..., list[dict]] = segment_window,
                 first_end_s: float | None = None, extra: dict | None = None):
        self.publish = publish
        self.extra = dict(extra or {})  # fields every stride message carries (both knees: its "leg")
        self.segment = segment
        self.first_end_s = first_end_s
        self.shank_axis: np.ndarray | None = None  # flexion axis in shank-sensor coordinates
        self.on_window: Callable[[np.ndarray], None] | None = None  # sees each job's angles (cheap checks)
        self._idle = asyncio.Event()
        self._generation = 0  # a job started before a reset publishes nothing
        self.recent = RecentStrides()  # for a viewer that opens the page later
        self.reset()

    def reset(self) -> None:
        self._t: list[np.ndarray] = []
        self._deg: list[np.ndarray] = []
        self._gyr: list[np.ndarray] = []
        self._acc: list[np.ndarray] = []
        self._grid_t0: float | None = None  # window k ends at _grid_t0 + k * RUN_EVERY_S
        self._next_k = 0
        self._last_end_t = -np.inf
        self._running = False
        self._idle.set()
        self._spawn: Callable[[Any], Any] | None = None
        self._generation += 1
        self.count = 0
        self.recent.clear()

    def add(self, t_s: np.ndarray, deg: np.ndarray, shank_gyr_rad_s: np.ndarray, shank_acc_m_s2: np.ndarray) -> None:
        self._t.append(np.asarray(t_s, float))
        self._deg.append(np.asarray(deg, float))
        self._gyr.append(np.asarray(shank_gyr_rad_s, float))
        self._acc.append(np.asarray(shank_acc_m_s2, float))

    # ------------------------------------------------------------------ which windows
    def _end(self, k: int) -> float:
        return self._grid_t0 + k * RUN_EVERY_S

    def _due(self, final: bool) -> list[tuple[float, float]]:
        """The next windows whose samples have all arrived, as (end, the latest stride end it may
        publish), at most ``RUNS_PER_JOB``; with ``final`` (no more samples will come) also the
        window ending at the last sample, which may publish up to it."""
        if not self._t:
            return []
        t_first, t_last = float(self._t[0][0]), float(self._t[-1][-1])
        if self._grid_t0 is None:
            first = random.uniform(1e-3, RUN_EVERY_S) if self.first_end_s is None else self.first_end_s
            self._grid_t0 = t_first + first
        behind = int((t_last - MAX_BACKLOG_S - self._end(self._next_k)) // RUN_EVERY_S)
        if behind > 0:
            log.warning("live strides: %.0f s of stream skipped (the segmentation is too far behind)",
                        behind * RUN_EVERY_S)
            self._next_k += behind
        due = []
        while len(due) < RUNS_PER_JOB and self._end(self._next_k) <= t_last:
            due.append((self._end(self._next_k), self._end(self._next_k) - MARGIN_S))
            self._next_k += 1
        if final and len(due) < RUNS_PER_JOB and t_last > self._end(self._next_k - 1):
            due.append((t_last, t_last))
            self._grid_t0, self._next_k = t_last + RUN_EVERY_S, 0  # nothing more is due after the tail
        return due

    def _take(self, start_s: float, end_s: float) -> tuple[np.ndarray, ...]:
        """Copies of the samples in [start_s, end_s]; the history before ``start_s`` is dropped."""
        t, d = np.concatenate(self._t), np.concatenate(self._deg)
        g, a = np.concatenate(self._gyr), np.concatenate(self._acc)
        keep = t >= start_s
        t, d, g, a = t[keep], d[keep], g[keep], a[keep]
        self._t, self._deg, self._gyr, self._acc = [t], [d], [g], [a]
        upto = t <= end_s
        return t[upto], d[upto], g[upto], a[upto]

    # ------------------------------------------------------------------ running them
    def maybe_run(self, spawn: Callable[[Any], Any]) -> None:
        """Start a worker job on the windows that are due (nothing while one runs: it starts the next)."""
        self._spawn = spawn
        if not self._running:
            self._start(self._due(final=False), spawn)

    def _start(self, due: list[tuple[float, float]], spawn: Callable[[Any], Any]) -> bool:
        """A worker job on ``due`` (True), or nothing to do (False)."""
        if not due:
            return False
        window = self._take(due[0][0] - WINDOW_S, due[-1][0])
        if self.on_window is not None:
            self.on_window(window[1])
        self._running = True
        self._idle.clear()
        spawn(self._run(*window, due=due))
        return True

    async def finish(self) -> None:
        """Segment everything not yet segmented, the tail up to the last sample too (at Stop)."""
        while self._running:
            await self._idle.wait()
        while due := self._due(final=True):
            window = self._take(due[0][0] - WINDOW_S, due[-1][0])
            self._running = True
            self._idle.clear()
            await self._run(*window, due=due, chain=False)


    async def _run(self, t: np.ndarray, d: np.ndarray, g: np.ndarray, a: np.ndarray,
                   due: list[tuple[float, float]], chain: bool = True) -> None:
        started_next, generation = False, self._generation
        try:
            try:
                runs = await strides_pool.run(segment_windows, self.segment, self.shank_axis,
                                              windows(t, d, g, a, due))
            except Exception:
                log.exception("live stride segmentation failed")
                runs = []
            if generation != self._generation:  # reset meanwhile (a new live stretch)
                return
            self._running = False
            for items, limit in runs:
                self._publish_new(items, limit)
            if chain and self._spawn is not None:  # the windows that fell due meanwhile (a backlog)
                started_next = self._start(self._due(final=False), self._spawn)
        finally:
            if not started_next and generation == self._generation:
                self._running = False
                self._idle.set()

    def _publish_new(self, items: list[dict], limit: float) -> None:
        """The strides after the last one published, up to ``limit``, each once and in order."""
        for item in sorted(items, key=lambda s: s["t_end_s"]):
            if self._last_end_t + SAME_END_S < item["t_end_s"] <= limit:
                self._last_end_t = item["t_end_s"]
                self.count += 1
                msg = P.dumps(P.json_safe({"type": "stride", **item, "index": self.count - 1, **self.extra}))
                self.recent.add(msg)
                self.publish(msg)
