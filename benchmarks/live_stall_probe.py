"""A probe for the live servers' latency tail: wraps a ``live_latency.py`` server and writes what
happens in it, with CLOCK_MONOTONIC times (the client's ``LIVE_BENCH_DUMP`` uses the same clock),
to ``LIVE_PROBE_DIR/server<pid>.jsonl``:

- ``lag``: the event loop ran a 5 ms timer late by more than 10 ms (when, how late);
- ``stall``: the loop had not run for 50 ms, with the loop thread's stack at that moment;
- ``gc``: a garbage collection (generation, duration, objects collected), from ``gc.callbacks``;
- ``strides``: a stride segmentation in the worker thread (start, duration);
- ``recheck``: a socket's token re-check (start, duration, through the thread pool);
- ``append``: a raw-store append (the packet's write) that took more than 2 ms.

    LIVE_PROBE_DIR=/tmp/probe LIVE_BENCH_SERVER_PREFIX=benchmarks/live_stall_probe.py \\
        LIVE_BENCH_DUMP=/tmp/probe/client.csv python benchmarks/live_latency.py --sessions 20 --client-cpu 1
    python benchmarks/live_stall_probe.py --report /tmp/probe

Measurement only: it changes nothing the servers do beyond the probe's own (small) work."""

from __future__ import annotations

import argparse
import json
import os
import runpy
import sys
import threading
import time
import traceback
from pathlib import Path

LAG_TICK_S = 0.005
LAG_REPORT_S = 0.010
STALL_S = 0.050


class Probe:
    def __init__(self, out: Path):
        self.out = out
        self.events: list[dict] = []
        self.lock = threading.Lock()
        self.beat = time.monotonic()
        self.loop_thread: int | None = None
        self._gc_t0 = 0.0

    def add(self, kind: str, **fields) -> None:
        with self.lock:
            self.events.append({"kind": kind, **fields})

    def flush(self) -> None:
        with self.lock:
            events, self.events = self.events, []
        if events:
            with open(self.out, "a") as fh:
                fh.writelines(json.dumps(e) + "\n" for e in events)

    def on_gc(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._gc_t0 = time.monotonic()
        else:
            t1 = time.monotonic()
            self.add("gc", t=self._gc_t0, ms=(t1 - self._gc_t0) * 1e3, gen=info.get("generation"),
                     collected=info.get("collected"))

    async def lag_task(self) -> None:
        import asyncio

        self.loop_thread = threading.get_ident()
        while True:
            t0 = time.monotonic()
            await asyncio.sleep(LAG_TICK_S)
            t1 = time.monotonic()
            self.beat = t1
            late = t1 - t0 - LAG_TICK_S
            if late > LAG_REPORT_S:
                self.add("lag", t=t0, ms=late * 1e3)

    def watchdog(self) -> None:
        reported = 0.0
        while True:
            time.sleep(0.01)
            now, beat = time.monotonic(), self.beat
            if now - beat > STALL_S and beat != reported and self.loop_thread is not None:
                reported = beat
                frame = sys._current_frames().get(self.loop_thread)
                stack = traceback.format_stack(frame)[-8:] if frame is not None else []
                self.add("stall", t=beat, ms=(now - beat) * 1e3,
                         stack=[line.strip().replace("\n", " | ") for line in stack])
            if int(now * 10) % 10 == 0:
                self.flush()


def _timed(probe: Probe, kind: str, fn):
    def wrapper(*args, **kwargs):
        t0 = time.monotonic()
        try:
            return fn(*args, **kwargs)
        finally:
            probe.add(kind, t=t0, ms=(time.monotonic() - t0) * 1e3)
    return wrapper


def _timed_async(probe: Probe, kind: str, fn):
    async def wrapper(*args, **kwargs):
        t0 = time.monotonic()
        try:
            return await fn(*args, **kwargs)
        finally:
            probe.add(kind, t=t0, ms=(time.monotonic() - t0) * 1e3)
    return wrapper


def install(out: Path) -> Probe:
    import gc

    from kneetrack import strides
    from kneetrack.service.auth import access
    from kneetrack.service.live.hub import LiveHub

    probe = Probe(out)
    gc.callbacks.append(probe.on_gc)
    strides.analyse = _timed(probe, "strides", strides.analyse)
    access.SocketRecheck.problem = _timed_async(probe, "recheck", access.SocketRecheck.problem)
    from kneetrack.service.live.store import StreamStore

    append = StreamStore.append

    def timed_append(self, *args, **kwargs):
        t0 = time.monotonic()
        try:
            return append(self, *args, **kwargs)
        finally:
            if (ms := (time.monotonic() - t0) * 1e3) > 2.0:
                probe.add("append", t=t0, ms=ms)

    StreamStore.append = timed_append
    start = LiveHub.start

    async def hub_start(self):
        import asyncio

        self._probe_task = asyncio.get_running_loop().create_task(probe.lag_task())
        return await start(self)

    LiveHub.start = hub_start
    threading.Thread(target=probe.watchdog, daemon=True, name="stall-probe").start()
    import atexit

    atexit.register(probe.flush)
    return probe


def report(directory: Path, top: int = 15) -> None:
    """The server events beside the client's worst packets (``client.csv``: sid, sent, latency ms)."""
    events = []
    for f in sorted(directory.glob("server*.jsonl")):
        events += [dict(json.loads(line), server=f.stem) for line in f.read_text().splitlines()]
    rows = []
    client = directory / "client.csv"
    if client.exists():
        for line in client.read_text().splitlines():
            sid, sent, ms = line.split(",")
            rows.append((float(sent), float(ms), int(sid)))
    by_kind: dict[str, list[float]] = {}
    for e in events:
        by_kind.setdefault(e["kind"], []).append(e["ms"])
    for kind, ms in sorted(by_kind.items()):
        ms.sort()
        print(f"{kind}: {len(ms)} events, median {ms[len(ms) // 2]:.1f} ms, max {ms[-1]:.1f} ms")
    if not rows:
        return
    t_lo, t_hi = min(r[0] for r in rows), max(r[0] for r in rows)
    during = [e for e in events if t_lo - 1 <= e["t"] <= t_hi + 1]
    print(f"during the measured part ({t_hi - t_lo:.0f} s): " + ", ".join(
        f"{k} {sum(e['kind'] == k for e in during)}" for k in sorted({e['kind'] for e in during})))
    rows.sort(key=lambda r: -r[1])
    print(f"worst {top} packets (sent s from the first, latency ms) and the server events overlapping them:")
    for sent, ms, sid in rows[:top]:
        near = [e for e in during if e["t"] <= sent + ms / 1e3 and e["t"] + e["ms"] / 1e3 >= sent]
        what = "; ".join(f"{e['kind']} {e['ms']:.0f} ms at +{e['t'] - t_lo:.3f}" for e in near[:6]) or "nothing"
        print(f"  +{sent - t_lo:7.3f} s  session {sid:3d}  {ms:7.1f} ms  | {what}")


def main() -> None:
    if len(sys.argv) >= 2 and sys.argv[1] == "--report":
        ap = argparse.ArgumentParser()
        ap.add_argument("--report", type=Path)
        ap.add_argument("--top", type=int, default=15)
        args = ap.parse_args()
        report(args.report, args.top)
        return
    out_dir = Path(os.environ.get("LIVE_PROBE_DIR", "/tmp/live-probe"))
    out_dir.mkdir(parents=True, exist_ok=True)
    install(out_dir / f"server{os.getpid()}.jsonl")
    script = sys.argv[1]
    sys.argv = sys.argv[1:]
    runpy.run_path(script, run_name="__main__")


if __name__ == "__main__":
    main()
