"""The processes of ``live_latency.py``: the servers (the real service under uvicorn), the
``kneetrack worker``s a broker needs, the coach's token they accept, and what is read back from
them (CPU seconds, samples in the stream files)."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path


@contextlib.contextmanager
def private_namespace(database_url: str, broker_url: str):
    """A PostgreSQL schema and a Redis key prefix of this run alone (so runs do not meet each other's
    users and sessions), handed to every process through KNEETRACK_DATABASE_SCHEMA and
    KNEETRACK_BROKER_NAMESPACE; both removed afterwards. SQLite (the temp dir) needs neither."""
    tag = uuid.uuid4().hex[:8]
    schema = f"kt_bench_{tag}" if database_url.startswith("postgresql") else ""
    saved = {k: os.environ.get(k) for k in ("KNEETRACK_DATABASE_SCHEMA", "KNEETRACK_BROKER_NAMESPACE")}
    if schema:
        import sqlalchemy as sa

        engine = sa.create_engine(database_url, isolation_level="AUTOCOMMIT")
        with engine.connect() as conn:
            conn.execute(sa.text(f'CREATE SCHEMA "{schema}"'))
        os.environ["KNEETRACK_DATABASE_SCHEMA"] = schema
    if broker_url:
        os.environ["KNEETRACK_BROKER_NAMESPACE"] = f"kt-bench-{tag}"
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        if schema:
            with engine.connect() as conn:
                conn.execute(sa.text(f'DROP SCHEMA "{schema}" CASCADE'))
            engine.dispose()
        if broker_url:
            import redis

            client = redis.Redis.from_url(broker_url)
            keys = list(client.scan_iter(match=f"kt-bench-{tag}:*"))
            if keys:
                client.delete(*keys)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _settings(data_dir: Path, database_url: str):
    from kneetrack.service.settings import Settings

    return Settings(data_dir=data_dir, database_url=database_url, workers=2)


def coach_token(data_dir: Path, database_url: str) -> str:
    """A coach's log-in token, made in the database before the servers start (migrations run here)."""
    from kneetrack.service.auth import accounts, tokens
    from kneetrack.service.db import make_engine, make_sessionmaker, run_migrations, session_scope
    from kneetrack.vocab import TokenKind, UserRole

    settings = _settings(data_dir, database_url)
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    engine = make_engine(settings)
    run_migrations(engine)
    try:
        with session_scope(make_sessionmaker(engine)) as db:
            user = accounts.create_user(db, accounts.club_named(db, "Benchmark club"), "bench-coach",
                                        "benchmark coach pw", UserRole.COACH)
            return tokens.issue(db, settings, TokenKind.SESSION, user=user)[0]
    finally:
        engine.dispose()


def start_server(data_dir: Path, port: int, ws_impl: str = "auto", *, index: int = 0, database_url: str = "",
                 broker_url: str = "") -> subprocess.Popen:
    script = data_dir.parent / f"server{index}.py"
    script.write_text(
        "import uvicorn\nfrom kneetrack.service.app import create_app\n"
        "from kneetrack.service.settings import Settings\n"
        # (guarded: the stride segmentation's helper process imports this main module again)
        "if __name__ == '__main__':\n"
        f"    uvicorn.run(create_app(Settings(data_dir={str(data_dir)!r}, database_url={database_url!r}, workers=2)), "
        f"host='127.0.0.1', port={port}, log_level='warning', ws={ws_impl!r})\n"
    )
    # e.g. "-m cProfile -o /tmp/prof.out" ({i}: the server's index, one file per process)
    prefix = os.environ.get("LIVE_BENCH_SERVER_PREFIX", "").replace("{i}", str(index)).split()
    env = dict(os.environ)
    if broker_url:
        env["KNEETRACK_BROKER_URL"] = broker_url
    proc = subprocess.Popen([sys.executable, *prefix, str(script)], env=env)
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
    """utime + stime of a process (all its threads) and of its live child processes (a server's stride
    segmentation helper), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    own = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return own + sum(cpu_seconds(child) for child in _children(pid))


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except (FileNotFoundError, ProcessLookupError):  # a thread or process gone meanwhile
            pass
    return out


def stored_samples(directory: Path) -> int:
    """Samples in a session's stream file (complete records only; read-only)."""
    import struct
    import zlib

    header = struct.Struct("<4sQII")  # kneetrack.service.live.store's record header
    try:
        data = (directory / "stream.bin").read_bytes()
    except FileNotFoundError:
        return 0
    pos = n_total = 0
    while pos + header.size <= len(data):
        magic, _, n, crc = header.unpack_from(data, pos)
        end = pos + header.size + n * 13 * 8
        if magic != b"KTR1" or end > len(data) or zlib.crc32(data[pos + header.size:end]) != crc:
            break
        n_total += n
        pos = end
    return n_total


def start_workers(data_dir: Path, n: int, database_url: str, broker_url: str, log_dir: Path) -> list[subprocess.Popen]:
    """n ``kneetrack worker`` processes on the servers' data folder, database and broker: with a
    broker the servers queue processing (here: the calibration recordings that ``accept`` stores)
    for workers instead of running it themselves."""
    env = {**os.environ, "KNEETRACK_DATA_DIR": str(data_dir), "KNEETRACK_BROKER_URL": broker_url}
    if database_url:
        env["KNEETRACK_DATABASE_URL"] = database_url
    procs = []
    for i in range(n):
        with open(log_dir / f"worker{i}.log", "wb") as log:
            procs.append(subprocess.Popen([sys.executable, "-m", "kneetrack", "worker"], env=env, stdout=log,
                                          stderr=subprocess.STDOUT))
    time.sleep(1.0)
    for i, proc in enumerate(procs):
        if proc.poll() is not None:
            tail = (log_dir / f"worker{i}.log").read_text(errors="replace")[-400:]
            print(f"kneetrack worker {i} exited at once (code {proc.returncode}); its log ends: {tail}",
                  file=sys.stderr)
    return procs
