"""A `kneetrack worker` killed with SIGKILL mid-job leaves its job to another worker, which finishes
it with the result a clean run gives. Real processes: the web side in this process (it only
enqueues), the workers as subprocesses, SQLite in a tmp dir and the Redis at 127.0.0.1:6379 in a
private key namespace (skipped when Redis is unreachable)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from kneetrack.service.app import create_app
from kneetrack.service.db import session_scope
from kneetrack.service.models import Recording
from kneetrack.service.settings import Settings

REDIS_URL = "redis://127.0.0.1:6379/0"
HEARTBEAT_S = 2.0

# The worker made slow from the outside: the real job, but once the file is read and the estimator
# has done its first packet of the recording (progress between 10 % and 90 %), it pauses there, so
# the kill lands in the middle of the estimator's run, its message taken and not acked. Then the real
# command line.
_SLOW_WORKER = r"""
import sys, time
from kneetrack.service import processing
real = processing.run_job
def slow(job, progress):
    def paused(frac):
        if 0.10 < frac < 0.90:
            time.sleep(0.5)  # past the progress writer's 0.25 s throttle: this report is written
            for _ in range(600):  # a minute here, still reporting (where a SIGTERM stops the job)
                progress(frac)
                time.sleep(0.1)
        progress(frac)
    return real(job, paused)
