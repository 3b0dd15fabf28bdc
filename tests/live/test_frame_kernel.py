"""The compiled rows-and-checks of a binary frame (live/frame_kernel.py) give the numpy path's
answer: the same rows for a good frame, the same error (code and words) for a bad one."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.service.live import frame_kernel
from kneetrack.service.live import protocol as P


def _hello(both: bool = False) -> P.Hello:
    msg = P.hello_message(1000.0, "both" if both else "right")
    return P.parse_ingest_text(msg, None)


def _frames(rng: np.random.Generator, n_channels: int):
    """Good frames and frames with each fault the checks look for, at random places."""
    for _ in range(60):
        n = int(rng.integers(1, 41))
        t = 100.0 + np.cumsum(rng.uniform(0.0005, 0.0015, n))
        v = rng.normal(0, 5, (n, n_channels)).astype(np.float32)
        fault = rng.integers(0, 7)
        i = int(rng.integers(0, n))
        if fault == 1:
            v[i, int(rng.integers(0, n_channels))] = rng.choice([np.nan, np.inf, -np.inf])
        elif fault == 2:
            t[i] = rng.choice([np.nan, np.inf, -np.inf])
        elif fault == 3 and n > 1:
            t[max(i, 1)] = t[max(i, 1) - 1]  # not strictly increasing
        elif fault == 4 and n > 1:
            t[max(i, 1)] -= 0.01  # back in time
        elif fault == 5:
            t = t + 2e10  # |t| beyond any device clock
        yield P.encode_binary_samples(int(rng.integers(0, 1000)), t, v)


def _parse(frame, hello):
    try:
        b = P.parse_binary_samples(frame, hello)
    except P.ProtocolError as exc:
        return ("error", exc.code, str(exc), exc.seq)
    return ("ok", b.seq, b.rows.copy(), b.t_s.copy(), b.values.copy())


def _same(a, b) -> bool:
    if a[0] != b[0]:
        return False
    if a[0] == "error":
        return a == b
    return a[1] == b[1] and all(np.array_equal(x, y) for x, y in zip(a[2:], b[2:]))


@pytest.mark.parametrize("both", [False, True])
def test_compiled_rows_give_the_numpy_answer_for_good_and_bad_frames(monkeypatch, both):
    hello = _hello(both)
    frames = list(_frames(np.random.default_rng(7 + both), hello.n_channels))
    monkeypatch.setattr(P, "_rows_kernel", None)
    plain = [_parse(f, hello) for f in frames]
    calls = []

    def counted(*args):
        calls.append(frame_kernel.rows_kernel(*args))
        return calls[-1]

    monkeypatch.setattr(P, "_rows_kernel", counted)
    compiled = [_parse(f, hello) for f in frames]
    assert all(_same(a, b) for a, b in zip(plain, compiled))
    kinds = {r[0] if r[0] == "ok" else r[1] for r in plain}
    assert kinds == {"ok", "bad_samples", "bad_time"}  # every branch was tried
    assert len(calls) == len(frames) and calls.count(frame_kernel.OK) == sum(r[0] == "ok" for r in plain)


def test_a_buffer_the_kernel_does_not_take_goes_the_numpy_way(monkeypatch):
    hello = _hello()
    t = np.arange(20) * 0.001
    frame = P.encode_binary_samples(3, t, np.ones((20, 12)))
    unaligned = memoryview(b"x" + frame)[1:]  # its float64 times are not 8-byte aligned
    monkeypatch.setattr(P, "_rows_kernel", frame_kernel.rows_kernel)
    a, b = _parse(frame, hello), _parse(unaligned, hello)
    assert a[0] == b[0] == "ok" and _same(a, b)


def test_the_live_hub_installs_the_kernel(tmp_path, monkeypatch):
    from kneetrack.service.live.hub import LiveHub

    monkeypatch.setattr(P, "_rows_kernel", None)
    LiveHub(data_dir=tmp_path)
    assert P._rows_kernel is frame_kernel.rows_kernel
