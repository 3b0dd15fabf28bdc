"""Live latency and capacity: one server process, N gateways at 1000 Hz in 20 ms packets,
one viewer each; latency = a packet's send (gateway, just before ``send``) to the arrival of
the angle message holding its last sample (viewer), both timed in this client process.

    python benchmarks/live_latency.py --sessions 1
    python benchmarks/live_latency.py --sessions 20 --duration 20

The server is the real service (``kneetrack.service.app.create_app``, SQLite in a temp dir)
under uvicorn in a separate process. Each session is calibrated through the live phases (still,
aa, accept; simulated athlete, replayed as fast as acked), goes ``live`` and then receives
simulated running in real time; only that part is measured.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

WARMUP_S = 2.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(data_dir: Path, port: int, ws_impl: str = "auto") -> subprocess.Popen:
    script = data_dir.parent / "server.py"
    script.write_text(
        "import uvicorn\nfrom kneetrack.service.app import create_app\n"
        "from kneetrack.service.settings import Settings\n"
        f"uvicorn.run(create_app(Settings(data_dir={str(data_dir)!r}, workers=2)), host='127.0.0.1', "
        f"port={port}, log_level='warning', ws={ws_impl!r})\n"
    )
    prefix = os.environ.get("LIVE_BENCH_SERVER_PREFIX", "").split()  # e.g. "-m cProfile -o /tmp/prof.out"
    proc = subprocess.Popen([sys.executable, *prefix, str(script)])
    import httpx

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/health", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    proc.kill()
    raise RuntimeError("server did not start")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def simulate(duration_s: float):
    from kneetrack.simulate import simulate_continuous

    trial = simulate_continuous(seed=1, motions=("running",), sampling_rate_hz=1000.0,
                                motion_s=duration_s + 1.0)
    seg = {label: (t0, t1) for label, t0, t1 in trial.segments}
    rec = trial.recording
    calib = (rec.slice_time(0.0, seg["still"][1]), rec.slice_time(seg["still"][1], seg["aa"][1] + 0.5))
    return calib, rec.slice_time(seg["aa"][1] + 0.5, 1e9)


async def _calibrate_live(base: str, base_ws: str, sid: int, calib) -> None:
    """The coach's flow at full speed: still, aa, accept, live (samples replayed as fast as acked)."""
    import httpx

    from kneetrack.service.live.gateway import Gateway

    async with httpx.AsyncClient(base_url=base, timeout=120, limits=httpx.Limits(keepalive_expiry=2.0)) as c:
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
        await phase("still")
        await Gateway(calib[0], url, rate=0, binary=True).run()
        await wait("still_done")
        await phase("aa")
        await Gateway(calib[1], url, rate=0, binary=True).run()
        await wait("review")
        await phase("accept")
        await phase("live")


def setup_sessions(base: str, port: int, n: int, calib) -> list[int]:
    import httpx

    c = httpx.Client(base_url=base, timeout=60, limits=httpx.Limits(keepalive_expiry=2.0))  # < uvicorn 5 s
    a = c.post("/api/athletes", json={"name": "Benchmark", "side": "right"}).json()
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

    async def all_sessions():
        await asyncio.gather(*(_calibrate_live(base, f"ws://127.0.0.1:{port}", sid, calib) for sid in sids))

    asyncio.run(all_sessions())
    # accept stores the still/AA slices as recordings: let their processing finish before measuring
    deadline = time.monotonic() + 300
    for sid in sids:
        while True:
            recs = c.get(f"/api/sessions/{sid}").json()["recordings"]
            if len(recs) >= 2 and not any(r["status"] in ("queued", "processing") for r in recs):
                break
            if time.monotonic() > deadline:
                raise RuntimeError("the calibration recordings are still processing after 300 s")
            time.sleep(0.2)
    return sids


async def run_session(base_ws: str, sid: int, run, packet_ms: float, binary: bool, compression: bool,
                      results: dict) -> None:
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
    async with connect(f"{base_ws}/ws/sessions/{sid}/live", max_size=None, compression=comp) as viewer, \
            connect(f"{base_ws}/ws/sessions/{sid}/ingest", max_size=None, compression=comp) as gw:
        async def watch():
            nonlocal n_angle_samples
            async for raw in viewer:
                now = time.monotonic()
                msg = json.loads(raw)
                if msg["type"] == "angle":
                    n_angle_samples += len(msg["t"])
                    for tt in msg["t"][n_per - 1::n_per] if len(msg["t"]) % n_per == 0 else msg["t"]:
                        recv.setdefault(tt, now)

        async def acker():
            async for raw in gw:
                msg = json.loads(raw)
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
        await asyncio.sleep(0.2)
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
                    "n_stored": acks["n"] - n0, "missing_packets": sum(t not in recv for t in last_t)}


async def run_all(port: int, sids: list[int], run, packet_ms: float, binary: bool, compression: bool) -> dict:
    results: dict = {}
    await asyncio.gather(*(run_session(f"ws://127.0.0.1:{port}", sid, run, packet_ms, binary, compression, results)
                           for sid in sids))
    return results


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
    args = ap.parse_args(argv)
    load0 = f"{os.getloadavg()[0]:.2f}"
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        calib, run = simulate(args.duration)
        port = free_port()
        proc = start_server(tmp / "data", port, args.ws)
        try:
            t_setup = time.monotonic()
            sids = setup_sessions(f"http://127.0.0.1:{port}", port, args.sessions, calib)
            print(f"setup (calibration of {len(sids)} session(s) through the live phases): "
                  f"{time.monotonic() - t_setup:.1f} s", file=sys.stderr)
            cpu0, wall0, own0 = cpu_seconds(proc.pid), time.monotonic(), sum(os.times()[:2])
            results = asyncio.run(run_all(port, sids, run, args.packet_ms, args.binary, args.compression))
            wall = time.monotonic() - wall0
            cpu = (cpu_seconds(proc.pid) - cpu0) / wall
            client_cpu = (sum(os.times()[:2]) - own0) / wall
        finally:
            proc.send_signal(2)  # SIGINT: uvicorn shuts down cleanly (and a profiler writes its file)
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
    lat = np.concatenate([r["latency_ms"] for r in results.values()])
    lost_viewer = sum(r["n_sent"] - min(r["n_viewer"], r["n_sent"]) for r in results.values())
    lost_store = sum(r["n_sent"] - r["n_stored"] for r in results.values())
    print(f"\nlive latency: {args.sessions} session(s) x 1000 Hz, {args.packet_ms:.0f} ms packets "
          f"({'binary' if args.binary else 'JSON'}{', deflate' if args.compression else ''}), "
          f"{args.duration:.0f} s each, one viewer each, "
          f"{os.cpu_count()} CPUs")
    print("| sessions | packets measured | p50 ms | p90 ms | p99 ms | max ms | samples lost (storage) "
          "| samples lost (viewers) | server CPU |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    print(f"| {args.sessions} | {len(lat)} | {np.percentile(lat, 50):.1f} | {np.percentile(lat, 90):.1f} | "
          f"{np.percentile(lat, 99):.1f} | {lat.max():.1f} | {lost_store} | {lost_viewer} | {cpu * 100:.0f}% |")
    print(f"client process CPU {client_cpu * 100:.0f}%; load average before/after: {load0} / "
          f"{os.getloadavg()[0]:.2f} (other work on the machine inflates every number)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
