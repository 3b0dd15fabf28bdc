"""How far ahead of a session's stream a packet may claim to be (docs/protocol.md, "Bounds on a
packet"). One packet with a wild ``seq`` or ``t`` must not move the session: everything honest
after it would be a duplicate or go back in time. A gateway back after a network loss jumps too,
but its ``seq`` and ``t`` jump together and its ``t`` by no more than the wall clock ran meanwhile."""

from __future__ import annotations

import math
import time

from kneetrack.service.live.protocol import ProtocolError, SampleBatch

# device time ahead of the last stored sample, beyond the wall time since that sample was stored
# (a replay faster than real time of a file with a hole in it, clocks that drift)
MAX_TIME_JUMP_S = 300.0
# packets ahead of the last acked seq beyond what the time jump explains (reordering is held up to
# the sequencer's 32 packets)
SEQ_AHEAD_SLACK = 64
# every missing packet held at least one sample, 1 / rate apart: 2 packets per sample period
# leaves room for jittery time stamps and a rate a little off
SEQ_PER_SAMPLE_PERIOD = 2.0

wall_time = time.time  # (tests move the clock)


def check_jump(batch: SampleBatch, *, acked: int | None, last_t_s: float | None,
               last_write_wall: float | None, rate_hz: float | None) -> None:
    """Raise :class:`ProtocolError` (code ``implausible_jump``) for a packet ahead of the stream by
    more than the bounds; duplicates (``seq <= acked``) are the sequencer's business. ``last_t_s``:
    the last sample the sequencer let through (stored, or about to be)."""
    if acked is not None and batch.seq <= acked:
        return
    dt = None
    if last_t_s is not None:
        dt = float(batch.t_s[0]) - last_t_s
        away = max(0.0, wall_time() - last_write_wall) if last_write_wall is not None else 0.0
        span = SEQ_PER_SAMPLE_PERIOD * len(batch) / rate_hz if rate_hz else 0.0  # the packet's own samples
        end = float(batch.t_s[-1]) - last_t_s
        if end > MAX_TIME_JUMP_S + away + span:
            raise ProtocolError(
                f"packet {batch.seq} reaches t = {batch.t_s[-1]:.6g} s, {end:.6g} s after the last sample, but "
                f"the stream was last written {away:.0f} s ago (at most {MAX_TIME_JUMP_S:.0f} s more are "
                "allowed); the packet was dropped and the session is unchanged. A new stream with another "
                "time base needs a stop first.", code="implausible_jump", seq=batch.seq)
    if acked is not None:
        ahead = batch.seq - acked
        allowed = SEQ_AHEAD_SLACK
        if dt is not None and dt > 0 and rate_hz:
            allowed += math.ceil(SEQ_PER_SAMPLE_PERIOD * dt * rate_hz)
        if ahead > allowed:
            raise ProtocolError(
                f"packet seq {batch.seq} is {ahead} packets after the last acked one ({acked}), more than "
                f"{allowed} (its time explains no more); the packet was dropped and the session is unchanged. "
                "Resume from the welcome's resume_from_seq.", code="implausible_jump", seq=batch.seq)
