"""A real uvicorn server on a free loopback port, in a thread, for the live tests."""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest
import uvicorn


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, app, port: int | None = None):
        self.port = port or free_port()
        self.server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning",
                                                    ws_max_size=64 * 1024 * 1024))
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def ws(self, path: str) -> str:
        return f"ws://127.0.0.1:{self.port}{path}"

    def start(self) -> Server:
        self.thread.start()
        deadline = time.monotonic() + 20
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("test server did not start")
            time.sleep(0.02)
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(20)


@contextmanager
def running(app, port: int | None = None):
    srv = Server(app, port).start()
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture
def live_server(tmp_path: Path):
    from kneetrack.service.live.app import create_live_app

    with running(create_live_app(tmp_path / "data")) as srv:
        srv.data_dir = tmp_path / "data"
        yield srv


class ViewerLog:
    """Collects every message of one live viewer in a background task."""

    def __init__(self, url: str):
        self.url = url
        self.messages: list[dict] = []
        self.recv_times: list[float] = []
        self._task: asyncio.Task | None = None
        self._ready = asyncio.Event()

    async def __aenter__(self):
        self._task = asyncio.create_task(self._run())
        await asyncio.wait_for(self._ready.wait(), 10)
        return self

    async def __aexit__(self, *exc):
        self._task.cancel()
        await asyncio.gather(self._task, return_exceptions=True)

    async def _run(self):
        from websockets.asyncio.client import connect

        async with connect(self.url, max_size=None) as ws:
            async for raw in ws:
                self.messages.append(json.loads(raw))
                self.recv_times.append(time.time())
                self._ready.set()

    def of(self, kind: str) -> list[dict]:
        return [m for m in self.messages if m["type"] == kind]

    def angles(self):
        import numpy as np

        a = [m for m in self.of("angle") if not m.get("history")]  # the live angles, each once
        if not a:
            return np.zeros(0), np.zeros(0)
        return np.concatenate([m["t"] for m in a]), np.concatenate([m["knee_flexion_deg"] for m in a])

    async def wait_for(self, pred, timeout: float = 60.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for m in self.messages:
                if pred(m):
                    return m
            await asyncio.sleep(0.02)
        raise AssertionError(f"no matching message; got types {[m['type'] for m in self.messages][-20:]}")


async def post_phase(base: str, sid: int, phase: str, headers: dict | None = None) -> httpx.Response:
    async with httpx.AsyncClient(base_url=base, timeout=30, headers=headers) as c:
        return await c.post(f"/api/sessions/{sid}/live/phase", json={"phase": phase})


def press(base: str, sid: int, phase: str, headers: dict | None = None, status: int = 200):
    """A Gateway's ``once_connected``: the coach presses ``phase`` once the sensors are connected
    (a request that records the sensors is refused without them); its answer must be ``status``."""
    async def pressed() -> httpx.Response:
        r = await post_phase(base, sid, phase, headers)
        assert r.status_code == status, r.text
        return r
    return pressed


async def get_state(base: str, sid: int, headers: dict | None = None) -> dict:
    async with httpx.AsyncClient(base_url=base, timeout=30, headers=headers) as c:
        r = await c.get(f"/api/sessions/{sid}/live")
        r.raise_for_status()
        return r.json()


async def wait_phase(base: str, sid: int, phase: str, timeout: float = 60.0, headers: dict | None = None) -> dict:
    deadline = time.monotonic() + timeout
    st = {}
    while time.monotonic() < deadline:
        st = await get_state(base, sid, headers)
        if st["phase"] == phase:
            return st
        await asyncio.sleep(0.05)
    raise AssertionError(f"phase {phase!r} not reached; state {st}")
