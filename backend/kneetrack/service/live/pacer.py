"""The angle pacer: the live estimator's angles go to the viewers in ``angle`` messages at
about 50 per second per session (a token bucket with short bursts to absorb packet jitter);
angles that arrive between messages wait and go out together, on a timer if nothing else
comes. Runs on the event loop."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

import numpy as np

from kneetrack.service.live import protocol as P
from kneetrack.service.live.recent import RecentAngles

ANGLE_MESSAGES_PER_S = 50.0  # angle messages per second per session, on average
ANGLE_BURST = 3.0  # ... with up to this many back to back (absorbs packet jitter)


class AnglePacer:
    """Holds angles until the bucket allows a message; ``on_flush`` runs after each message."""

    def __init__(self, publish: Callable[[str], None], on_flush: Callable[[], None]):
        self.publish = publish
        self.on_flush = on_flush
        self._t: list[np.ndarray] = []
        self._deg: list[np.ndarray] = []
        self._flags: dict[str, int] = {}  # health-flag sample counts of the pending angles
        self._tokens, self._tokens_t = ANGLE_BURST, time.monotonic()
        self._flush_handle: asyncio.TimerHandle | None = None
        self.recent = RecentAngles()  # for a viewer that opens the page later

    def push(self, t_s: np.ndarray, deg: np.ndarray, flags: dict[str, np.ndarray] | None = None) -> None:
        """New angles (and their health-flag masks): sent now if the bucket allows, else soon."""
        self._t.append(t_s)
        self._deg.append(deg)
        for name, mask in (flags or {}).items():
            self._flags[name] = self._flags.get(name, 0) + int(np.count_nonzero(mask))
        now = time.monotonic()
        # token bucket: 50 messages/s on average, bursts of ANGLE_BURST absorb packet jitter
        self._tokens = min(ANGLE_BURST, self._tokens + (now - self._tokens_t) * ANGLE_MESSAGES_PER_S)
        self._tokens_t = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            self.flush()
        elif self._flush_handle is None:
            wait_s = (1.0 - self._tokens) / ANGLE_MESSAGES_PER_S
            self._flush_handle = asyncio.get_running_loop().call_later(wait_s, self._timed_flush)

    def _timed_flush(self) -> None:
        self._flush_handle = None
        now = time.monotonic()
        self._tokens = max(0.0, min(ANGLE_BURST, self._tokens + (now - self._tokens_t) * ANGLE_MESSAGES_PER_S) - 1.0)
        self._tokens_t = now
        self.flush()

    def flush(self) -> None:
        """Send what waits now (nothing if nothing waits) and cancel the timer."""
        if self._flush_handle is not None:
            self._flush_handle.cancel()
            self._flush_handle = None
        if not self._t:
            return
        t = np.concatenate(self._t)
        d = np.concatenate(self._deg)
        flags, self._t, self._deg, self._flags = self._flags, [], [], {}
        self.recent.add(t, d)
        self.publish(P.angle_message(t, d, flags))
        self.on_flush()
