"""Live latency and capacity: M server processes, N gateways at 1000 Hz in 20 ms packets,
one viewer each; latency = a packet's send (gateway, just before ``send``) to the arrival of
the angle message holding its last sample (viewer), both timed in this client process.

    python benchmarks/live_latency.py --sessions 1
    python benchmarks/live_latency.py --sessions 20 --duration 20
    python benchmarks/live_latency.py --sessions 100 --binary --servers 2 --client-cpu 1

Each server is the real service (``kneetrack.service.app.create_app``; SQLite in a temp dir
shared by all of them, or ``--database-url``) under uvicorn in its own process; session i goes
to server i % M for its gateway, its viewer and its phase requests (``--broker-url`` hands
KNEETRACK_BROKER_URL to the servers, which then queue processing for ``kneetrack worker``
processes: ``--workers K`` of them are started, 2 by default with a broker). Each session is calibrated through the live phases (still,
aa, accept; simulated athlete, replayed as fast as acked), goes ``live`` and then receives
simulated running in real time; only that part is measured. Every gateway and viewer is first
connected (and its packets encoded); then all start together, staggered over one packet interval
(independent treadmills), not in lock-step.

Reported: p50/p90/p95/p99/max latency, samples lost in storage (counted in the servers' stream
files after they stopped) and at the viewers, and the CPU of every server process and of this
client (``--client-cpu K`` pins the client to CPU K so its own work is measured apart).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from live_bench_procs import (
    coach_token,
    cpu_seconds,
    free_port,
    private_namespace,
    start_server,
    start_workers,
    stored_samples,
)

WARMUP_S = 2.0
SETUP_CONCURRENCY = 10  # sessions calibrated at once (not measured; more only time out)


def simulate(duration_s: float):
    from kneetrack.simulate import simulate_continuous

    trial = simulate_continuous(seed=1, motions=("running",), sampling_rate_hz=1000.0,
                                motion_s=duration_s + 1.0)
    seg = {label: (t0, t1) for label, t0, t1 in trial.segments}
    rec = trial.recording
    calib = (rec.slice_time(0.0, seg["still"][1]), rec.slice_time(seg["still"][1], seg["aa"][1] + 0.5))
    return calib, rec.slice_time(seg["aa"][1] + 0.5, 1e9)


def _loads(raw):
    try:
        import orjson

        return orjson.loads(raw)
    except ImportError:  # pragma: no cover
        return json.loads(raw)


async def _calibrate_live(base: str, base_ws: str, sid: int, calib, token: str) -> None:
    """The coach's flow at full speed: still, aa, accept, live (samples replayed as fast as acked)."""
    import httpx

    from kneetrack.service.live.gateway import Gateway

    async with httpx.AsyncClient(base_url=base, timeout=120, limits=httpx.Limits(keepalive_expiry=2.0),
                                 headers={"Authorization": f"Bearer {token}"}) as c:
        async def phase(p: str) -> None:
            r = await c.post(f"/api/sessions/{sid}/live/phase", json={"phase": p})
            if r.status_code >= 400:
                raise RuntimeError(f"session {sid}: phase {p}: {r.status_code} {r.text}")

        async def wait(target: str) -> None:
            while (st := (await c.get(f"/api/sessions/{sid}/live")).json())["phase"] != target:
                if st["phase"] == "idle":
                    raise RuntimeError(f"session {sid}: calibration failed: {st['message']}")
                await asyncio.sleep(0.1)

        url = f"{base_ws}/ws/sessions/{sid}/ingest"
        # Still and AA are pressed once the sensors are connected (the server refuses them before)
        await Gateway(calib[0], url, rate=0, binary=True, token=token, once_connected=lambda: phase("still")).run()
        await wait("still_done")
        await Gateway(calib[1], url, rate=0, binary=True, token=token, once_connected=lambda: phase("aa")).run()
        await wait("review")
        await phase("accept")
        await phase("live")


