"""Helpers for the gateway tests: the live test server (tests/live/conftest.py) and `kneetrack gateway`
run as the coach runs it, in its own process."""

from __future__ import annotations

import errno
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from tests.live.conftest import live_server  # noqa: F401  (the fixture)

REPO = Path(__file__).resolve().parents[2]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def udp_port_taken(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            return exc.errno == errno.EADDRINUSE
    return False


class GatewayProcess:
    """``python -m kneetrack gateway ARGS`` in a subprocess; :meth:`stop` sends Ctrl-C (SIGINT) and
    returns (exit code, the JSON summary on stdout or None, stderr)."""

    def __init__(self, args: list[str], wait_udp_ports: list[int] = ()):
        env = {**os.environ, "PYTHONPATH": str(REPO / "backend")}
        self.proc = subprocess.Popen([sys.executable, "-m", "kneetrack", "gateway", *args], cwd=REPO, env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 30
        while not all(udp_port_taken(p) for p in wait_udp_ports):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                out, err = self.proc.communicate(timeout=5)
                raise AssertionError(f"kneetrack gateway did not start: {err}")
            time.sleep(0.05)

    def stop(self, timeout: float = 60.0):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate()
        lines = [ln for ln in out.splitlines() if ln.startswith("{")]
        return self.proc.returncode, (json.loads(lines[-1]) if lines else None), err
