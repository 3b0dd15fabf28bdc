"""deploy/nginx.conf for real (the machine's nginx, skipped without it): the compose file's proxy in
front of a `kneetrack serve`, with only the upstream addresses and the listening port changed. It
passes `nginx -t`, forwards the API and a live WebSocket (the Upgrade handshake), and replaces a
client's own X-Forwarded-For, so that a client cannot dodge the per-address log-in limit although
the service believes nginx's headers."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import httpx
import pytest

from .conftest import PASSWORD, data_dir_token
from .test_restart import _free_port

REPO = Path(__file__).resolve().parents[2]
NGINX = shutil.which("nginx") or ("/usr/sbin/nginx" if Path("/usr/sbin/nginx").exists() else None)


def _local_conf(server_port: int, listen_port: int) -> str:
    """deploy/nginx.conf with both upstreams on ``server_port`` and listening on loopback."""
    text = (REPO / "deploy" / "nginx.conf").read_text()
    text, n = re.subn(r"server api-[ab]:8000", f"server 127.0.0.1:{server_port}", text)
    assert n == 2, "deploy/nginx.conf: the upstreams api-a:8000 and api-b:8000 were not found"
    text, n = re.subn(r"listen 80;", f"listen 127.0.0.1:{listen_port};", text)
    assert n == 1
    return text


def _wait(url: str, procs: list[subprocess.Popen], timeout_s: float = 60) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for p in procs:
            assert p.poll() is None, f"{p.args[0]} exited with {p.returncode}"
        try:
            if httpx.get(url, timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise AssertionError(f"{url} did not answer")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


async def _first_live_message(url: str) -> dict:
    import websockets

    async with websockets.connect(url, open_timeout=10) as ws:
        return json.loads(await asyncio.wait_for(ws.recv(), 10))


def _docs_tls_conf() -> str:
    """The TLS server block of docs/deployment.md ("TLS at nginx")."""
    text = (REPO / "docs" / "deployment.md").read_text()
    blocks = re.findall(r"```nginx\n(.*?)```", text, re.S)
    assert len(blocks) == 1, "docs/deployment.md: expected one nginx block (the TLS server)"
    return textwrap.dedent(blocks[0])


@contextlib.contextmanager
def _proxied_server(tmp_path: Path, env: dict, tls: str = ""):
    """`kneetrack serve` on a data folder with a coach (yields its token and the ports) behind
    deploy/nginx.conf, with ``tls`` as the included /etc/nginx/kneetrack/*.conf."""
    data_dir, prefix = tmp_path / "data", tmp_path / "nginx"
    prefix.mkdir()
    token = data_dir_token(data_dir)
    server_port, proxy_port = _free_port(), _free_port()
    conf = _local_conf(server_port, proxy_port)
    assert "include /etc/nginx/kneetrack/*.conf;" in conf
    (prefix / "kneetrack").mkdir()
    # the documented redirect server listens where the plain one does (port 80 on a real host)
    (prefix / "kneetrack" / "tls.conf").write_text(tls.replace("listen 80;", f"listen 127.0.0.1:{proxy_port};"))
    conf = conf.replace("include /etc/nginx/kneetrack/*.conf;", f"include {prefix / 'kneetrack'}/*.conf;")
    (prefix / "nginx.conf").write_text(conf)
    nginx = [NGINX, "-p", str(prefix), "-c", str(prefix / "nginx.conf")]
    pid = f"pid {prefix / 'nginx.pid'};"
    check = subprocess.run([*nginx, "-t", "-g", pid], capture_output=True, text=True)
    assert check.returncode == 0, check.stderr
    env = {**os.environ, **env}
    env.pop("KNEETRACK_BROKER_URL", None)
    server = subprocess.Popen([sys.executable, "-m", "kneetrack.cli", "serve", "--port", str(server_port),
                               "--data-dir", str(data_dir)], env=env, cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    proxy = subprocess.Popen([*nginx, "-g", f"{pid} daemon off;"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        _wait(f"http://127.0.0.1:{proxy_port}/health", [server, proxy])
        yield token, proxy_port
    finally:
        _stop(proxy)
        _stop(server)


@pytest.mark.slow
@pytest.mark.skipif(NGINX is None, reason="nginx is not installed (apt-get install nginx-light)")
def test_deploy_nginx_conf_proxies_the_api_and_live_sockets_and_overwrites_forwarded_for(tmp_path):
    # the dangerous setting: the service believes X-Forwarded-For from the proxy's address
    env = {"KNEETRACK_FORWARDED_ALLOW_IPS": "127.0.0.1", "KNEETRACK_LOGIN_RATE_LIMIT": "3/minute"}
    with _proxied_server(tmp_path, env) as (token, port):
        base = f"http://127.0.0.1:{port}"
        auth = {"Authorization": f"Bearer {token}"}
        athlete = httpx.post(f"{base}/api/athletes", json={"name": "Via nginx"}, headers=auth, timeout=10)
        assert athlete.status_code == 201, athlete.text
        session = httpx.post(f"{base}/api/sessions", json={"athlete_id": athlete.json()["id"], "date": "2026-02-02"},
                             headers=auth, timeout=10).json()
        first = asyncio.run(_first_live_message(f"ws://127.0.0.1:{port}/ws/sessions/{session['id']}/live?token={token}"))
        assert first["type"] == "phase"  # the socket's opening snapshot, through the proxy
        # a client that makes up a new X-Forwarded-For for each attempt still counts as one address
        codes = [httpx.post(f"{base}/api/auth/login", json={"username": f"nobody-{i}", "password": "x"},
                            headers={"X-Forwarded-For": f"198.51.100.{i}"}, timeout=10).status_code
                 for i in range(4)]
        assert codes == [401, 401, 401, 429]


@pytest.mark.slow
@pytest.mark.skipif(NGINX is None, reason="nginx is not installed (apt-get install nginx-light)")
@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed (a test certificate)")
def test_the_documented_tls_server_gives_secure_cookies_and_redirects_http(tmp_path):
    name = "kneetrack.example.org"
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", f"/CN={name}",
                    "-keyout", str(key), "-out", str(cert)], check=True, capture_output=True)
    tls_port = _free_port()
    tls = _docs_tls_conf()
    tls = tls.replace("listen 443 ssl;", f"listen 127.0.0.1:{tls_port} ssl;")
    tls = re.sub(r"ssl_certificate\s+\S+;", f"ssl_certificate {cert};", tls)
    tls = re.sub(r"ssl_certificate_key\s+\S+;", f"ssl_certificate_key {key};", tls)
    env = {"KNEETRACK_FORWARDED_ALLOW_IPS": "127.0.0.1", "KNEETRACK_ALLOWED_HOSTS": f"{name},127.0.0.1,localhost"}
    login = {"username": "coach-a", "password": PASSWORD}
    with _proxied_server(tmp_path, env, tls) as (_, port):
        https = httpx.post(f"https://127.0.0.1:{tls_port}/api/auth/login", json=login, headers={"Host": name},
                           verify=False, timeout=10)
        assert https.status_code == 200, https.text
        assert "secure" in https.headers["set-cookie"].lower()  # the scheme came from X-Forwarded-Proto
        assert https.headers["strict-transport-security"].startswith("max-age=")
        plain = httpx.post(f"http://127.0.0.1:{port}/api/auth/login", json=login, timeout=10)
        assert plain.status_code == 200 and "secure" not in plain.headers["set-cookie"].lower()
        redirect = httpx.get(f"http://127.0.0.1:{port}/", headers={"Host": name}, timeout=10)
        assert redirect.status_code == 301 and redirect.headers["location"] == f"https://{name}/"
