"""Sequence handling: in-order delivery, duplicates, reordering, declared gaps."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from kneetrack.service.live.protocol import SampleBatch
from kneetrack.service.live.sequencer import Sequencer


def _b(seq: int) -> SampleBatch:
    return SampleBatch(seq, np.array([seq * 0.02]), np.zeros((1, 12)))


def _seqs(batches):
    return [b.seq for b in batches]


def test_in_order_and_duplicates():
    s = Sequencer(None)
    assert _seqs(s.offer(_b(5), 0.0)[0]) == [5]  # the first packet sets the start
    assert _seqs(s.offer(_b(6), 0.0)[0]) == [6]
    ready, gaps, dup = s.offer(_b(6), 0.0)
    assert ready == [] and gaps == [] and dup
    assert s.acked == 6 and s.next_seq == 7


def test_out_of_order_is_reordered_without_gap():
    s = Sequencer(0)
    assert s.offer(_b(2), 0.0)[0] == []
    assert s.acked == 0  # not acked while 1 is missing
    ready, gaps, dup = s.offer(_b(1), 0.05)
    assert _seqs(ready) == [1, 2] and gaps == [] and not dup


def test_gap_declared_after_hold_time_and_late_packet_is_duplicate():
    s = Sequencer(0, hold_s=0.2)
    s.offer(_b(3), 10.0)
    assert s.time_to_expiry(10.1) > 0
    ready, gaps = s.expire(10.25)
    assert gaps == [(1, 2)] and _seqs(ready) == [3]
    assert s.offer(_b(2), 10.3)[2]  # too late: treated as already handled


def test_gap_declared_when_too_many_held():
    s = Sequencer(0, max_pending=4)
    for q in range(3, 8):
        ready, gaps, _ = s.offer(_b(q), 0.0)
    assert gaps == [(1, 2)] and _seqs(ready) == [3, 4, 5, 6, 7]


def test_reset_pending_forgets_unacked_packets():
    s = Sequencer(0)
    s.offer(_b(2), 0.0)
    s.reset_pending()
    assert s.acked == 0 and s.expire(100.0, force=True) == ([], [])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 3), min_size=1, max_size=40), st.randoms())
def test_any_local_shuffle_with_resends_delivers_each_packet_once_in_order(jitter, rnd):
    n = len(jitter)
    order = sorted(range(1, n + 1), key=lambda q: q + jitter[q - 1])  # packets displaced by <= 3
    resend = [q for q in order if rnd.random() < 0.3]
    s = Sequencer(0)
    out = []
    for q in order + resend:
        out += _seqs(s.offer(_b(q), 0.0)[0])
    out += _seqs(s.expire(0.0, force=True)[0])
    assert out == list(range(1, n + 1))


def _batch(seq: int, t0: float, n: int = 1, rate: float = 1000.0):
    import numpy as np

    from kneetrack.service.live.protocol import SampleBatch

    return SampleBatch(seq, t0 + np.arange(n) / rate, np.zeros((n, 12)))


def test_bounds_separate_a_network_loss_from_a_wild_packet():
    import pytest

    from kneetrack.service.live.bounds import MAX_TIME_JUMP_S, check_jump
    from kneetrack.service.live.protocol import ProtocolError

    def check(batch, **kw):
        check_jump(batch, **{"acked": 100, "last_t_s": 10.0, "last_write_wall": None, "rate_hz": 1000.0, **kw})

    check(_batch(101 + 30_000, 40.0))  # 30 s lost in 1-sample packets: seq and t jump together
    check(_batch(101 + 1_500, 40.0, n=20))  # ... in 20 ms packets
    check(_batch(150, 10.05))  # held reordering
    check(_batch(5, 1e6))  # a duplicate: the sequencer's business, whatever its time
    check(_batch(101, 10.0 + MAX_TIME_JUMP_S))  # a pause within the bound
    check(_batch(101, 3600.0), last_write_wall=__import__("time").time() - 3600)  # the wall clock ran too
    check(_batch(2_000, 10.0), acked=None, last_t_s=None)  # the first packet of a stream sets the start
    for bad in (_batch(10**12, 10.004), _batch(101 + 200, 10.05),  # seq far ahead of its time
                _batch(101, 1e6), _batch(101, 10.001, n=20_000, rate=0.01)):  # time far ahead
        with pytest.raises(ProtocolError) as exc:
            check(bad)
        assert exc.value.code == "implausible_jump" and exc.value.seq == bad.seq
