"""Live latency and capacity: one server process, N gateways at 1000 Hz in 20 ms packets,
one viewer each; latency = a packet's send (gateway, just before ``send``) to the arrival of
the angle message holding its last sample (viewer), both timed in this client process.

    python benchmarks/live_latency.py --sessions 1
    python benchmarks/live_latency.py --sessions 20 --duration 20

The server is the real service (``kneetrack.service.app.create_app``, SQLite in a temp dir)
under uvicorn in a separate process. Each session gets its calibration from uploaded still and
AA recordings (simulated athlete), then goes ``live`` and receives simulated running in real time.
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


def start_server(data_dir: Path, port: int) -> subprocess.Popen:
    code = (
        "import uvicorn; from kneetrack.service.app import create_app; "
        "from kneetrack.service.settings import Settings; "
        f"uvicorn.run(create_app(Settings(data_dir={str(data_dir)!r}, workers=2)), host='127.0.0.1', "
        f"port={port}, log_level='warning')"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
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


def simulate(duration_s: float, tmp: Path):
    from kneetrack.io.native_csv import write_native_csv
    from kneetrack.simulate import simulate_trial

    still = simulate_trial("still", 10.0, 1000.0, seed=1).recording
    aa = simulate_trial("aa", 20.0, 1000.0, seed=1).recording
    run = simulate_trial("running", duration_s, 1000.0, seed=1).recording
    write_native_csv(still, tmp / "still.csv")
    write_native_csv(aa, tmp / "aa.csv")
    return run


def setup_sessions(base: str, n: int, tmp: Path) -> list[int]:
    import httpx

    c = httpx.Client(base_url=base, timeout=60)
    a = c.post("/api/athletes", json={"name": "Benchmark", "side": "right"}).json()
    sids = []
    for _ in range(n):
        s = c.post("/api/sessions", json={"athlete_id": a["id"], "date": "2026-03-01", "side": "right"}).json()
        while c.get(f"/api/sessions/{s['id']}").status_code == 404:  # the create is committed just after its reply
            time.sleep(0.05)
        for role in ("still", "aa"):
            with open(tmp / f"{role}.csv", "rb") as fh:
                r = c.post(f"/api/sessions/{s['id']}/recordings", files={"file": (f"{role}.csv", fh, "text/csv")},
                           data={"role": role, "motion": role})
                if r.status_code >= 400:
                    raise RuntimeError(f"upload failed: {r.status_code} {r.text}")
        sids.append(s["id"])
    deadline = time.monotonic() + 120
    for sid in sids:
        while c.get(f"/api/sessions/{sid}").json().get("calibration") is None:
            if time.monotonic() > deadline:
                raise RuntimeError(f"session {sid} got no calibration from its still/aa uploads")
            time.sleep(0.2)
        r = c.post(f"/api/sessions/{sid}/live/phase", json={"phase": "live"})
        r.raise_for_status()
    return sids


async def run_session(base_ws: str, sid: int, run, packet_ms: float, binary: bool, results: dict) -> None:
    from websockets.asyncio.client import connect

    from kneetrack.service.live import protocol as P

    n_per = int(round(packet_ms * run.sampling_rate_hz / 1000.0))
    values = np.column_stack([run.thigh_acc_m_s2, run.thigh_gyr_rad_s, run.shank_acc_m_s2, run.shank_gyr_rad_s])
    frames, last_t = [], []
    for k, i in enumerate(range(0, len(run) - n_per + 1, n_per)):
        t = run.t_s[i:i + n_per]
        v = values[i:i + n_per]
        frames.append(P.encode_binary_samples(k, t, v) if binary else P.encode_samples_json(k, t, v))
        last_t.append(round(float(t[-1]), 6))
    sent: dict[float, float] = {}
    recv: dict[float, float] = {}
    n_angle_samples = 0
    acks = {"seq": None, "n": 0}

    async with connect(f"{base_ws}/ws/sessions/{sid}/live", max_size=None) as viewer, \
            connect(f"{base_ws}/ws/sessions/{sid}/ingest", max_size=None) as gw:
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
        json.loads(await gw.recv())  # welcome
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
        while (n_angle_samples < len(frames) * n_per or acks["seq"] != len(frames) - 1) and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        wt.cancel()
        at.cancel()
    lat = [(recv[t] - sent[t]) * 1000 for t in last_t[int(WARMUP_S * 1000 / packet_ms):] if t in recv]
    results[sid] = {"latency_ms": lat, "n_sent": len(frames) * n_per, "n_viewer": n_angle_samples,
                    "n_stored": acks["n"], "missing_packets": sum(t not in recv for t in last_t)}


async def run_all(port: int, sids: list[int], run, packet_ms: float, binary: bool) -> dict:
    results: dict = {}
    await asyncio.gather(*(run_session(f"ws://127.0.0.1:{port}", sid, run, packet_ms, binary, results)
                           for sid in sids))
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=1)
    ap.add_argument("--duration", type=float, default=20.0, help="seconds of real-time streaming per session")
    ap.add_argument("--packet-ms", type=float, default=20.0)
    ap.add_argument("--binary", action="store_true", help="compact binary frames instead of JSON")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        run = simulate(args.duration, tmp)
        port = free_port()
        proc = start_server(tmp / "data", port)
        try:
            sids = setup_sessions(f"http://127.0.0.1:{port}", args.sessions, tmp)
            cpu0, wall0 = cpu_seconds(proc.pid), time.monotonic()
            results = asyncio.run(run_all(port, sids, run, args.packet_ms, args.binary))
            cpu = (cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - wall0)
        finally:
            proc.terminate()
            proc.wait(20)
    lat = np.concatenate([r["latency_ms"] for r in results.values()])
    lost_viewer = sum(r["n_sent"] - min(r["n_viewer"], r["n_sent"]) for r in results.values())
    lost_store = sum(r["n_sent"] - r["n_stored"] for r in results.values())
    print(f"\nlive latency: {args.sessions} session(s) x 1000 Hz, {args.packet_ms:.0f} ms packets "
          f"({'binary' if args.binary else 'JSON'}), {args.duration:.0f} s each, one viewer each, "
          f"{os.cpu_count()} CPUs")
    print("| sessions | packets measured | p50 ms | p90 ms | p99 ms | max ms | samples lost (storage) "
          "| samples lost (viewers) | server CPU |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    print(f"| {args.sessions} | {len(lat)} | {np.percentile(lat, 50):.1f} | {np.percentile(lat, 90):.1f} | "
          f"{np.percentile(lat, 99):.1f} | {lat.max():.1f} | {lost_store} | {lost_viewer} | {cpu * 100:.0f}% |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
