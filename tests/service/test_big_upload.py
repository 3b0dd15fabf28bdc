"""Uploads stream to disk: a large upload to a real server (uvicorn subprocess) raises the
server's peak memory by far less than its size, is stored byte for byte (sha256), and an upload
over the limit is refused with 413 while streaming, leaving no partial file."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from .conftest import data_dir_token
from .test_restart import AUTH, _free_port, _get, _post, _wait_health

pytestmark = pytest.mark.slow
CHUNK = b"0.123456789," * 87381 + b"\n"  # ~1 MiB of CSV-looking bytes


def _peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmHWM")


def _body(boundary: str, role: str, n_chunks: int, digest):
    yield (f"--{boundary}\r\nContent-Disposition: form-data; name=\"role\"\r\n\r\n{role}\r\n"
           f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"big.csv\"\r\n"
           "Content-Type: text/csv\r\n\r\n").encode()
    for _ in range(n_chunks):
        digest.update(CHUNK)
        yield CHUNK
    yield f"\r\n--{boundary}--\r\n".encode()


LIMIT_MB = 100


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("big")
    if not Path("/proc/self/status").exists():
        pytest.skip("needs /proc to read the server's peak memory")
    port = _free_port()
    env = {**os.environ, "KNEETRACK_MAX_UPLOAD_MB": str(LIMIT_MB)}
    AUTH["Authorization"] = f"Bearer {data_dir_token(tmp_path / 'data')}"
    proc = subprocess.Popen([sys.executable, "-m", "kneetrack.cli", "serve", "--port", str(port),
                             "--data-dir", str(tmp_path / "data")], env=env, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        _wait_health(url, proc)
        yield url, proc, tmp_path / "data"
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()


def _session(url: str) -> int:
    a = _post(url + "/api/athletes", json={"name": "Big"}).json()
    return _post(url + "/api/sessions", json={"athlete_id": a["id"], "date": "2026-01-01"}).json()["id"]


def test_large_upload_streams_to_disk_without_filling_memory(server):
    url, proc, data_dir = server
    sid = _session(url)
    boundary = "bigboundary"
    n_mb = 80
    before = _peak_rss_mb(proc.pid)
    # an unknown role is refused only after the whole body was received, and nothing is processed
    # afterwards: the peak memory is that of receiving the upload
    t0 = time.monotonic()
    r = _post(f"{url}/api/sessions/{sid}/recordings", content=_body(boundary, "warmup", n_mb, hashlib.sha256()),
                   headers={"content-type": f"multipart/form-data; boundary={boundary}"}, timeout=120)
    elapsed = time.monotonic() - t0
    assert r.status_code == 400 and "Unknown role" in r.json()["detail"]
    growth = _peak_rss_mb(proc.pid) - before
    print(f"{n_mb} MiB upload received in {elapsed:.1f} s; server peak RSS grew by {growth:.0f} MiB")
    assert growth < 40, growth
    incoming = data_dir / "incoming"
    assert not incoming.exists() or list(incoming.iterdir()) == []


def test_large_upload_is_stored_byte_for_byte(server):
    url, proc, data_dir = server
    sid = _session(url)
    boundary = "bigboundary"
    digest = hashlib.sha256()
    n_mb = 80
    r = _post(f"{url}/api/sessions/{sid}/recordings", content=_body(boundary, "trial", n_mb, digest),
                   headers={"content-type": f"multipart/form-data; boundary={boundary}"}, timeout=120)
    assert r.status_code == 202, r.text
    rec = _get(f"{url}/api/recordings/{r.json()['id']}").json()
    assert rec["files"][0]["size_bytes"] == n_mb * len(CHUNK)
    assert rec["files"][0]["sha256"] == digest.hexdigest()
    stored = data_dir / "recordings" / str(rec["id"]) / "input" / "file__big.csv"
    assert stored.stat().st_size == n_mb * len(CHUNK)


def test_over_the_limit_while_streaming_is_413_without_leftovers(server):
    url, proc, data_dir = server
    s = {"id": _session(url)}
    boundary = "bigboundary"
    try:  # chunked (no Content-Length): the limit is found while streaming
        r = _post(f"{url}/api/sessions/{s['id']}/recordings",
                       content=_body(boundary, "trial", LIMIT_MB + 10, hashlib.sha256()),
                       headers={"content-type": f"multipart/form-data; boundary={boundary}"}, timeout=120)
        assert r.status_code == 413 and "limit" in r.json()["detail"]
    except httpx.HTTPError:
        pass  # the server may close the connection after answering 413 before the body ends
    # declared too large up front: refused from the Content-Length, before the body is read
    r = _post(f"{url}/api/sessions/{s['id']}/recordings", content=b"x" * ((LIMIT_MB + 2) * 1024 * 1024),
                   headers={"content-type": f"multipart/form-data; boundary={boundary}"}, timeout=30)
    assert r.status_code == 413
    time.sleep(0.5)
    incoming = data_dir / "incoming"
    assert not incoming.exists() or list(incoming.iterdir()) == []
    assert _get(f"{url}/api/sessions/{s['id']}").json()["recordings"] == []
