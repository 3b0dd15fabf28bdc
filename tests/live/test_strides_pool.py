"""The live stride segmentation's helper process (``strides_pool``): it runs the segmentation in
another process, gives the strides the thread gives, and a helper that dies loses no window."""

from __future__ import annotations

import asyncio
import json
import logging
import os
import signal
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from kneetrack.service.live import strides_pool
from kneetrack.service.live.strides_live import LiveStrides


def _die_in_helper(parent_pid: int) -> str:
    """Killed (SIGKILL) when run in the helper process; in the server's own thread: 'thread'."""
    if os.getpid() != parent_pid:
        os.kill(os.getpid(), signal.SIGKILL)
    return "thread"


@pytest.fixture
def process_on(monkeypatch):
    monkeypatch.setattr(strides_pool, "use_process", True)


def test_a_picklable_job_runs_in_another_process_and_a_lambda_in_the_thread(process_on):
    async def main():
        helper = await strides_pool.run(os.getpid)
        in_thread = await strides_pool.run(lambda f: f(), os.getpid)
        with_lambda_arg = await strides_pool.run(_call, lambda: os.getpid())
        return helper, in_thread, with_lambda_arg

    helper, in_thread, with_lambda_arg = asyncio.run(main())
    assert helper != os.getpid()
    assert in_thread == os.getpid() and with_lambda_arg == os.getpid()


def _call(fn):
    return fn()


def test_off_runs_every_job_in_the_thread(monkeypatch):
    monkeypatch.setattr(strides_pool, "use_process", False)
    assert asyncio.run(strides_pool.run(os.getpid)) == os.getpid()


def test_a_helper_killed_mid_job_loses_no_window_and_the_next_job_gets_a_new_one(process_on, caplog):
    async def main():
        before = await strides_pool.run(os.getpid)
        with caplog.at_level(logging.WARNING, logger=strides_pool.__name__):
            answer = await strides_pool.run(_die_in_helper, os.getpid())
        after = await strides_pool.run(os.getpid)
        return before, answer, after

    before, answer, after = asyncio.run(main())
    assert answer == "thread"  # the job was run again in the thread: its result is not lost
    assert "helper process failed" in caplog.text
    assert after not in (before, os.getpid())  # a new helper process


def _running_packets():
    from kneetrack import simulate as sim

    trial = sim.simulate_continuous(seed=5, motions=("running",), sampling_rate_hz=500.0, motion_s=12.0)
    rec = trial.recording
    m = rec.t_s >= 30.5
    cols = rec.t_s[m], trial.knee_flexion_deg[m], rec.shank_gyr_rad_s[m], rec.shank_acc_m_s2[m]
    return [tuple(c[i:i + 50] for c in cols) for i in range(0, len(cols[0]), 50)]


def _strides(packets) -> list[dict]:
    sent: list[dict] = []
    strides = LiveStrides(lambda m: sent.append(json.loads(m)), first_end_s=1.3)

    async def main():
        pending: list = []
        for packet in packets:
            strides.add(*packet)
            strides.maybe_run(pending.append)
            while pending:
                await pending.pop(0)
        await strides.finish()

    asyncio.run(main())
    return sent


def test_the_helper_process_gives_the_strides_the_thread_gives(monkeypatch):
    packets = _running_packets()
    monkeypatch.setattr(strides_pool, "use_process", False)
    in_thread = _strides(packets)
    monkeypatch.setattr(strides_pool, "use_process", True)
    used, executor_for = [], strides_pool.executor_for
    monkeypatch.setattr(strides_pool, "executor_for", lambda *fns: used.append(executor_for(*fns)) or used[-1])
    in_helper = _strides(packets)
    assert used and all(isinstance(e, ProcessPoolExecutor) for e in used)  # (not the thread)
    assert len([s for s in in_thread if s["kind"] == "gait"]) >= 6
    assert in_helper == in_thread
    assert np.all(np.diff([s["t_end_s"] for s in in_helper]) > 0)


_SERVER = """
import asyncio, os, sys
from kneetrack.service.live import strides_pool
print(asyncio.run(strides_pool.run(os.getpid)), flush=True)
sys.stdin.read()
"""


def test_a_helper_exits_when_its_server_is_killed(tmp_path):
    """A server process killed with SIGKILL (a failover) leaves no helper process waiting forever."""
    import subprocess
    import sys
    import time

    server = subprocess.Popen([sys.executable, "-c", _SERVER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True, cwd=tmp_path)
    try:
        helper = int(server.stdout.readline())
        assert helper != server.pid and os.path.exists(f"/proc/{helper}")
    finally:
        server.kill()
        server.wait(10)
    deadline = time.monotonic() + 10  # (it checks every second)
    while _running(helper) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _running(helper)


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"  # (a zombie has exited)
    except FileNotFoundError:
        return False
