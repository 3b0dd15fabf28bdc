"""`kneetrack serve --workers N` and `--forwarded-allow-ips` (docs/deployment.md): several server
processes on one port only with a broker; the laptop default stays one process; X-Forwarded-* is
believed only from the listed proxies."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import httpx
import pytest

from kneetrack.cli import build_parser, main
from kneetrack.cli import serve as serve_cli
from kneetrack.errors import KneetrackError
from kneetrack.service.settings import Settings

from .conftest import PG_URL, _postgres_reason
from .test_restart import _free_port

REDIS_URL = "redis://127.0.0.1:6379/0"


@pytest.fixture
def no_deployment_env(monkeypatch):
    """The laptop's environment: none of the club-deployment settings set."""
    for name in ("KNEETRACK_BROKER_URL", "KNEETRACK_SERVE_WORKERS", "KNEETRACK_FORWARDED_ALLOW_IPS",
                 "KNEETRACK_DATABASE_URL"):
        monkeypatch.delenv(name, raising=False)


@pytest.fixture
def recorded_run(monkeypatch):
    """Replaces uvicorn's start by a record of what `kneetrack serve` would have started."""
    calls: list[dict] = []

    def fake_run(app, settings, host, port, **extra):
        calls.append({"app": app, "settings": settings, "port": port, **extra})
        return 0

    monkeypatch.setattr(serve_cli, "_run", fake_run)
    return calls


@pytest.mark.parametrize("how", [["--workers", "2"], "env"])
def test_several_processes_without_a_broker_are_refused_with_what_to_set(
        how, tmp_path, capsys, monkeypatch, no_deployment_env, recorded_run):
    args = ["serve", "--data-dir", str(tmp_path / "data")]
    if how == "env":
        monkeypatch.setenv("KNEETRACK_SERVE_WORKERS", "3")
    else:
        args += how
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "need a broker" in err and "KNEETRACK_BROKER_URL=redis://" in err and "--workers 1" in err
    assert "Traceback" not in err
    assert recorded_run == []  # nothing started
    assert not (tmp_path / "data").exists()  # refused before touching the data folder


def test_the_laptop_default_is_one_process_on_sqlite(tmp_path, no_deployment_env, recorded_run):
    assert main(["serve", "--data-dir", str(tmp_path / "data"), "--port", "8123"]) == 0
    (call,) = recorded_run
    assert "workers" not in call and "factory" not in call  # the app object itself, in this process
    assert not isinstance(call["app"], str)
    assert call["settings"].serve_workers == 1 and call["settings"].database_kind == "sqlite"
    assert call["settings"].broker_url == "" and call["settings"].forwarded_allow_ips == []
    assert call["port"] == 8123


def test_workers_with_a_broker_hand_the_command_line_settings_to_every_process(
        tmp_path, no_deployment_env, recorded_run, monkeypatch, capsys):
    monkeypatch.setattr(os, "environ", dict(os.environ))  # what the processes would inherit, kept to this test
    os.environ["KNEETRACK_RATE_LIMIT_STORAGE"] = "memory://"  # each process counting log-ins alone
    data = tmp_path / "data"
    assert main(["serve", "--workers", "2", "--broker-url", "redis://:secret@127.0.0.1:6379/0",
                 "--data-dir", str(data), "--forwarded-allow-ips", "10.0.0.5, 172.30.57.0/24",
                 "--max-upload-mb", "50"]) == 0
    (call,) = recorded_run
    assert call["app"] == "kneetrack.service.app:create_app" and call["factory"] is True and call["workers"] == 2
    # each process builds its settings from the environment: the same as the parent's
    child = Settings()
    parent = call["settings"]
    for name in ("data_dir", "database_url", "broker_url", "forwarded_allow_ips", "max_upload_mb", "serve_workers"):
        assert getattr(child, name) == getattr(parent, name), name
    assert child.forwarded_allow_ips == ["10.0.0.5", "172.30.57.0/24"] and child.max_upload_mb == 50
    assert child.run_migrations is False  # upgraded once, by the parent
    assert (data / "kneetrack.db").is_file()
    out = capsys.readouterr().out
    assert out.count("#/setup?token=") == 1  # the first-run link, printed once (not once per process)
    assert "secret" not in out and "2 server processes" in out
    assert "one SQLite file" in out and "KNEETRACK_RATE_LIMIT_STORAGE=redis://" in out  # what to know


def test_a_bad_proxy_address_names_the_option():
    args = build_parser("serve").parse_args(["serve", "--forwarded-allow-ips", "proxy.local"])
    with pytest.raises(KneetrackError) as info:
        serve_cli._settings(args)
    text = str(info.value)
    assert "--forwarded-allow-ips / KNEETRACK_FORWARDED_ALLOW_IPS" in text and "not a host name" in text


