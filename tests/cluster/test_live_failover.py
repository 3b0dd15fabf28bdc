"""Issue 24's judging scenario for live sessions: two real ``kneetrack serve`` processes on one
PostgreSQL schema, one Redis namespace and one data folder. A gateway streams to A while a viewer
listens on B and the phases are pressed through B; A is killed with SIGKILL mid-stream; the gateway
reconnects to B, which resumes from the stored stream; ``stop`` through B stores a recording that
holds every sample the gateway sent (all acked) exactly once, and the viewer on B kept getting angles."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import httpx
import numpy as np
import pytest
from tests.live.conftest import ViewerLog, free_port, get_state, post_phase, wait_phase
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


def test_a_killed_owner_fails_over_to_the_other_process(two_servers):
    a, b, token = two_servers
    h = {"Authorization": f"Bearer {token}"}
    athlete = httpx.post(f"{a.http}/api/athletes", json={"name": "Cluster Athlete", "side": "right"}, headers=h)
    sid = httpx.post(f"{a.http}/api/sessions", json={"athlete_id": athlete.json()["id"], "date": "2026-03-01",
                                                       "side": "right"}, headers=h).json()["id"]
    gw_token = httpx.post(f"{b.http}/api/sessions/{sid}/gateway-tokens", json={}, headers=h).json()["token"]
    rec, _ = continuous_session(rate_hz=200.0, motion_s=24.0)
    parts = [rec.slice_time(0.0, 10.5), rec.slice_time(10.5, 31.5), rec.slice_time(31.5, 34.5),
             rec.slice_time(34.5, 35.0), rec.slice_time(35.0, 1e9)]
    urls = [a.ws(f"/ws/sessions/{sid}/ingest"), b.ws(f"/ws/sessions/{sid}/ingest")]  # A first, B if A fails

    async def first_ack_s(gateway: Gateway) -> float:
        """Run ``gateway`` in a task -> seconds from its start to the first ack (the handover)."""
        t0 = time.monotonic()
        task = asyncio.create_task(gateway.run())
        while gateway.report.last_acked_seq is None and not task.done():
            await asyncio.sleep(0.005)
        took_s = time.monotonic() - t0
        await task
        return took_s

    async def main():
        assert (await get_state(a.http, sid, h))["phase"] == "idle"  # A holds the session from here on
        async with ViewerLog(b.ws(f"/ws/sessions/{sid}/live?token={token}")) as viewer:
            assert viewer.messages[0]["type"] == "phase"  # B's opening snapshot came from A
            await post_phase(b.http, sid, "still", h)
            await Gateway(parts[0], urls, rate=0, token=gw_token).run()
            await wait_phase(b.http, sid, "still_done", headers=h)
            await post_phase(b.http, sid, "aa", h)
            await Gateway(parts[1], urls, rate=0, token=gw_token).run()
            await wait_phase(b.http, sid, "review", headers=h)
            assert (await post_phase(b.http, sid, "live", h)).status_code == 409  # A's conflict, through B
            assert (await post_phase(b.http, sid, "accept", h)).status_code == 200
            assert (await post_phase(b.http, sid, "live", h)).status_code == 200
            # the gateway moves to B while A is alive (a load balancer's choice): A hands the session over
            handover_s = await first_ack_s(Gateway(parts[2], urls[::-1], rate=0, token=gw_token))
            handback_s = await first_ack_s(Gateway(parts[3], urls, rate=0, token=gw_token))  # and back to A
            gateway = Gateway(parts[4], urls, rate=3.0, token=gw_token, retries=40)
            streaming = asyncio.create_task(gateway.run())
            while gateway.report.first_seq is None or (gateway.report.last_acked_seq or 0) < (
                    gateway.report.first_seq + gateway.report.n_packets // 3):
                await asyncio.sleep(0.02)
            acked_at_kill = gateway.report.last_acked_seq
            await viewer.wait_for(lambda m: m["type"] == "angle")  # A's angles reach B's viewer
            a.proc.send_signal(signal.SIGKILL)
            t_kill = time.monotonic()
            wall_kill = time.time()
            while (gateway.report.last_acked_seq or 0) <= acked_at_kill:
                await asyncio.sleep(0.01)
            failover_s = time.monotonic() - t_kill
            report = await asyncio.wait_for(streaming, 120)
            t_end = float(parts[-1].t_s[-1])
            await viewer.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - t_end) < 1e-6)
            stopped = await post_phase(b.http, sid, "stop", h)
            after = [m for m, t in zip(viewer.messages, viewer.recv_times) if t > wall_kill and m["type"] == "angle"]
            return report, (handover_s, handback_s, failover_s), stopped.json(), after

    report, (handover_s, handback_s, failover_s), stopped, angles_after = asyncio.run(main())
    print(f"handover A->B {handover_s:.3f} s, B->A {handback_s:.3f} s (connect to first ack); failover: first ack "
          f"from B {failover_s:.2f} s after A was killed (lease {LEASE_S:g} s)")
    assert handover_s < LEASE_S / 2 and handback_s < LEASE_S / 2  # a live owner lets go at once: no lease to wait out
    assert a.proc.wait(5) == -signal.SIGKILL
    assert report.reconnects >= 1
    assert report.last_acked_seq == report.first_seq + report.n_packets - 1  # every packet acked in the end
    assert failover_s < LEASE_S + 3.0
    assert angles_after and angles_after[-1]["t"][-1] == pytest.approx(float(parts[-1].t_s[-1]))
    assert stopped["phase"] == "stopped" and stopped["recording_id"] is not None
    csv = httpx.get(f"{b.http}/api/recordings/{stopped['recording_id']}/files/0", headers=h)
    assert csv.status_code == 200
    path = Path(b.log.parent) / "stored.csv"
    path.write_bytes(csv.content)
    from kneetrack.io.native_csv import read_native_csv

    stored = read_native_csv(path)
    sent_t = np.concatenate([p.t_s for p in parts])
    assert len(stored.t_s) == len(sent_t)  # every acked sample once: none lost, none stored twice
    np.testing.assert_allclose(stored.t_s, sent_t, atol=1e-6)
    sent_gyr = np.concatenate([p.shank_gyr_rad_s for p in parts])
    np.testing.assert_allclose(stored.shank_gyr_rad_s, sent_gyr, atol=1e-9)
