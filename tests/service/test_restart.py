"""A restart loses nothing: recordings left queued/processing are resumed by the next server."""

from __future__ import annotations

import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from kneetrack.service import processing
from kneetrack.service.app import create_app

from .conftest import calibrated_session, data_dir_token, signed_in, upload, wait_for, wait_for_method

REPO = Path(__file__).resolve().parents[2]


AUTH: dict[str, str] = {}  # the log-in of the server under test (data_dir_token)


def _get(*args, headers=None, **kw):
    return httpx.get(*args, headers={**AUTH, **(headers or {})}, **kw)


def _post(*args, headers=None, **kw):
    return httpx.post(*args, headers={**AUTH, **(headers or {})}, **kw)


def _stuck_job(started: threading.Event):
    """A processing job that reports progress until the server stops it."""
    def stuck_job(job, progress):
        while True:
            progress(0.3)
            started.set()
            time.sleep(0.02)
    return stuck_job


def test_stopping_mid_processing_then_restarting_finishes_the_job(settings_factory, sample_files, monkeypatch):
    settings = settings_factory()
    started = threading.Event()
    real_run_job = processing.run_job
    stuck_job = _stuck_job(started)

    with TestClient(create_app(settings)) as c:
        signed_in(c)
        sid = calibrated_session(c, sample_files)
        monkeypatch.setattr(processing, "run_job", stuck_job)
        rid = upload(c, sid, sample_files["walking"], "trial", motion="walking").json()["id"]
        assert started.wait(20)
        assert c.get(f"/api/recordings/{rid}").json()["status"] == "processing"
    # the app is stopped: the job was interrupted, not failed
    monkeypatch.setattr(processing, "run_job", real_run_job)
    with TestClient(create_app(settings_factory())) as c2:
        signed_in(c2)
        rec = wait_for(c2, rid)
        assert rec["status"] == "done", rec
        assert c2.get(f"/api/recordings/{rid}/knee-angle").json()["n_total"] == 1200


def test_a_method_comparison_stopped_mid_job_is_resumed_by_the_next_server(settings_factory, sample_files,
                                                                          monkeypatch):
    settings = settings_factory()
    started = threading.Event()
    real_run_job = processing.run_job
    stuck_job = _stuck_job(started)

    with TestClient(create_app(settings)) as c:
        signed_in(c)
        sid = calibrated_session(c, sample_files)
        rid = wait_for(c, upload(c, sid, sample_files["walking"], "trial", motion="walking").json()["id"])["id"]
        monkeypatch.setattr(processing, "run_job", stuck_job)
        assert c.get(f"/api/recordings/{rid}/knee-angle", params={"method": "paper"}).status_code == 202
        assert started.wait(20)
        assert c.get(f"/api/recordings/{rid}/knee-angle", params={"method": "paper"}).json()["status"] == "processing"
    monkeypatch.setattr(processing, "run_job", real_run_job)
    with TestClient(create_app(settings_factory())) as c2:
        signed_in(c2)
        assert wait_for_method(c2, rid, "paper").json()["method"] == "paper"


def test_a_recording_left_processing_by_a_crash_is_resumed(settings_factory, sample_files):
    """As after kill -9: the row still says 'processing' and nobody works on it."""
    settings = settings_factory(resume_jobs=False)
    with TestClient(create_app(settings)) as c:
        signed_in(c)
        sid = calibrated_session(c, sample_files)
        rid = upload(c, sid, sample_files["walking"], "trial").json()["id"]
        c.app.state.jobs.wait_idle(30)
        from kneetrack.service.db import session_scope
        from kneetrack.service.models import Recording

        with session_scope(c.app.state.sessionmaker) as db:
            rec = db.get(Recording, rid)
            rec.status, rec.progress_pct, rec.summary = "processing", 40.0, None
    with TestClient(create_app(settings_factory())) as c2:
        signed_in(c2)
        rec = wait_for(c2, rid)
        assert rec["status"] == "done" and rec["summary"]["n_samples"] == 1200


def _free_port() -> int:
    """A free port below the kernel's ephemeral range, where other processes' port-0 servers
    (other test runs on this machine) do not land between our check and the server's bind."""
    rng = random.Random()
    for _ in range(200):
        port = rng.randint(20000, 32000)
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError("no free port in 20000-32000")


_SLOW_SERVER = r"""
import sys, time
import uvicorn
from kneetrack.service import processing
real = processing.run_job
def slow(job, progress):  # the same job, made slow so that the kill lands in the middle
    for i in range(600):
        progress(i / 2000)
        time.sleep(0.05)
    return real(job, progress)
processing.run_job = slow
from kneetrack.service.app import create_app
from kneetrack.service.settings import Settings
uvicorn.run(create_app(Settings(data_dir=sys.argv[1])), host="127.0.0.1", port=int(sys.argv[2]), log_level="warning")
"""


def _wait_health(url: str, proc: subprocess.Popen, timeout_s: float = 60, fresh: bool = True) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"server exited with {proc.returncode}")
        try:
            if _get(url + "/health", timeout=1).status_code == 200:
                if fresh and _get(url + "/api/athletes", timeout=5).json() != []:
                    raise AssertionError(f"{url} answers but is not the server this test started")
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise AssertionError("server did not start")


@pytest.mark.slow
def test_kill_9_mid_processing_and_restart_with_the_cli(tmp_path, sample_files):
    data_dir = tmp_path / "data"
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    AUTH["Authorization"] = f"Bearer {data_dir_token(data_dir)}"
    slow = subprocess.Popen([sys.executable, "-c", _SLOW_SERVER, str(data_dir), str(port)], env=env, cwd=tmp_path)
    try:
        _wait_health(url, slow)
        a = _post(url + "/api/athletes", json={"name": "Kill Test"}).json()
        s = _post(url + "/api/sessions", json={"athlete_id": a["id"], "date": "2026-02-02"}).json()
        with open(sample_files["walking"], "rb") as fh:
            r = _post(f"{url}/api/sessions/{s['id']}/recordings", files={"file": ("walking.csv", fh)},
                           data={"role": "trial", "motion": "walking"})
        assert r.status_code == 202, r.text
        rid = r.json()["id"]
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            body = _get(f"{url}/api/recordings/{rid}").json()
            if body["status"] == "processing" and body["progress_pct"] > 0:
                break
            time.sleep(0.1)
        assert body["status"] == "processing"
        slow.send_signal(signal.SIGKILL)
        slow.wait(10)
    finally:
        if slow.poll() is None:
            slow.kill()
    port2 = _free_port()
    url2 = f"http://127.0.0.1:{port2}"
    server = subprocess.Popen([sys.executable, "-m", "kneetrack.cli", "serve", "--port", str(port2),
                               "--data-dir", str(data_dir)], env=env, cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_health(url2, server, fresh=False)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            body = _get(f"{url2}/api/recordings/{rid}").json()
            if body["status"] in ("done", "failed"):
                break
            time.sleep(0.1)
        assert body["status"] == "done", body
        assert body["files"][0]["size_bytes"] == sample_files["walking"].stat().st_size
        assert _get(f"{url2}/api/recordings/{rid}/knee-angle").json()["n_total"] == 1200
    finally:
        server.send_signal(signal.SIGTERM)
        try:
            server.wait(15)
        except subprocess.TimeoutExpired:
            server.kill()