def setup_sessions(ports: list[int], n: int, calib, token: str) -> list[int]:
    """Create n sessions (through the first server) and calibrate session i on server i % M."""
    import httpx

    headers = {"Authorization": f"Bearer {token}"}
    c = httpx.Client(base_url=f"http://127.0.0.1:{ports[0]}", timeout=60, headers=headers,
                     limits=httpx.Limits(keepalive_expiry=2.0))  # < uvicorn 5 s
    a = c.post("/api/athletes", json={"name": "Benchmark", "side": "right"}).json()
    if "id" not in a:
        raise RuntimeError(f"creating the athlete failed: {a}")
    while c.get(f"/api/athletes/{a['id']}").status_code == 404:  # committed just after the reply
        time.sleep(0.05)
    sids = []
    for _ in range(n):
        s = c.post("/api/sessions", json={"athlete_id": a["id"], "date": "2026-03-01", "side": "right"}).json()
        if "id" not in s:
            raise RuntimeError(f"creating a session failed: {s}")
        while c.get(f"/api/sessions/{s['id']}").status_code == 404:  # committed just after the reply
            time.sleep(0.05)
        sids.append(s["id"])

    def port(i: int) -> int:
        return ports[i % len(ports)]

    async def all_sessions():
        gate = asyncio.Semaphore(SETUP_CONCURRENCY)

        async def one(i: int, sid: int) -> None:
            async with gate:
                await _calibrate_live(f"http://127.0.0.1:{port(i)}", f"ws://127.0.0.1:{port(i)}", sid, calib, token)

        await asyncio.gather(*(one(i, sid) for i, sid in enumerate(sids)))

    asyncio.run(all_sessions())
    # accept stores the still/AA slices as recordings: let their processing finish before measuring
    deadline = time.monotonic() + 300
    for sid in sids:
        while True:
            recs = c.get(f"/api/sessions/{sid}").json()["recordings"]
            if len(recs) >= 2 and not any(r["status"] in ("queued", "processing") for r in recs):
                break
            if time.monotonic() > deadline:
                raise RuntimeError("the calibration recordings are still processing after 300 s (with "
                                   "--broker-url they need `kneetrack worker`s: --workers K, see their logs)")
            time.sleep(0.2)
    return sids


async def run_session(base_ws: str, sid: int, run, packet_ms: float, binary: bool, compression: bool,
                      results: dict, token: str, start: StartLine, offset_s: float) -> None:
    from websockets.asyncio.client import connect

    from kneetrack.service.live import protocol as P

    n_per = int(round(packet_ms * run.sampling_rate_hz / 1000.0))
    values = np.column_stack([run.thigh_acc_m_s2, run.thigh_gyr_rad_s, run.shank_acc_m_s2, run.shank_gyr_rad_s])
    chunks = [(run.t_s[i:i + n_per], values[i:i + n_per]) for i in range(0, len(run) - n_per + 1, n_per)]
    last_t = [round(float(t[-1]), 6) for t, _ in chunks]
    sent: dict[float, float] = {}
    recv: dict[float, float] = {}
    n_angle_samples = 0
    acks = {"seq": None, "n": 0}

    comp = "deflate" if compression else None
    headers = {"Authorization": f"Bearer {token}"}
    async with connect(f"{base_ws}/ws/sessions/{sid}/live", max_size=None, compression=comp,
                       additional_headers=headers) as viewer, \
            connect(f"{base_ws}/ws/sessions/{sid}/ingest", max_size=None, compression=comp,
                    additional_headers=headers) as gw:
        async def watch():
            nonlocal n_angle_samples
            async for raw in viewer:
                now = time.monotonic()
                msg = _loads(raw)
                if msg["type"] == "angle":
                    ts = msg["t"]
                    n_angle_samples += len(ts)
                    for tt in ts[n_per - 1::n_per] if len(ts) % n_per == 0 else ts:
                        recv.setdefault(tt, now)

        async def acker():
            async for raw in gw:
                msg = _loads(raw)
                if msg["type"] == "ack":
                    acks["seq"], acks["n"] = msg["seq"], msg["n_samples"]

        await gw.send(P.hello_message(run.sampling_rate_hz, "right", gateway="benchmark"))
        welcome = json.loads(await gw.recv())
        seq0 = welcome["resume_from_seq"] or 0  # the stream goes on after the calibration packets
        frames = [P.encode_binary_samples(seq0 + k, t, v) if binary else P.encode_samples_json(seq0 + k, t, v)
                  for k, (t, v) in enumerate(chunks)]
        n0 = welcome["n_samples"]
        wt = asyncio.create_task(watch())
        at = asyncio.create_task(acker())
        start_at = await start.ready()  # every session connected and welcomed: all start together
        await asyncio.sleep(max(0.0, start_at + offset_s - time.monotonic()))
        t0 = time.monotonic()
        for k, frame in enumerate(frames):
            due = t0 + (k + 1) * packet_ms / 1000.0  # a packet leaves once its last sample exists
            delay = due - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)
            sent[last_t[k]] = time.monotonic()
            await gw.send(frame)
        deadline = time.monotonic() + 10
        while (n_angle_samples < len(frames) * n_per or acks["seq"] != seq0 + len(frames) - 1) \
                and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        wt.cancel()
        at.cancel()
    measured = [t for t in last_t[int(WARMUP_S * 1000 / packet_ms):] if t in recv]
    lat = [(recv[t] - sent[t]) * 1000 for t in measured]
    if os.environ.get("LIVE_BENCH_DUMP"):
        with open(os.environ["LIVE_BENCH_DUMP"], "a") as fh:
            for t in measured:
                fh.write(f"{sid},{sent[t]:.6f},{(recv[t] - sent[t]) * 1000:.3f}\n")
    results[sid] = {"latency_ms": lat, "n_sent": len(frames) * n_per, "n_viewer": n_angle_samples,
                    "n_acked": acks["n"] - n0, "n0": n0, "missing_packets": sum(t not in recv for t in last_t)}


