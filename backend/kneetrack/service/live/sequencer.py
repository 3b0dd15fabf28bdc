"""In-order delivery of a gateway's packets by sequence number (docs/protocol.md, "Sequence
numbers, acks, gaps, resume"): duplicates dropped, short reordering held, gaps declared."""

from __future__ import annotations

from kneetrack.service.live.protocol import SampleBatch


class Sequencer:
    """In-order delivery of packets by ``seq``: duplicates dropped, short reordering held,
    gaps declared (never filled in). ``acked`` is the highest seq up to which everything
    has been stored or declared missing; a reconnecting gateway resends from ``acked + 1``."""

    def __init__(self, acked: int | None, *, last_t_s: float | None = None, max_pending: int = 32,
                 hold_s: float = 0.2):
        self.acked = acked
        self.last_t_s = last_t_s  # the last sample let through (the store has it, or is about to)
        self.max_pending = max_pending
        self.hold_s = hold_s
        self.pending: dict[int, SampleBatch] = {}
        self._pending_since: float | None = None

    @property
    def next_seq(self) -> int | None:
        return None if self.acked is None else self.acked + 1

    def reset_pending(self) -> None:
        self.pending.clear()
        self._pending_since = None

    def offer(self, batch: SampleBatch, now: float) -> tuple[list[SampleBatch], list[tuple], bool]:
        """-> (batches ready in order, gap events (first_missing, last_missing), duplicate?)."""
        if self.acked is None:
            self.acked = batch.seq - 1  # the first packet ever defines where the stream starts
        if batch.seq <= self.acked or batch.seq in self.pending:
            return [], [], True
        self.pending[batch.seq] = batch
        if self._pending_since is None:
            self._pending_since = now
        gaps: list[tuple] = []
        if len(self.pending) > self.max_pending:
            gaps.append(self._skip_to_pending())
        ready = self._drain(now)
        return ready, gaps, False

    def expire(self, now: float, *, force: bool = False) -> tuple[list[SampleBatch], list[tuple]]:
        """Declare the gap in front of packets held longer than ``hold_s`` (or all, if ``force``)."""
        ready: list[SampleBatch] = []
        gaps: list[tuple] = []
        while self.pending and (force or (self._pending_since is not None and now - self._pending_since >= self.hold_s)):
            gaps.append(self._skip_to_pending())
            ready += self._drain(now)
        return ready, gaps

    def time_to_expiry(self, now: float) -> float | None:
        if not self.pending or self._pending_since is None:
            return None
        return max(0.0, self.hold_s - (now - self._pending_since))

    def _skip_to_pending(self) -> tuple[int, int]:
        first = self.acked + 1
        low = min(self.pending)
        self.acked = low - 1
        return (first, low - 1)

    def _drain(self, now: float) -> list[SampleBatch]:
        ready = []
        while self.acked + 1 in self.pending:
            self.acked += 1
            ready.append(self.pending.pop(self.acked))
            self.last_t_s = float(ready[-1].t_s[-1])
        if not self.pending:
            self._pending_since = None
        elif ready:
            self._pending_since = now  # a new hole starts waiting now
        return ready
