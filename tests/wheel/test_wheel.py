"""A wheel built from the checkout is the whole product: installed into a fresh virtual
environment outside the checkout, ``kneetrack serve`` answers with the dashboard and
``kneetrack demo`` with the sample session, and Chromium renders it.

The wheel is built with pip as configured on this machine (its build dependencies come from
the configured package index); the fresh environment reuses the running interpreter's
installed dependencies through a ``.pth`` file, but kneetrack itself comes from the wheel."""

from __future__ import annotations

import json
import os
import re
import shutil
import site
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
import zipfile
from contextlib import contextmanager
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
BUILD_INPUTS = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "LICENSE", "backend", "frontend",
                "sample_sessions")
DEMO_ATHLETE = "Demo athlete (simulated)"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url: str, timeout: float = 10.0, token: str | None = None) -> tuple[int, str, str]:
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    with urllib.request.urlopen(urllib.request.Request(url, headers=headers), timeout=timeout) as r:
        return r.status, r.headers.get("content-type", ""), r.read().decode()


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    if not (REPO / "sample_sessions" / "athlete-01" / "still.csv").exists():
        pytest.skip("sample_sessions/athlete-01 has not been generated (scripts/make_sample_sessions.py)")
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"  # a copy, so the build writes no build/ or egg-info into the checkout
    src.mkdir()
    for name in BUILD_INPUTS:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy2(path, src / name)
    dist = base / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(src), "-w", str(dist)],
                   check=True, timeout=600)
    (whl,) = dist.glob("kneetrack-*.whl")
    return whl


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh venv outside the checkout with the wheel installed; returns its bin/."""
    root = tmp_path_factory.mktemp("venv") / "env"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(root)], check=True, timeout=120)
    bindir = root / "bin"
    out = subprocess.run([bindir / "python", "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                         check=True, capture_output=True, text=True).stdout.strip()
    subprocess.run([sys.executable, "-m", "pip", "--python", str(bindir / "python"), "install", "-q", "--no-deps",
                    "--no-index", "--ignore-installed", str(wheel)], check=True, timeout=300)
    # Then (not before: pip would see the checkout's own install there) the running interpreter's
    # dependencies, after the venv's own site-packages, so `import kneetrack` finds the wheel's.
    Path(out, "_kneetrack_test_deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    return bindir


def _env() -> dict[str, str]:
    """The environment without anything pointing at the checkout."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH" and not k.startswith("KNEETRACK_")}


@contextmanager
def _running(bindir: Path, command: str, data_dir: Path, timeout_s: float = 300.0):
    """``kneetrack <command>`` on a free loopback port, until it answers /health; yields its URL."""
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    log = data_dir.parent / f"{command}.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([bindir / "kneetrack", command, "--port", str(port), "--data-dir", str(data_dir)],
                                cwd=data_dir.parent, env=_env(), stdout=out, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + timeout_s
            while True:
                if proc.poll() is not None:
                    pytest.fail(f"kneetrack {command} exited ({proc.returncode}):\n{log.read_text()}")
                try:
                    if _get(url + "/health", timeout=2)[0] == 200:
                        break
                except OSError:
                    pass
                if time.monotonic() > deadline:
                    pytest.fail(f"kneetrack {command} did not answer within {timeout_s:.0f} s:\n{log.read_text()}")
                time.sleep(0.2)
            yield url
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_the_wheel_carries_the_dashboard_and_samples_but_no_tests(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "kneetrack/_frontend/index.html" in names
    assert "kneetrack/_frontend/js/main.js" in names
    assert "kneetrack/_sample_sessions/athlete-01/still.csv" in names
    assert "kneetrack/service/alembic.ini" in names
    assert not [n for n in names if n.startswith("tests/") or "/tests/" in n or "tests/data" in n]


def test_kneetrack_comes_from_the_wheel(venv, tmp_path):
    out = subprocess.run([venv / "python", "-c", "import kneetrack; print(kneetrack.__file__)"], cwd=tmp_path,
                         env=_env(), check=True, capture_output=True, text=True).stdout.strip()
    assert Path(out).resolve().is_relative_to(venv.parent.resolve()), out
    assert not Path(out).resolve().is_relative_to(REPO), out


def test_serve_answers_with_the_dashboard(venv, tmp_path):
    with _running(venv, "serve", tmp_path / "data") as url:
        status, ctype, html = _get(url + "/")
        assert status == 200 and ctype.startswith("text/html")
        assert "<title>kneetrack" in html
        scripts = re.findall(r'<script type="module" src="([^"]+)"', html)
        assert scripts, html
        status, ctype, js = _get(f"{url}/{scripts[0].lstrip('/')}")
        assert status == 200 and "javascript" in ctype and "import" in js
        assert _get(url + "/vendor/plotly.min.js")[0] == 200


def test_demo_lists_the_sample_session_and_chromium_renders_it(venv, tmp_path):
    with _running(venv, "demo", tmp_path / "data") as url:
        # the one-time log-in link the demo prints (for the browser, below)
        links = re.findall(r"(http://\S+/api/auth/link\?token=\S+)", (tmp_path / "demo.log").read_text())
        assert len(links) == 1, (tmp_path / "demo.log").read_text()
        # a second coach of the demo club, made with the wheel's `kneetrack users`, reads the API
        subprocess.run([venv / "kneetrack", "users", "add", "tester", "--role", "coach", "--club", "Demo club",
                        "--data-dir", str(tmp_path / "data")], input="tester password\n", text=True,
                       env=_env(), check=True, capture_output=True)
        login = urllib.request.Request(f"{url}/api/auth/login", method="POST", headers={
            "Content-Type": "application/json"}, data=json.dumps({"username": "tester",
                                                                  "password": "tester password"}).encode())
        with urllib.request.urlopen(login, timeout=10) as r:
            token = json.loads(r.read())["access_token"]
        with pytest.raises(urllib.error.HTTPError) as refused:
            _get(url + "/api/athletes")
        assert refused.value.code == 401
        athletes = json.loads(_get(url + "/api/athletes", token=token)[2])
        assert [a["name"] for a in athletes] == [DEMO_ATHLETE]
        sessions = json.loads(_get(url + "/api/sessions", token=token)[2])
        assert len(sessions) == 1 and sessions[0]["calibration"]["status"] == "accepted"
        recs = json.loads(_get(f"{url}/api/sessions/{sessions[0]['id']}", token=token)[2])["recordings"]
        assert {r["motion"] for r in recs} >= {"still", "aa", "walking"}
        assert all(r["status"] == "done" for r in recs), [(r["motion"], r["status"]) for r in recs]

        chromium = shutil.which("chromium") or shutil.which("chromium-browser")
        if chromium is None:
            pytest.skip("Debian's chromium is not installed (apt-get install chromium): the page was not rendered")
        # --dump-dom prints the document after its scripts ran: the log-in link sets the cookie and
        # leads to the dashboard's start page, the athletes view, filled from the API
        dom = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                              "--disable-background-networking", "--virtual-time-budget=15000",
                              f"--user-data-dir={tmp_path / 'chromium'}", "--dump-dom", links[0]],
                             capture_output=True, text=True, timeout=120).stdout
        assert DEMO_ATHLETE in dom, dom[-2000:]