class StartLine:
    """The sessions' common start: once the last one is connected and welcomed (connecting many at
    once is not what is measured; a fixed delay let the first few stream seconds before the rest)."""

    def __init__(self, n: int):
        self.n, self.waiting, self.t0 = n, 0, time.monotonic()
        self.event = asyncio.Event()
        self.at = 0.0
        self.connect_s = 0.0

    async def ready(self) -> float:
        self.waiting += 1
        if self.waiting == self.n:
            self.connect_s = time.monotonic() - self.t0
            self.at = time.monotonic() + 0.2
            self.event.set()
            print(f"connecting every gateway and viewer and encoding their packets: {self.connect_s:.2f} s; "
                  "streaming", file=sys.stderr, flush=True)
        await self.event.wait()
        return self.at


async def run_all(ports: list[int], sids: list[int], run, packet_ms: float, binary: bool, compression: bool,
                  token: str) -> dict:
    results: dict = {}
    start = StartLine(len(sids))  # gateway i starts i/N of a packet after the common start
    await asyncio.gather(*(run_session(f"ws://127.0.0.1:{ports[i % len(ports)]}", sid, run, packet_ms, binary,
                                       compression, results, token, start, packet_ms / 1000.0 * i / len(sids))
                           for i, sid in enumerate(sids)))
    return results


