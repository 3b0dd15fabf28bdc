"""A socket that floods invalid frames is closed (viewer and ingest sockets, issue 23).

A few bad frames (a gateway bug, a malformed packet) get an ``error`` message each and the socket
goes on. A client that sends :data:`MAX_INVALID_FRAMES` invalid frames within
:data:`INVALID_WINDOW_S` (undecodable or invalid JSON, malformed binary packets, unknown message
types, packets refused for what they claim) is sent a fatal ``error`` with code
``too_many_invalid_frames`` and closed with :data:`CLOSE_POLICY` (1008, policy violation) and a
reason that says why: each error costs the server a parse and a reply, and nothing an honest client
sends looks like that.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

from kneetrack.service.live import protocol as P

MAX_INVALID_FRAMES = 20
INVALID_WINDOW_S = 10.0
CLOSE_POLICY = 1008
FLOOD_CODE = "too_many_invalid_frames"


class InvalidFrames:
    """The times of a socket's recent invalid frames; :meth:`add` says when there are too many."""

    def __init__(self, limit: int = MAX_INVALID_FRAMES, window_s: float = INVALID_WINDOW_S,
                 clock: Callable[[], float] = time.monotonic):
        self.limit = limit
        self.window_s = window_s
        self.clock = clock
        self._times: deque[float] = deque(maxlen=limit)

    def add(self) -> str | None:
        """Count one invalid frame. -> None while within the limit, else the close reason (< 123 bytes)."""
        now = self.clock()
        self._times.append(now)
        while self._times and now - self._times[0] > self.window_s:
            self._times.popleft()
        if len(self._times) < self.limit:
            return None
        return f"{len(self._times)} invalid frames within {self.window_s:g} s; fix the client's messages"

    @staticmethod
    def fatal_message(reason: str) -> str:
        """The last message before the close: the reason and how to fix it."""
        return P.error_message(FLOOD_CODE, f"Closed: {reason} (each error above says what was wrong; "
                               "docs/protocol.md describes the messages).", fatal=True)
