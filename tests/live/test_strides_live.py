"""Live strides: windows laid on the stream's clock, so each stride is published once and the
same strides come out however fast the stream arrives (a worker that falls behind catches up)."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from kneetrack.service.live.strides_live import RUN_EVERY_S, WINDOW_S, LiveStrides


async def _drive(strides: LiveStrides, packets, worker_every: int | None) -> None:
    """Feed ``packets`` (t, deg, gyr, acc); the worker finishes its job only every ``worker_every``
    packets (1: it keeps up; None: only once the whole stream has arrived); then Stop."""
    pending: list = []
    for i, packet in enumerate(packets):
        strides.add(*packet)
        strides.maybe_run(pending.append)
        if worker_every is not None and i % worker_every == worker_every - 1:
            while pending:
                await pending.pop(0)
    while pending:
        await pending.pop(0)
    await strides.finish()


def _zeros_packets(t_end_s: float, packet_s: float = 0.1, dt_s: float = 0.01):
    n = int(round(packet_s / dt_s))
    for i in range(int(round(t_end_s / packet_s))):
        t = (i * n + np.arange(n)) * dt_s
        yield t, np.zeros_like(t), np.zeros((n, 3)), np.zeros((n, 3))


def test_a_stride_seen_again_a_few_ms_off_is_published_once():
    windows = iter([
        [{"t_start_s": 1.0, "t_end_s": 2.1}, {"t_start_s": 2.1, "t_end_s": 3.2}],
        [{"t_start_s": 2.104, "t_end_s": 3.204}, {"t_start_s": 3.204, "t_end_s": 4.3}],  # 4 ms later grid
        [{"t_start_s": 3.2, "t_end_s": 4.296}, {"t_start_s": 4.296, "t_end_s": 5.4}],
    ])
    sent: list[dict] = []
    strides = LiveStrides(lambda m: sent.append(json.loads(m)), first_end_s=4.0,  # windows end at 4, 6, 8 s
                          segment=lambda *a: [dict(x, kind="repetition") for x in next(windows, [])])
    asyncio.run(_drive(strides, _zeros_packets(8.05), worker_every=1))
    ends = [m["t_end_s"] for m in sent]
    assert ends == [2.1, 3.2, 4.3, 5.4] and [m["index"] for m in sent] == [0, 1, 2, 3]


def _every_whole_repetition(period_s: float, spans: list[float]):
    def segment(t, *_):  # every whole repetition inside the window
        spans.append(float(t[-1] - t[0]))
        k = np.arange(np.ceil(t[0] / period_s), np.floor(t[-1] / period_s))
        return [{"t_start_s": a * period_s, "t_end_s": (a + 1) * period_s, "kind": "repetition"} for a in k]
    return segment


@pytest.mark.parametrize("worker_every", [1, 7, 70, None])
def test_no_stride_is_lost_when_the_stream_outruns_the_segmentation(worker_every):
    """A gateway sending a backlog faster than real time: the segmentation (a worker thread)
    finishes only after 0.7 s, 7 s or all of the 40 s of stream have arrived. Every repetition
    is still published once and in order, because the windows that fell due are all segmented."""
    period = 1.1
    sent: list[dict] = []
    spans: list[float] = []
    strides = LiveStrides(lambda m: sent.append(json.loads(m)), segment=_every_whole_repetition(period, spans))
    asyncio.run(_drive(strides, _zeros_packets(40.0), worker_every))
    ends = [m["t_end_s"] for m in sent]
    np.testing.assert_allclose(ends, period * np.arange(1, len(ends) + 1))  # none lost, none twice, in order
    assert ends[-1] > 40.0 - period - 0.02  # the tail too: Stop segments up to the last sample
    assert [m["index"] for m in sent] == list(range(len(sent)))
    # each window is the 8 s a worker keeping up would have segmented (a longer one could be
    # classified differently, e.g. as repetitions when it reaches back into the AA-rotation)
    assert max(spans) <= WINDOW_S + 1e-9
    assert len(spans) >= 40.0 / RUN_EVERY_S - 1  # one per 2 s of the 40 s


@pytest.fixture(scope="module")
def running_stream():
    """A simulated run (truth angle, the shank's gyro and accelerometer) in 0.1 s packets."""
    from kneetrack import simulate as sim

    trial = sim.simulate_continuous(seed=3, motions=("running",), sampling_rate_hz=500.0, motion_s=14.0)
    rec = trial.recording
    m = rec.t_s >= 30.5  # the live stretch of test_simulated_running_angles_and_strides
    t, deg = rec.t_s[m], trial.knee_flexion_deg[m]
    gyr, acc = rec.shank_gyr_rad_s[m], rec.shank_acc_m_s2[m]
    cuts = range(0, len(t), 50)
    return [(t[i:i + 50], deg[i:i + 50], gyr[i:i + 50], acc[i:i + 50]) for i in cuts]


def test_the_same_stream_gives_the_same_strides_at_any_speed(running_stream):
    """Real segmentation of a simulated run: a worker keeping up, one finishing a job every 2 s,
    every 10 s of stream, and one that sees the stream only when it has all arrived, give the same
    strides (the same windows, on the stream's clock), each once."""
    from kneetrack import strides as S

    out = {}
    for every in (1, 20, 100, None):
        sent: list[dict] = []
        strides = LiveStrides(lambda m, sent=sent: sent.append(json.loads(m)), first_end_s=1.3)
        asyncio.run(_drive(strides, running_stream, every))
        out[every] = sent
    assert all(sent == out[1] for sent in out.values())
    gait = [x for x in out[1] if x["kind"] == "gait"]
    t = np.concatenate([p[0] for p in running_stream])
    off = S.analyse("gait", t, *(np.concatenate([p[i] for p in running_stream]) for i in (1, 2)),
                    shank_acc_m_s2=np.concatenate([p[3] for p in running_stream]))
    off_ends = np.array([x["t_end_s"] for x in off["items"]])
    live_ends = np.array([x["t_end_s"] for x in gait])
    # windows reaching back into the standing before the run call its first strides repetitions;
    # from the first gait stride on, every offline stride is there once, the last one included
    assert len(gait) >= 6 and np.all(np.diff(live_ends) > 0.2)
    expected = off_ends[off_ends >= live_ends[0] - 0.02]
    assert len(live_ends) == len(expected)
    np.testing.assert_allclose(live_ends, expected, atol=0.02)