processing.run_job = slow
from kneetrack.cli import main
sys.exit(main(sys.argv[1:]))
"""



@pytest.fixture
def cluster(tmp_path, redis_namespace):
    """Settings over SQLite in tmp_path and a private Redis namespace (its keys deleted afterwards)."""
    ns = redis_namespace
    settings = Settings(data_dir=tmp_path / "data", frontend_dir=tmp_path / "no-frontend", broker_url=REDIS_URL,
                        broker_namespace=ns, worker_heartbeat_s=HEARTBEAT_S)
    yield settings


class Worker:
    """A `kneetrack worker` subprocess (``slow``: through the wrapper above) and its output."""

    def __init__(self, settings: Settings, *, slow: bool = False, resume: bool = True):
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "KNEETRACK_BROKER_URL": settings.broker_url,
               "KNEETRACK_BROKER_NAMESPACE": settings.broker_namespace,
               "KNEETRACK_WORKER_HEARTBEAT_S": str(settings.worker_heartbeat_s),
               "KNEETRACK_RESUME_JOBS": "true" if resume else "false"}
        head = [sys.executable, "-c", _SLOW_WORKER] if slow else [sys.executable, "-m", "kneetrack.cli"]
        self.proc = subprocess.Popen([*head, "worker", "--data-dir", str(settings.data_dir)], env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self.ready = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()
        if not self.ready.wait(60):
            self.proc.kill()
            raise AssertionError(f"the worker did not start: {self.lines}")

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
            if line.startswith("kneetrack worker:"):
                self.ready.set()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


def _status(c: TestClient, rid: int) -> dict:
    return c.get(f"/api/recordings/{rid}").json()


def _wait(c: TestClient, rid: int, ok, timeout_s: float) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        body = _status(c, rid)
        if ok(body):
            return body
        if time.monotonic() > deadline:
            raise AssertionError(f"recording {rid} after {timeout_s} s: {body}")
        time.sleep(0.1)


def _upload(c: TestClient, sid: int, path: Path) -> int:
    with open(path, "rb") as fh:
        r = c.post(f"/api/sessions/{sid}/recordings", files={"file": (path.name, fh, "text/csv")},
                   data={"role": "trial", "motion": "walking"})
    assert r.status_code == 202, r.text
    return r.json()["id"]


@pytest.mark.slow
def test_a_worker_killed_mid_job_leaves_it_to_another(cluster, tmp_path):
    from service import synth  # the service tests' synthetic recordings (tests/ is on sys.path)
    from service.conftest import new_session, signed_in

    walk, _ = synth.walking(duration_s=300.0)  # 30 000 samples: the estimator runs it in 3 packets
    trial = synth.write(walk, tmp_path / "walking.csv")
    with TestClient(create_app(cluster)) as c:  # the web side: only enqueues
        signed_in(c)
        sid = new_session(c)
        first = Worker(cluster, slow=True)
        second = None
        try:
            rid = _upload(c, sid, trial)
            _wait(c, rid, lambda b: b["status"] == "processing" and 10 < b["progress_pct"] < 90, 60)
            first.proc.send_signal(signal.SIGKILL)
            assert first.proc.wait(10) == -signal.SIGKILL
            killed_at = time.monotonic()
            at_kill = _status(c, rid)  # left as the kill found it: in the estimator's run, no result stored
            assert at_kill["status"] == "processing" and 10 < at_kill["progress_pct"] < 90, at_kill
            assert c.app.state.store.load_angle(rid) is None
            # no start-up resume: only the broker's requeue of the dead worker's message can bring it back
            second = Worker(cluster, resume=False)
            ready_s = time.monotonic() - killed_at
            _wait(c, rid, lambda b: b["progress_pct"] == 0 or b["status"] != "processing", 10 * HEARTBEAT_S)
            picked_up_s = time.monotonic() - killed_at
            done = _wait(c, rid, lambda b: b["status"] in ("done", "failed"), 60)
            assert done["status"] == "done", done
            clean = _wait(c, _upload(c, sid, trial), lambda b: b["status"] in ("done", "failed"), 60)
            assert clean["status"] == "done", clean
            second.proc.send_signal(signal.SIGTERM)  # a clean stop
            assert second.proc.wait(20) == 0, second.lines
        finally:
            first.close()
            if second is not None:
                second.close()
        print(f"the second worker was ready {ready_s:.1f} s after the kill and had the job {picked_up_s:.1f} s "
              f"after it (heartbeat timeout {HEARTBEAT_S} s)")
        # the dead worker's message is requeued once its heartbeat is HEARTBEAT_S old, at the next poll
        assert picked_up_s - max(ready_s, HEARTBEAT_S) < 2 * HEARTBEAT_S
        with session_scope(c.app.state.sessionmaker) as db:
            assert db.get(Recording, rid).job_attempts == 2  # the killed claim and the one that finished
        store = c.app.state.store
        (t_a, a), (t_b, b) = store.load_angle(rid), store.load_angle(clean["id"])
        assert np.array_equal(t_a, t_b) and np.array_equal(a, b, equal_nan=True)
        assert done["summary"] == clean["summary"] and done["warnings"] == clean["warnings"]


@pytest.mark.slow
def test_a_worker_stopped_with_sigterm_mid_job_hands_it_on_uncounted(cluster, tmp_path):
    from service import synth
    from service.conftest import new_session, signed_in

    walk, _ = synth.walking(duration_s=300.0)
    trial = synth.write(walk, tmp_path / "walking.csv")
    with TestClient(create_app(cluster)) as c:
        signed_in(c)
        sid = new_session(c)
        first = Worker(cluster, slow=True)
        second = None
        try:
            rid = _upload(c, sid, trial)
            _wait(c, rid, lambda b: b["status"] == "processing" and 10 < b["progress_pct"] < 90, 60)
            t0 = time.monotonic()
            first.proc.send_signal(signal.SIGTERM)
            assert first.proc.wait(20) == 0, first.lines
            stopped_s = time.monotonic() - t0
            with session_scope(c.app.state.sessionmaker) as db:
                row = db.get(Recording, rid)
                assert (row.status, row.progress_pct, row.job_attempts) == ("queued", 0.0, 0)  # the try not counted
            second = Worker(cluster, resume=False)  # only the message the stopping worker sent brings it back
            done = _wait(c, rid, lambda b: b["status"] in ("done", "failed"), 60)
            assert done["status"] == "done", done
        finally:
            first.close()
            if second is not None:
                second.close()
        print(f"the worker stopped {stopped_s:.1f} s after SIGTERM")
        with session_scope(c.app.state.sessionmaker) as db:
            assert db.get(Recording, rid).job_attempts == 1


def test_the_worker_refuses_to_start_without_a_broker(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "KNEETRACK_BROKER_URL"}
    r = subprocess.run([sys.executable, "-m", "kneetrack.cli", "worker", "--data-dir", str(tmp_path / "d")],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert "no broker to take jobs from" in r.stderr and "KNEETRACK_BROKER_URL" in r.stderr
