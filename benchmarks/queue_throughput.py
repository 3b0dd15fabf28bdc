"""Processing throughput on the task queue: N simulated recordings of D minutes at 1 kHz uploaded to
a real ``kneetrack serve`` (PostgreSQL + Redis), processed by W ``kneetrack worker`` processes.
Checks that none is lost (every recording ``done``, every result readable through the API with all
its samples) and reports jobs/min and the web process's ``/health`` latency (p50, p99, sampled every
50 ms from the first upload to the last result; also split into "while uploading" and "after the
uploads", when only the workers are busy).

    python benchmarks/queue_throughput.py                     # 6 recordings of 1 min, 2 workers (~30 s)
    python benchmarks/queue_throughput.py --recordings 200 --minutes 10 --workers 2   # the issue's target

Flags:
  --recordings N   recordings uploaded, each as the trial of a session of its own (default 6)
  --minutes D      length of each recording, sampled at 1 kHz (default 1; one 10-min file is ~150 MB
                   of CSV, so the issue's target writes ~30 GB under --work-dir, removed afterwards)
  --workers W      ``kneetrack worker`` processes started (default 2)
  --threads T      ``--threads`` of each worker, jobs run at once in it (default 1)
  --timeout-s S    give up waiting for the results after S seconds (default 21600); what is not
                   finished by then counts as lost
  --work-dir DIR   where the temporary data folder goes (default: the system's temp dir)

Exit status 0 when no recording is lost, 1 otherwise. Progress is polled in PostgreSQL, not through
the web process, so only the uploads, ``/health`` and the final read-back load it. Run it on a quiet
machine (``nice`` it when other work shares the cores; then the figures are no capacity claim).

Needs PostgreSQL at 127.0.0.1:5432 (trust auth, database ``test``; a private schema, dropped after)
and Redis at 127.0.0.1:6379 (a private key namespace, deleted after). One simulated recording (a
running trial) is written once and uploaded N times.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np

PG_URL = "postgresql+psycopg2://postgres@127.0.0.1:5432/test"
REDIS_URL = "redis://127.0.0.1:6379/0"
HEALTH_EVERY_S = 0.05


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_recording(path: Path, minutes: float) -> int:
    from kneetrack.io.native_csv import write_native_csv
    from kneetrack.simulate import simulate_trial

    trial = simulate_trial("running", minutes * 60.0, sampling_rate_hz=1000.0, seed=3)
    write_native_csv(trial.recording, path)
    return len(trial.recording)


def coach_token(env: dict[str, str]) -> str:
    """The database migrated and a coach made (before the server starts); their log-in token."""
    from kneetrack.service.auth import accounts, tokens
    from kneetrack.service.db import make_engine, make_sessionmaker, run_migrations, session_scope
    from kneetrack.service.settings import Settings
    from kneetrack.vocab import TokenKind

    settings = Settings(data_dir=env["KNEETRACK_DATA_DIR"], database_url=PG_URL,
                        database_schema=env["KNEETRACK_DATABASE_SCHEMA"])
    engine = make_engine(settings)
    try:
        run_migrations(engine)
        with session_scope(make_sessionmaker(engine)) as db:
            user = accounts.create_user(db, accounts.club_named(db, "Bench"), "bench", "bench password 1", "coach")
            return tokens.issue(db, settings, TokenKind.SESSION, user=user)[0]
    finally:
        engine.dispose()


def start(args: list[str], env: dict[str, str], ready: str, log: Path) -> subprocess.Popen:
    """A kneetrack command, its output to ``log``; returns once a line starting with ``ready`` is printed."""
    fh = open(log, "w")
    proc = subprocess.Popen([sys.executable, "-m", "kneetrack.cli", *args], env=env, stdout=fh,
                            stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"`kneetrack {args[0]}` exited: {log.read_text()[-2000:]}")
        if any(line.startswith(ready) for line in log.read_text().splitlines()):
            return proc
        time.sleep(0.2)
    proc.kill()
    raise RuntimeError(f"`kneetrack {args[0]}` did not start: {log.read_text()[-2000:]}")


def job_rows(conn, schema: str, ids) -> list[tuple[int, str]]:
    """(id, status) of the recordings ``ids``, read in PostgreSQL (not through the web process)."""
    with conn.cursor() as cur:
        cur.execute(f'SELECT id, status FROM "{schema}".recordings WHERE id = ANY(%s)', (list(ids),))
        return cur.fetchall()


def attempts(conn, schema: str, ids) -> int:
    """The claims made of the recordings ``ids`` (one each when no job ran twice)."""
    with conn.cursor() as cur:
        cur.execute(f'SELECT COALESCE(SUM(job_attempts), 0) FROM "{schema}".recordings WHERE id = ANY(%s)',
                    (list(ids),))
        return int(cur.fetchone()[0])


class HealthSampler(threading.Thread):
    """GET /health every HEALTH_EVERY_S until stopped; latencies in ms (a failed request counts as None)."""

    def __init__(self, base: str):
        super().__init__(daemon=True)
        self.base, self.latencies_ms, self.at_s, self.errors = base, [], [], 0
        self.stop_event = threading.Event()

    def run(self) -> None:
        import httpx

        with httpx.Client(timeout=10) as client:
            while not self.stop_event.is_set():
                t0 = time.perf_counter()
                try:
                    ok = client.get(self.base + "/health").status_code == 200
                except httpx.HTTPError:
                    ok = False
                if ok:
                    self.latencies_ms.append((time.perf_counter() - t0) * 1000.0)
                    self.at_s.append(t0)
                else:
                    self.errors += 1
                self.stop_event.wait(HEALTH_EVERY_S)


def run(args: argparse.Namespace) -> int:
    import httpx
    import psycopg2
    import redis

    schema, namespace = f"kt_bench_{uuid.uuid4().hex[:8]}", f"kt-bench-{uuid.uuid4().hex[:8]}"
    conn = psycopg2.connect(host="127.0.0.1", port=5432, user="postgres", dbname="test")
    conn.autocommit = True
    conn.cursor().execute(f'CREATE SCHEMA "{schema}"')
    procs: list[subprocess.Popen] = []
    with tempfile.TemporaryDirectory(prefix="kt-queue-bench-", dir=args.work_dir) as tmp:
        tmp_path = Path(tmp)
        try:
            env = {**os.environ, "PYTHONUNBUFFERED": "1", "KNEETRACK_DATA_DIR": str(tmp_path / "data"),
                   "KNEETRACK_DATABASE_URL": PG_URL, "KNEETRACK_DATABASE_SCHEMA": schema,
                   "KNEETRACK_BROKER_URL": REDIS_URL, "KNEETRACK_BROKER_NAMESPACE": namespace,
                   "KNEETRACK_ALLOWED_HOSTS": "127.0.0.1"}
            t0 = time.perf_counter()
            n_samples = write_recording(tmp_path / "running.csv", args.minutes)
            size_mb = (tmp_path / "running.csv").stat().st_size / 1e6
            print(f"simulated {args.minutes:g} min at 1 kHz ({n_samples} samples, {size_mb:.0f} MB) in "
                  f"{time.perf_counter() - t0:.1f} s")
            auth = {"Authorization": f"Bearer {coach_token(env)}"}
            port = free_port()
            base = f"http://127.0.0.1:{port}"
            procs.append(start(["serve", "--port", str(port)], env, "kneetrack: open", tmp_path / "serve.log"))
            for i in range(args.workers):
                procs.append(start(["worker", "--threads", str(args.threads)], env, "kneetrack worker:",
                                   tmp_path / f"worker{i}.log"))
            while httpx.get(base + "/health").status_code != 200:
                time.sleep(0.2)
            sampler = HealthSampler(base)
            with httpx.Client(base_url=base, headers=auth, timeout=600) as client:
                athlete = client.post("/api/athletes", json={"name": "Bench"}).json()
                sids = [client.post("/api/sessions", json={"athlete_id": athlete["id"], "date": "2026-12-22"}
                                    ).json()["id"] for _ in range(args.recordings)]
                sampler.start()
                t_start = time.perf_counter()
                ids = []
                for sid in sids:
                    with open(tmp_path / "running.csv", "rb") as fh:
                        r = client.post(f"/api/sessions/{sid}/recordings", files={"file": ("running.csv", fh)},
                                        data={"role": "trial", "motion": "running"})
                    r.raise_for_status()
                    ids.append(r.json()["id"])
                t_uploads_end = time.perf_counter()
                t_uploaded = t_uploads_end - t_start
                pending = set(ids)
                statuses: dict[int, str] = {}
                deadline = time.monotonic() + args.timeout_s
                while pending and time.monotonic() < deadline:
                    for rid, status in job_rows(conn, schema, pending):
                        if status in ("done", "failed"):
                            statuses[rid] = status
                            pending.discard(rid)
                    if pending:
                        time.sleep(0.5)
                t_all = time.perf_counter() - t_start
                sampler.stop_event.set()
                sampler.join()
                readable = sum(client.get(f"/api/recordings/{rid}/knee-angle", params={"max_points": 2}
                                          ).json().get("n_total") == n_samples
                               for rid, s in statuses.items() if s == "done")
                tries = attempts(conn, schema, ids)
            done = sum(s == "done" for s in statuses.values())
            lat, at = np.array(sampler.latencies_ms), np.array(sampler.at_s)
            print(f"{args.recordings} recordings of {args.minutes:g} min, {args.workers} worker(s) x "
                  f"{args.threads} thread(s): uploaded in {t_uploaded:.1f} s, all finished after {t_all:.1f} s")
            lost = args.recordings - readable
            print(f"  lost {lost}: done {done}, failed {sum(s == 'failed' for s in statuses.values())}, "
                  f"unfinished {len(pending)}, results readable with all {n_samples} samples: {readable}; "
                  f"{tries} claims for {len(ids)} jobs")
            print(f"  throughput {60.0 * len(statuses) / t_all:.1f} jobs/min (first upload to last result)")
            if len(lat):
                print(f"  /health during the run: {len(lat)} samples, p50 {np.percentile(lat, 50):.1f} ms, "
                      f"p99 {np.percentile(lat, 99):.1f} ms, max {lat.max():.1f} ms, errors {sampler.errors}")
                for label, part in (("while uploading", lat[at < t_uploads_end]),
                                    ("after the uploads (workers busy)", lat[at >= t_uploads_end])):
                    if len(part):
                        print(f"    {label}: {len(part)} samples, p50 {np.percentile(part, 50):.1f} ms, "
                              f"p99 {np.percentile(part, 99):.1f} ms")
            ok = lost == 0
            print("  no recording lost" if ok else "  RECORDINGS LOST OR FAILED")
            return 0 if ok else 1
        finally:
            for proc in procs:
                proc.send_signal(signal.SIGTERM)
            for proc in procs:
                try:
                    proc.wait(30)
                except subprocess.TimeoutExpired:
                    proc.kill()
            conn.cursor().execute(f'DROP SCHEMA "{schema}" CASCADE')
            conn.close()
            client = redis.Redis.from_url(REDIS_URL)
            keys = list(client.scan_iter(match=f"{namespace}:*"))
            if keys:
                client.delete(*keys)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--recordings", type=int, default=6, help="recordings uploaded (default %(default)s)")
    p.add_argument("--minutes", type=float, default=1.0, help="length of each, at 1 kHz (default %(default)s)")
    p.add_argument("--workers", type=int, default=2, help="`kneetrack worker` processes (default %(default)s)")
    p.add_argument("--threads", type=int, default=1, help="threads of each worker (default %(default)s)")
    p.add_argument("--timeout-s", type=float, default=21600.0,
                   help="give up waiting for the results after (default %(default)s s)")
    p.add_argument("--work-dir", default=None, help="where the temporary data folder goes (default: system temp)")
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