def _event_loop_run(coro):
    """asyncio.run, on uvloop when installed (less client overhead: it must not be what we measure)."""
    try:
        import uvloop

        return uvloop.run(coro)
    except ImportError:  # pragma: no cover
        return asyncio.run(coro)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=1)
    ap.add_argument("--duration", type=float, default=20.0, help="seconds of real-time streaming per session")
    ap.add_argument("--packet-ms", type=float, default=20.0)
    ap.add_argument("--binary", action="store_true", help="compact binary frames instead of JSON")
    ap.add_argument("--ws", default="auto", help="uvicorn WebSocket implementation (auto, websockets, "
                    "websockets-sansio, wsproto); `kneetrack serve` uses auto")
    ap.add_argument("--compression", action="store_true",
                    help="let the clients offer permessage-deflate (browsers do; costs CPU on both ends)")
    ap.add_argument("--servers", type=int, default=1, help="server processes (session i goes to server i %% M)")
    ap.add_argument("--database-url", default="", help="the servers' database (default: SQLite in the temp dir)")
    ap.add_argument("--broker-url", default="", help="KNEETRACK_BROKER_URL for the servers (e.g. redis://...)")
    ap.add_argument("--workers", type=int, default=None,
                    help="`kneetrack worker` processes to start (default: 2 with --broker-url, else 0)")
    ap.add_argument("--client-cpu", type=int, default=None, help="pin this load client to CPU K")
    args = ap.parse_args(argv)
    load0 = f"{os.getloadavg()[0]:.2f}"
    with tempfile.TemporaryDirectory() as tmp_s, private_namespace(args.database_url, args.broker_url):
        tmp = Path(tmp_s)
        calib, run = simulate(args.duration)
        token = coach_token(tmp / "data", args.database_url)
        ports, procs = [], []
        try:
            for i in range(args.servers):  # one after the other: each finds the database migrated
                ports.append(free_port())
                procs.append(start_server(tmp / "data", ports[-1], args.ws, index=i,
                                          database_url=args.database_url, broker_url=args.broker_url))
            n_workers = args.workers if args.workers is not None else (2 if args.broker_url else 0)
            if n_workers:  # (not counted in the server CPU: they only process the calibration recordings)
                procs += start_workers(tmp / "data", n_workers, args.database_url, args.broker_url, tmp)
            t_setup = time.monotonic()
            sids = setup_sessions(ports, args.sessions, calib, token)
            print(f"setup (calibration of {len(sids)} session(s) through the live phases): "
                  f"{time.monotonic() - t_setup:.1f} s", file=sys.stderr)
            if args.client_cpu is not None:  # after the servers started: they must not inherit it
                os.sched_setaffinity(0, {args.client_cpu})
            servers = procs[:args.servers]
            cpu0 = [cpu_seconds(p.pid) for p in servers]
            wall0, own0 = time.monotonic(), sum(os.times()[:2])
            results = _event_loop_run(run_all(ports, sids, run, args.packet_ms, args.binary, args.compression,
                                              token))
            wall = time.monotonic() - wall0
            cpus = [(cpu_seconds(p.pid) - c0) / wall for p, c0 in zip(servers, cpu0)]
            client_cpu = (sum(os.times()[:2]) - own0) / wall
        finally:
            for proc in procs:
                proc.send_signal(2)  # SIGINT: uvicorn shuts down cleanly (and a profiler writes its file)
            for proc in procs:
                try:
                    proc.wait(20)
                except subprocess.TimeoutExpired:
                    proc.kill()
        stored = {sid: stored_samples(tmp / "data" / "live" / f"session-{sid}") for sid in sids}
    lat = np.concatenate([r["latency_ms"] for r in results.values()])
    lost_viewer = sum(r["n_sent"] - min(r["n_viewer"], r["n_sent"]) for r in results.values())
    lost_store = sum(r["n_sent"] - (stored[sid] - r["n0"]) for sid, r in results.items())
    lost_acked = sum(r["n_sent"] - r["n_acked"] for r in results.values())
    pct = {q: np.percentile(lat, q) for q in (50, 90, 95, 99)}
    print(f"\nlive latency: {args.sessions} session(s) x 1000 Hz, {args.packet_ms:.0f} ms packets "
          f"({'binary' if args.binary else 'JSON'}{', deflate' if args.compression else ''}), "
          f"{args.duration:.0f} s each, one viewer each, {args.servers} server process(es), "
          f"{os.cpu_count()} CPUs{'' if args.client_cpu is None else f', client on CPU {args.client_cpu}'}")
    print("| sessions | servers | packets measured | p50 ms | p90 ms | p95 ms | p99 ms | max ms "
          "| samples lost (storage) | samples lost (viewers) | server CPU | client CPU |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    print(f"| {args.sessions} | {args.servers} | {len(lat)} | {pct[50]:.1f} | {pct[90]:.1f} | {pct[95]:.1f} | "
          f"{pct[99]:.1f} | {lat.max():.1f} | {lost_store} | {lost_viewer} | "
          f"{' + '.join(f'{c * 100:.0f}%' for c in cpus)} | {client_cpu * 100:.0f}% |")
    print(f"samples not acked: {lost_acked}; load average before/after: {load0} / "
          f"{os.getloadavg()[0]:.2f} (other work on the machine inflates every number)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