async def _seen(options: dict, peer: str) -> tuple[str, str]:
    """(client address, scheme) the app sees for a request from ``peer`` that claims, in its
    X-Forwarded-* headers, to come from 203.0.113.7 over https."""
    import uvicorn

    seen = {}

    async def app(scope, receive, send):
        seen["client"], seen["scheme"] = scope["client"][0], scope["scheme"]

    config = uvicorn.Config(app, **options)
    config.load()
    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": "GET", "scheme": "http",
             "path": "/", "raw_path": b"/", "query_string": b"", "root_path": "", "client": (peer, 40000),
             "server": ("127.0.0.1", 8000),
             "headers": [(b"host", b"club.example.org"), (b"x-forwarded-for", b"203.0.113.7"),
                         (b"x-forwarded-proto", b"https")]}
    await config.loaded_app(scope, None, None)
    return seen["client"], seen["scheme"]


@pytest.mark.parametrize("allowed, peer, believed", [
    ([], "127.0.0.1", False),  # the default: not even from loopback (uvicorn alone would believe it)
    (["10.0.0.5"], "10.0.0.5", True),
    (["10.0.0.5"], "10.0.0.6", False),
    (["172.30.57.0/24"], "172.30.57.19", True),
    (["172.30.57.0/24"], "172.30.58.1", False),
])
def test_forwarded_headers_are_believed_only_from_the_listed_proxies(allowed, peer, believed):
    import asyncio

    options = serve_cli.uvicorn_options(Settings(forwarded_allow_ips=allowed))
    client, scheme = asyncio.run(_seen(options, peer))
    assert (client, scheme) == (("203.0.113.7", "https") if believed else (peer, "http"))



@pytest.fixture
def pg_private_schema():
    reason = _postgres_reason()
    if reason:
        pytest.skip(reason)
    import psycopg2

    name = f"kt_serve_{uuid.uuid4().hex[:10]}"
    conn = psycopg2.connect(host="127.0.0.1", port=5432, user="postgres", dbname="test")
    conn.autocommit = True
    conn.cursor().execute(f'CREATE SCHEMA "{name}"')
    try:
        yield name
    finally:
        conn.cursor().execute(f'DROP SCHEMA "{name}" CASCADE')
        conn.close()


def _pid_alive(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    return status.exists() and "State:\tZ" not in status.read_text()


@pytest.mark.slow
@pytest.mark.postgres
def test_serve_two_workers_on_postgresql_and_redis_starts_answers_and_stops(tmp_path, pg_private_schema,
                                                                          redis_namespace):
    port = _free_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "KNEETRACK_DATABASE_URL": PG_URL,
           "KNEETRACK_DATABASE_SCHEMA": pg_private_schema, "KNEETRACK_BROKER_URL": REDIS_URL,
           "KNEETRACK_BROKER_NAMESPACE": redis_namespace, "KNEETRACK_LOG_LEVEL": "info"}
    log = tmp_path / "serve.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "kneetrack.cli", "serve", "--workers", "2", "--port", str(port),
                                 "--data-dir", str(tmp_path / "data")], env=env, cwd=tmp_path,
                                stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline, pids, answered, text = time.monotonic() + 90, set(), False, ""
        # (both processes' start-up complete: one answering /health does not mean the other is done)
        while time.monotonic() < deadline and not (answered and len(pids) == 2
                                                   and text.count("Application startup complete") == 2):
            assert proc.poll() is None, f"serve exited with {proc.returncode}: {log.read_text()[-2000:]}"
            try:
                body = httpx.get(f"http://127.0.0.1:{port}/health", timeout=2).json()
                answered = body["status"] == "ok" and body["database"] == "postgresql"
            except httpx.HTTPError:
                pass
            text = log.read_text()
            pids = {int(p) for p in re.findall(r"Started server process \[(\d+)\]", text)}
            time.sleep(0.2)
        text = log.read_text()
        assert answered and len(pids) == 2, text[-3000:]
        assert text.count("Application startup complete") == 2, text[-3000:]
        assert proc.pid not in pids and all(_pid_alive(p) for p in pids)
        for pid in pids:  # the two servers are this command's own processes
            assert f"PPid:\t{proc.pid}\n" in Path(f"/proc/{pid}/status").read_text()
        assert text.count("#/setup?token=") == 1  # the first-run link once, from the parent
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0, log.read_text()[-3000:]
        assert not any(_pid_alive(p) for p in pids)
        assert "Traceback" not in log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
