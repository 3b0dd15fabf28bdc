"""What a viewer that opens a session mid-stream (a reload, a second coach's laptop) is sent before
the new messages, so that its page looks like the pages that were open all along: the angles of the
last ``HISTORY_S`` (at most ``HISTORY_HZ``, as the page draws them) and the strides since live began.

Kept in memory by the process that owns the session; after a restart or a move to another process
the history starts again with the next angles."""

from __future__ import annotations

from collections import deque

import numpy as np

from kneetrack.service.live import protocol as P

HISTORY_S = 10.0  # the live page's moving window
HISTORY_HZ = 100.0  # the page decimates to this rate: no need to send more
MAX_STRIDES = 300  # stride messages kept for a page that opens late (about 10 min of running)


class RecentAngles:
    """The angles of the last ``history_s`` of device time, in the chunks they were sent in."""

    def __init__(self, history_s: float = HISTORY_S):
        self.history_s = history_s
        self._chunks: deque[tuple[np.ndarray, np.ndarray]] = deque()

    def clear(self) -> None:
        self._chunks.clear()

    def add(self, t_s: np.ndarray, deg: np.ndarray) -> None:
        if not len(t_s):
            return
        self._chunks.append((t_s, deg))
        t_from = float(t_s[-1]) - self.history_s
        while len(self._chunks) > 1 and float(self._chunks[0][0][-1]) < t_from:
            self._chunks.popleft()

    def message(self) -> str | None:
        """One ``angle`` message with ``"history": true`` (None when there is nothing yet)."""
        if not self._chunks:
            return None
        t = np.concatenate([c[0] for c in self._chunks])
        deg = np.concatenate([c[1] for c in self._chunks])
        keep = t >= t[-1] - self.history_s
        t, deg = t[keep], deg[keep]
        if len(t) > 2 and t[-1] > t[0]:
            step = max(1, int(round((len(t) - 1) / (t[-1] - t[0]) / HISTORY_HZ)))
            # every step-th sample counted back from the newest, so the last angle is the current one
            t, deg = t[::-1][::step][::-1], deg[::-1][::step][::-1]
        angles = {k: np.round(v, 4).tolist() for k, v in P.angle_fields(deg).items()}  # (both knees: two keys)
        return P.dumps(P.json_safe({"type": "angle", "history": True, "t": np.round(t, 6).tolist(), **angles}))


class RecentStrides:
    """The stride messages published since live began (the newest ``MAX_STRIDES``)."""

    def __init__(self, maxlen: int = MAX_STRIDES):
        self.messages: deque[str] = deque(maxlen=maxlen)

    def clear(self) -> None:
        self.messages.clear()

    def add(self, message: str) -> None:
        self.messages.append(message)
