"""What one live packet costs the server, stage by stage (CPU microseconds per 20 ms packet of
1000 Hz samples, median of repeated rounds): decoding a binary or JSON frame, the raw-store append,
the estimator step, the angle message, the strides' bookkeeping and a segmentation run, and the
event-loop hops a packet takes (gateway receiver -> handler through the inbox queue, handler ->
viewer relay through the viewer's queue, as in live/ingest.py and live/hub.py). In one process,
no sockets: it isolates the per-packet work of ``live_latency.py``'s server from the WebSocket
stack and the network (other processes on the machine still slow every stage alike: compare
figures from the same run, or runs back to back).

    python benchmarks/live_packet_cost.py
    PYTHONPATH=<an older checkout>/backend python benchmarks/live_packet_cost.py   # that code's figures
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

N_PER = 20  # samples per packet (20 ms at 1000 Hz)


def _simulated():
    from kneetrack.calibration import calibrate
    from kneetrack.simulate import simulate_continuous

    trial = simulate_continuous(seed=1, motions=("running",), sampling_rate_hz=1000.0, motion_s=30.0)
    seg = {label: (t0, t1) for label, t0, t1 in trial.segments}
    rec = trial.recording
    cal = calibrate(rec.slice_time(0.0, seg["still"][1]), rec.slice_time(seg["still"][1], seg["aa"][1] + 0.5))
    return cal, rec.slice_time(seg["aa"][1] + 0.5, 1e9)


def _per_packet_us(fn, n_packets: int, rounds: int) -> float:
    """Median over rounds of the CPU time per call of fn(k) for k in range(n_packets)."""
    out = []
    for _ in range(rounds):
        t0 = time.process_time()
        for k in range(n_packets):
            fn(k)
        out.append((time.process_time() - t0) / n_packets * 1e6)
    return float(np.median(out))


def _median_of_rounds(run_once, n_packets: int, rounds: int) -> float:
    """Median over rounds of the CPU time of run_once() (which handles n_packets), per packet."""
    out = []
    for _ in range(rounds):
        t0 = time.process_time()
        run_once()
        out.append((time.process_time() - t0) / n_packets * 1e6)
    return float(np.median(out))


def _loop_hops(n_packets: int, *, wait_for: bool) -> None:
    """n packets through the server's event-loop path, without the work: a receiver task puts
    each frame into a bounded inbox and waits for the next one (the socket's readiness, here the
    relay's signal), the handler takes it with a timeout (an ack is due most of the time) through
    live/ingest.py's frame wait (``_server_frame_wait``; ``asyncio.wait_for``, as before it, with ``wait_for``),
    holds the session lock and publishes a message into a viewer queue, whose relay task takes it.
    Three task wake-ups per packet, as in the server."""
    from kneetrack.service.live.hub import Viewer

    _, make_inbox, next_frame = _WAIT_FOR if wait_for else _server_frame_wait()

    async def run() -> None:
        inbox = make_inbox()
        viewer, lock, sent = Viewer(), asyncio.Lock(), asyncio.Event()

        async def receiver() -> None:
            for k in range(n_packets):
                await inbox.put(k)
                await sent.wait()
                sent.clear()
            await inbox.put(None)

        async def handler() -> None:
            while True:
                k = await next_frame(inbox, 1.0)
                if k is None:
                    viewer.put("")
                    return
                async with lock:
                    viewer.put("angle")

        async def relay() -> None:
            while (await viewer.next_messages())[-1]:
                sent.set()

        await asyncio.gather(receiver(), handler(), relay())

    _event_loop_run(run())


_WAIT_FOR = ("wait_for", lambda: asyncio.Queue(64), lambda inbox, timeout: asyncio.wait_for(inbox.get(), timeout))


def _server_frame_wait():
    """live/ingest.py's frame wait, where the code measured has it -> (name, the inbox, the wait):
    ``Inbox.next_frame`` (one armed timer per deadline), ``_next_frame`` (``asyncio.timeout`` per
    frame; stop 33) or ``asyncio.wait_for`` (before)."""
    from kneetrack.service.live import ingest

    if hasattr(ingest, "Inbox"):
        return "ingest.Inbox", lambda: ingest.Inbox(64), lambda inbox, timeout: inbox.next_frame(timeout)
    if hasattr(ingest, "_next_frame"):
        return "ingest._next_frame", lambda: asyncio.Queue(64), ingest._next_frame
    return _WAIT_FOR


def _event_loop_run(coro):
    """On uvloop when installed, as uvicorn runs the server."""
    try:
        import uvloop
    except ImportError:
        return asyncio.run(coro)
    return uvloop.run(coro)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)

    from kneetrack.estimators.fusion import StreamingKneeEstimator
    from kneetrack.service.live import protocol as P
    from kneetrack.service.live.estimator import preload
    from kneetrack.service.live.rows import SHANK_ACC, SHANK_GYR, T, sensor_arrays
    from kneetrack.service.live.store import StreamStore
    from kneetrack.service.live.strides_live import LiveStrides, segment_window

    preload()  # what the live hub loads at server start (the compiled estimator, and frame kernel where there is one)
    cal, run = _simulated()
    values = np.column_stack([run.thigh_acc_m_s2, run.thigh_gyr_rad_s, run.shank_acc_m_s2, run.shank_gyr_rad_s])
    n_packets = len(run) // N_PER
    chunks = [(run.t_s[i * N_PER:(i + 1) * N_PER], values[i * N_PER:(i + 1) * N_PER]) for i in range(n_packets)]
    hello = P.parse_hello(json.loads(P.hello_message(1000.0, "right")))
    binary = [P.encode_binary_samples(k, t, v) for k, (t, v) in enumerate(chunks)]
    text = [P.encode_samples_json(k, t, v) for k, (t, v) in enumerate(chunks)]
    batches = [P.parse_binary_samples(b, hello) for b in binary]
    rows = [b.rows for b in batches]

    res: dict[str, float] = {}
    res["decode binary frame"] = _per_packet_us(lambda k: P.parse_binary_samples(binary[k], hello), n_packets,
                                                args.rounds)
    res["decode JSON frame"] = _per_packet_us(lambda k: P.parse_ingest_text(text[k], hello), n_packets, args.rounds)
    # (0 where the decode already gives the rows; a difference of two medians, so clipped at 0)
    res["rows of a decoded batch"] = max(0.0, _per_packet_us(lambda k: P.parse_binary_samples(binary[k], hello).rows,
                                                             n_packets, args.rounds) - res["decode binary frame"])
    with tempfile.TemporaryDirectory() as tmp:
        store = StreamStore(Path(tmp) / "s")
        seq = iter(range(10**9))
        res["store append"] = _per_packet_us(lambda k: store.append(next(seq), batches[k].t_s, batches[k].values,
                                                                    rows[k]), n_packets, args.rounds)
        store.close()

    live_cls = _live_estimator_class()

    def step_all(cls) -> list:  # as live/estimator.py steps it: the rows' views and their times
        est = cls(cal, 1000.0)
        return [np.asarray(est.step(*sensor_arrays(r), t_s=r[:, T]), float) for r in rows]

    deg: list = []
    res[f"estimator step ({live_cls.__name__})"] = _median_of_rounds(
        lambda: deg.__setitem__(slice(None), step_all(live_cls)), n_packets, args.rounds)
    allrows = np.concatenate(rows)
    whole = live_cls(cal, 1000.0).step(*sensor_arrays(allrows), t_s=allrows[:, T])
    max_diff = float(np.max(np.abs(np.concatenate(deg) - whole)))
    ref_diff = None
    if live_cls is not StreamingKneeEstimator:
        ref: list = []
        res["(for comparison: the numpy StreamingKneeEstimator step)"] = _median_of_rounds(
            lambda: ref.__setitem__(slice(None), step_all(StreamingKneeEstimator)), n_packets, args.rounds)
        ref_diff = float(np.max(np.abs(np.concatenate(deg) - np.concatenate(ref))))
    est = StreamingKneeEstimator(cal, 1000.0)
    flags = []
    for r in rows:
        est.step(*sensor_arrays(r))
        flags.append(est.last_flags)
    res["angle message"] = _per_packet_us(
        lambda k: P.angle_message(rows[k][:, T], deg[k], {n: int(np.count_nonzero(m)) for n, m in flags[k].items()}),
        n_packets, args.rounds)
    strides = LiveStrides(lambda m: None)
    res["strides add"] = _per_packet_us(
        lambda k: strides.add(rows[k][:, T], deg[k], rows[k][:, SHANK_GYR], rows[k][:, SHANK_ACC]), n_packets,
        args.rounds)
    allr, alld = np.concatenate(rows), np.concatenate(deg)
    w = slice(0, 8000, 4)  # one window: 8 s decimated to 250 Hz
    t0 = time.process_time()
    for _ in range(args.rounds):
        segment_window(allr[w, T], alld[w], allr[w, SHANK_GYR], allr[w, SHANK_ACC], cal.flexion_axis_shank)
    seg_us = (time.process_time() - t0) / args.rounds * 1e6
    res["strides segmentation (per packet: one 8 s window every 2 s)"] = seg_us / 100

    loop = "uvloop" if _has_uvloop() else "asyncio"
    server_wait = _server_frame_wait()[0]
    res[f"event-loop hops ({loop}, 3 task wake-ups; frame wait: {server_wait})"] = _median_of_rounds(
        lambda: _loop_hops(n_packets, wait_for=False), n_packets, args.rounds)
    if server_wait != "wait_for":
        res[f"(for comparison: the same hops with asyncio.wait_for, {loop})"] = _median_of_rounds(
            lambda: _loop_hops(n_packets, wait_for=True), n_packets, args.rounds)

    print(f"per-packet server work, {N_PER} samples per packet, {n_packets} packets, median of {args.rounds} rounds")
    print("| stage | CPU us per packet |")
    print("|---|---:|")
    for name, us in res.items():
        print(f"| {name} | {us:.1f} |")
    binary_total = sum(v for k, v in res.items() if k != "decode JSON frame" and not k.startswith("(for comparison"))
    print(f"| total (binary frames) | {binary_total:.1f} |")
    print(f"estimator packet by packet vs in one piece: max |difference| {max_diff:.2e} deg")
    if ref_diff is not None:
        print(f"compiled vs numpy estimator, packet by packet: max |difference| {ref_diff:.2e} deg")
    return 0


def _live_estimator_class():
    """The estimator class the live server steps (the compiled one where the code measured has it)."""
    try:
        from kneetrack.estimators.fusion.compiled import CompiledKneeEstimator
    except ImportError:
        from kneetrack.estimators.fusion import StreamingKneeEstimator

        return StreamingKneeEstimator
    return CompiledKneeEstimator


def _has_uvloop() -> bool:
    try:
        import uvloop  # noqa: F401
    except ImportError:
        return False
    return True


if __name__ == "__main__":
    sys.exit(main())
