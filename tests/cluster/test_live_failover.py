"""Issue 24's judging scenario for live sessions: two real ``kneetrack serve`` processes on one
PostgreSQL schema, one Redis namespace and one data folder. A gateway streams to A while a viewer
listens on B and the phases are pressed through B; the gateway moves A -> B -> A while both live
(handover); then ``kneetrack stream --url A --url B`` streams to A, and A is killed with SIGKILL
mid-stream; the gateway reconnects to B, which resumes from the stored stream, and A's viewer reconnects
to B. ``stop`` through B stores a recording that holds every sample the gateway sent (all acked) exactly
once, every packet seq once, and B's viewer got the angles once each, equal to offline processing."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import struct
import subprocess
import sys
import time
import uuid
from pathlib import Path

import httpx
import numpy as np
import pytest
from tests.live.conftest import ViewerLog, free_port, get_state, post_phase, press, wait_phase
from tests.live.synth import continuous_session

from kneetrack.service.live.gateway import Gateway
from kneetrack.service.settings import Settings

from .conftest import REDIS_URL

REPO = Path(__file__).resolve().parents[2]
PG_URL = "postgresql+psycopg2://postgres@127.0.0.1:5432/test"
LEASE_S = 4.0  # long enough that a handover (no waiting) and a failover (the lease runs out) differ

pytestmark = pytest.mark.slow


def _postgres_reason() -> str | None:
    try:
        import psycopg2
    except ImportError:
        return "psycopg2 is not installed"
    try:
        psycopg2.connect(host="127.0.0.1", port=5432, user="postgres", dbname="test", connect_timeout=2).close()
    except Exception as exc:
        return f"PostgreSQL at 127.0.0.1:5432 (database 'test', user postgres) is not reachable: {exc}".strip()
    return None


@pytest.fixture
def pg_schema():
    reason = _postgres_reason()
    if reason:
        pytest.skip(reason)
    import psycopg2

    name = f"kt_cluster_{uuid.uuid4().hex[:10]}"
    conn = psycopg2.connect(host="127.0.0.1", port=5432, user="postgres", dbname="test")
    conn.autocommit = True
    conn.cursor().execute(f'CREATE SCHEMA "{name}"')
    yield name
    conn.cursor().execute(f'DROP SCHEMA "{name}" CASCADE')
    conn.close()


class Proc:
    """One ``kneetrack serve --port P`` in a subprocess, its output in a log file."""

    def __init__(self, name: str, env: dict, tmp: Path):
        self.name, self.port = name, free_port()
        self.log = tmp / f"server-{name}.log"
        self.proc = subprocess.Popen([sys.executable, "-m", "kneetrack.cli", "serve", "--port", str(self.port)],
                                     env=env, cwd=tmp, stdout=open(self.log, "wb"), stderr=subprocess.STDOUT)

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def ws(self, path: str) -> str:
        return f"ws://127.0.0.1:{self.port}{path}"

    def wait_healthy(self, timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"server {self.name} exited: {self.log.read_text()[-3000:]}")
            try:
                if httpx.get(f"{self.http}/health", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise AssertionError(f"server {self.name} did not start: {self.log.read_text()[-3000:]}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


def _coach_token(settings: Settings) -> str:
    """Migrate the shared database (before either server starts: no race) and log a coach in."""
    from kneetrack.service.auth import accounts, tokens
    from kneetrack.service.db import make_engine, make_sessionmaker, run_migrations, session_scope
    from kneetrack.vocab import TokenKind, UserRole

    engine = make_engine(settings)
    try:
        run_migrations(engine)
        with session_scope(make_sessionmaker(engine)) as db:
            user = accounts.create_user(db, accounts.club_named(db, "Cluster club"), "cluster-coach",
                                        "cluster coach pw", UserRole.COACH)
            return tokens.issue(db, settings, TokenKind.SESSION, user=user)[0]
    finally:
        engine.dispose()


@pytest.fixture
def two_servers(tmp_path, namespace, pg_schema):
    data = tmp_path / "data"
    token = _coach_token(Settings(data_dir=data, database_url=PG_URL, database_schema=pg_schema))
    env = {**os.environ, "PYTHONPATH": str(REPO / "backend"), "KNEETRACK_DATA_DIR": str(data),
           "KNEETRACK_DATABASE_URL": PG_URL, "KNEETRACK_DATABASE_SCHEMA": pg_schema,
           "KNEETRACK_BROKER_URL": REDIS_URL, "KNEETRACK_BROKER_NAMESPACE": namespace,
           "KNEETRACK_LIVE_LEASE_S": str(LEASE_S), "KNEETRACK_FRONTEND_DIR": str(tmp_path / "no-frontend"),
           "KNEETRACK_LOG_LEVEL": "warning"}
    servers = [Proc("a", env, tmp_path), Proc("b", env, tmp_path)]
    try:
        for s in servers:
            s.wait_healthy()
        yield servers[0], servers[1], token
    finally:
        for s in servers:
            s.stop()


def _stored_seqs(path: Path) -> list[int]:
    """The packet seqs of a raw live stream file, read by its documented format (docs/live.md,
    service/live/store.py): a 20-byte header ``KTR1, uint64 seq, uint32 n, uint32 crc`` + n x 13 float64."""
    data, pos, seqs = path.read_bytes(), 0, []
    while pos < len(data):
        magic, seq, n, _crc = struct.unpack_from("<4sQII", data, pos)
        assert magic == b"KTR1"
        seqs.append(seq)
        pos += 20 + n * 13 * 8
    assert pos == len(data)
    return seqs


def _failover_s(viewer: ViewerLog, wall_kill: float) -> float:
    """Seconds from the kill to B's first angle at ``viewer``: the angles received after the kill are
    A's last ones still in flight (milliseconds), then silence until B holds the session (the lease runs
    out), then B's; B's first is the one after the longest silence."""
    recv = [t for m, t in zip(viewer.messages, viewer.recv_times) if t > wall_kill and m["type"] == "angle"]
    assert recv, "no angle after the kill"
    gaps = np.diff([wall_kill, *recv])
    return float(recv[int(np.argmax(gaps))] - wall_kill)


def _extra_latency_ms(owner: ViewerLog, other: ViewerLog, until: float) -> np.ndarray:
    """For each angle message both viewers got before ``until`` (wall time): how much later the viewer on
    the non-owner got it than the viewer on the owner (the hop through Redis pub/sub), in ms."""
    at_owner = {(m["t"][0], m["t"][-1]): t for m, t in zip(owner.messages, owner.recv_times)
                if m["type"] == "angle" and t < until}
    return np.array([1000.0 * (t - at_owner[k]) for m, t in zip(other.messages, other.recv_times)
                     if m["type"] == "angle" and (k := (m["t"][0], m["t"][-1])) in at_owner])


async def _angle_at(viewer: ViewerLog, t_s: float, cli: asyncio.subprocess.Process, timeout_s: float = 60.0) -> None:
    """Wait until ``viewer`` got the angle of ``t_s`` (saying why not: the gateway or the viewer gone)."""
    deadline = time.monotonic() + timeout_s
    while not any(m["type"] == "angle" and m["t"][-1] >= t_s for m in viewer.messages):
        assert cli.returncode is None, f"kneetrack stream exited ({cli.returncode}) before t = {t_s:.2f} s"
        task = viewer._task
        assert not task.done(), f"the viewer's socket closed: {task.exception() if not task.cancelled() else 'cancelled'}"
        assert time.monotonic() < deadline, f"no angle of t >= {t_s:.2f} s; the last messages: {viewer.messages[-4:]}"
        await asyncio.sleep(0.02)


async def _stream_cli(rec, path: Path, urls: list[str], token: str, rate: float,
                      log: Path) -> asyncio.subprocess.Process:
    """``kneetrack stream FILE --url A --url B`` as an operator runs it (its summary JSON on stdout, its
    messages in ``log``)."""
    from kneetrack.io.native_csv import write_native_csv

    write_native_csv(rec, path)
    args = [str(path), *[a for u in urls for a in ("--url", u)], f"--token={token}", "--rate", str(rate), "--retries", "40"]
    return await asyncio.create_subprocess_exec(sys.executable, "-m", "kneetrack.cli", "stream", *args,
                                                env={**os.environ, "PYTHONPATH": str(REPO / "backend")},
                                                stdout=asyncio.subprocess.PIPE, stderr=open(log, "wb"))


def test_a_killed_owner_fails_over_to_the_other_process(two_servers, tmp_path):
    from kneetrack.calibration import Calibration
    from kneetrack.io.native_csv import read_native_csv
    from kneetrack.pipeline import process

    a, b, token = two_servers
    h = {"Authorization": f"Bearer {token}"}
    athlete = httpx.post(f"{a.http}/api/athletes", json={"name": "Cluster Athlete", "side": "right"}, headers=h)
    sid = httpx.post(f"{a.http}/api/sessions", json={"athlete_id": athlete.json()["id"], "date": "2026-03-01",
                                                       "side": "right"}, headers=h).json()["id"]
    gw_token = httpx.post(f"{b.http}/api/sessions/{sid}/gateway-tokens", json={}, headers=h).json()["token"]
    rec, seg = continuous_session(rate_hz=200.0, motion_s=24.0)
    parts = [rec.slice_time(0.0, 10.5), rec.slice_time(10.5, 31.5), rec.slice_time(31.5, 34.5),
             rec.slice_time(34.5, 35.0), rec.slice_time(35.0, 1e9)]
    urls = [a.ws(f"/ws/sessions/{sid}/ingest"), b.ws(f"/ws/sessions/{sid}/ingest")]  # A first, B if A fails
    t_live, t_end = float(parts[2].t_s[0]), float(parts[-1].t_s[-1])
    t_kill_at = float(parts[4].t_s[0]) + (t_end - float(parts[4].t_s[0])) / 3  # a third into the last stretch

    async def first_ack_s(gateway: Gateway) -> float:
        """Run ``gateway`` in a task -> seconds from its start to the first ack (the handover)."""
        t0 = time.monotonic()
        task = asyncio.create_task(gateway.run())
        while gateway.report.last_acked_seq is None and not task.done():
            await asyncio.sleep(0.005)
        took_s = time.monotonic() - t0
        reports.append(await task)
        return took_s

    reports = []

    async def main():
        assert (await get_state(a.http, sid, h))["phase"] == "idle"  # A holds the session from here on
        async with ViewerLog(b.ws(f"/ws/sessions/{sid}/live?token={token}")) as viewer, \
                ViewerLog(a.ws(f"/ws/sessions/{sid}/live?token={token}")) as viewer_a:
            assert viewer.messages[0]["type"] == "phase"  # B's opening snapshot came from A
            # every phase is pressed through B
            reports.append(await Gateway(parts[0], urls, rate=0, token=gw_token,
                                         once_connected=press(b.http, sid, "still", h)).run())
            await wait_phase(b.http, sid, "still_done", headers=h)
            reports.append(await Gateway(parts[1], urls, rate=0, token=gw_token,
                                         once_connected=press(b.http, sid, "aa", h)).run())
            await wait_phase(b.http, sid, "review", headers=h)
            assert (await post_phase(b.http, sid, "live", h)).status_code == 409  # A's conflict, through B
            assert (await post_phase(b.http, sid, "accept", h)).status_code == 200
            assert (await post_phase(b.http, sid, "live", h)).status_code == 200
            # the gateway moves to B while A is alive (a load balancer's choice): A hands the session over
            handover_s = await first_ack_s(Gateway(parts[2], urls[::-1], rate=0, token=gw_token))
            handback_s = await first_ack_s(Gateway(parts[3], urls, rate=0, token=gw_token))  # and back to A
            cli = await _stream_cli(parts[4], tmp_path / "last-stretch.csv", urls, gw_token, rate=2.0,
                                    log=tmp_path / "stream-cli.log")
            try:
                await _angle_at(viewer, t_kill_at, cli)
                wall_kill = time.time()
                a.proc.send_signal(signal.SIGKILL)  # mid-stream: A owns the session and its gateway
                extra_ms = _extra_latency_ms(viewer_a, viewer, until=wall_kill)
                t_seen = max(m["t"][-1] for m in viewer_a.of("angle"))  # the last angle A's viewer saw
                async with ViewerLog(b.ws(f"/ws/sessions/{sid}/live?token={token}")) as reconnected:  # A's viewer
                    assert reconnected.messages[0]["type"] == "phase" and reconnected.messages[0]["phase"] == "live"
                    await reconnected.wait_for(lambda m: m["type"] == "angle" and m["t"][0] > t_seen)
                out, _ = await asyncio.wait_for(cli.communicate(), 120)
            finally:
                if cli.returncode is None:
                    cli.kill()
            assert cli.returncode == 0, "kneetrack stream failed"
            await viewer.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - t_end) < 1e-6)
            stopped = await post_phase(b.http, sid, "stop", h)
        return (handover_s, handback_s, _failover_s(viewer, wall_kill), extra_ms), json.loads(out.splitlines()[-1]), \
            stopped.json(), viewer

    try:
        (handover_s, handback_s, failover_s, extra_ms), summary, stopped, viewer = asyncio.run(main())
    except AssertionError as exc:  # what the servers and the gateway said, to tell why
        logs = {name: (tmp_path / name).read_text(errors="replace")[-4000:] if (tmp_path / name).exists() else ""
                for name in ("server-a.log", "server-b.log", "stream-cli.log")}
        raise AssertionError(f"{exc}\n" + "\n".join(f"--- {k}:\n{v}" for k, v in logs.items())) from exc
    print(f"handover A->B {handover_s:.3f} s, B->A {handback_s:.3f} s (connect to first ack); failover: first angle "
          f"on B {failover_s:.2f} s after A was killed (lease {LEASE_S:g} s); a viewer on the non-owner gets an "
          f"angle {np.median(extra_ms):.1f} ms (median; p90 {np.percentile(extra_ms, 90):.1f} ms, n={len(extra_ms)}) "
          "later than one on the owner")
    assert handover_s < LEASE_S / 2 and handback_s < LEASE_S / 2  # a live owner lets go at once: no lease to wait out
    assert a.proc.wait(5) == -signal.SIGKILL
    assert 0.0 < failover_s < LEASE_S + 3.0  # the lease runs out, then B resumes
    assert len(extra_ms) >= 20
    # the gateway: reconnected (to B), every packet acked once in the end
    assert summary["reconnects"] >= 1 and summary["gaps"] == 0
    assert summary["last_acked_seq"] == summary["first_seq"] + summary["packets"] - 1
    # the stored recording (through B): every sample sent, each once, in order
    assert stopped["phase"] == "stopped" and stopped["recording_id"] is not None
    csv = httpx.get(f"{b.http}/api/recordings/{stopped['recording_id']}/files/0", headers=h)
    assert csv.status_code == 200
    (tmp_path / "stored.csv").write_bytes(csv.content)
    stored = read_native_csv(tmp_path / "stored.csv")
    sent = [*parts[:4], read_native_csv(tmp_path / "last-stretch.csv")]  # (the CLI sent the file's values)
    sent_t = np.concatenate([p.t_s for p in sent])
    assert len(stored.t_s) == len(sent_t)  # every acked sample once: none lost, none stored twice
    np.testing.assert_allclose(stored.t_s, sent_t, atol=1e-6)
    np.testing.assert_allclose(stored.shank_gyr_rad_s, np.concatenate([p.shank_gyr_rad_s for p in sent]), atol=1e-9)
    # ... and packet by packet: the archived raw stream holds each seq once, none missing
    live_dir = tmp_path / "data" / "live" / f"session-{sid}"
    seqs = _stored_seqs(live_dir / "stream-000.bin")
    n_packets = sum(r.n_packets for r in reports) + summary["packets"]
    assert seqs == list(range(seqs[0], seqs[0] + n_packets))
    # the estimator was rebuilt on each move: B's viewer got every live angle at most once, in order, none
    # missing but the few A had computed and not yet sent when it died; equal to offline processing
    t_v, deg_v = viewer.angles()
    assert np.all(np.diff(t_v) > 0) and t_v[0] == pytest.approx(t_live) and t_v[-1] == pytest.approx(t_end)
    dt = 1.0 / rec.sampling_rate_hz
    missing = np.diff(t_v) / dt - 1.0
    assert np.sum(missing[missing > 0.5]) <= 0.25 / dt, "more than 0.25 s of angles never reached the viewer"
    state = json.loads((live_dir / "state.json").read_text())
    offline = process(stored, calibration=Calibration.from_dict(state["calibration"]), params={"refine_axes": False})
    at = np.searchsorted(np.round(stored.t_s, 6), np.round(t_v, 6))
    np.testing.assert_allclose(np.round(stored.t_s[at], 6), np.round(t_v, 6), atol=1e-9)
    assert np.max(np.abs(offline.knee_flexion_deg[at] - deg_v)) < 0.1
    truth = seg["truth_deg"][at]  # (rec's samples are those stored, in order)
    assert np.sqrt(np.mean((deg_v - truth) ** 2)) < 2.0
