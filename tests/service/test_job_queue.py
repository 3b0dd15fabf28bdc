"""Processing on Dramatiq (job_queue.py) with the job bodies of job_work.py: end to end, a job
delivered twice gives its result once, a job that keeps failing ends failed with its reason after
``job_max_attempts`` tries, bad input fails at once. Dramatiq's StubBroker where Redis is not the
point; the real Redis at 127.0.0.1:6379 (private key namespace, skipped when it is unreachable)
for the end-to-end run and the heartbeat of a busy worker."""

from __future__ import annotations

import datetime as dt
import threading
import time
from unittest import mock

from dramatiq.brokers.stub import StubBroker
from fastapi.testclient import TestClient
from sqlalchemy import update

from kneetrack.errors import InputError
from kneetrack.service import job_queue, models, processing
from kneetrack.service.app import create_app
from kneetrack.service.db import session_scope
from kneetrack.service.job_work import JobWork
from kneetrack.service.live.cluster import Cluster
from kneetrack.service.models import Recording, Session

from .conftest import calibrated_session, new_session, signed_in, upload, wait_for

REDIS_URL = "redis://127.0.0.1:6379/0"



# a broker URL that names no server: the tests that use it run Dramatiq's StubBroker instead
NO_REDIS = "redis://unused.invalid:6379/0"


class QueueApp:
    """The app whose jobs go through ``broker`` to ``threads`` Dramatiq worker threads in this process."""

    def __init__(self, settings, broker, threads: int = 1, poll_ms: int = 50):
        self.settings, self.broker, self.threads, self.poll_ms = settings, broker, threads, poll_ms

    def __enter__(self) -> TestClient:
        if isinstance(self.broker, StubBroker):  # no Redis: live sessions stay in this process
            with mock.patch.object(Cluster, "from_settings", return_value=None):
                self.client = TestClient(create_app(self.settings)).__enter__()
        else:
            self.client = TestClient(create_app(self.settings)).__enter__()
        state = self.client.app.state
        self.client.app.state.jobs.shutdown()  # the app's own runner (none in broker mode) is replaced
        runner = job_queue.DramatiqJobRunner(self.settings, state.sessionmaker, broker=self.broker)
        work = JobWork(state.sessionmaker, state.store, runner.submit, threading.Event(),
                       self.settings.job_max_attempts)
        self.worker = job_queue.QueueWorker(runner.actors, work, self.threads, poll_ms_=self.poll_ms)
        self.worker.start()
        state.jobs = runner
        return signed_in(self.client)

    def __exit__(self, *exc) -> None:
        self.worker.stop(timeout_s=10)
        self.client.__exit__(*exc)


def _stub_broker(settings) -> StubBroker:
    return StubBroker(middleware=[job_queue.retries(settings, min_backoff_ms=20)])


def _counting(monkeypatch, fail: Exception | None = None) -> list[str]:
    """processing.run_job counting its calls (and raising ``fail`` if given)."""
    calls, real = [], processing.run_job

    def run_job(job, progress):
        calls.append(job.method)
        if fail is not None:
            raise fail
        return real(job, progress)

    monkeypatch.setattr(processing, "run_job", run_job)
    return calls


def _row(client: TestClient, rid: int) -> Recording:
    with session_scope(client.app.state.sessionmaker) as db:
        return db.get(Recording, rid)


def test_an_upload_is_processed_by_a_dramatiq_worker(settings_factory, sample_files):
    settings = settings_factory(broker_url=NO_REDIS, rate_limit_storage="memory://")
    with QueueApp(settings, _stub_broker(settings)) as c:
        sid = calibrated_session(c, sample_files)
        rec = wait_for(c, upload(c, sid, sample_files["walking"], "trial", motion="walking").json()["id"])
        assert rec["status"] == "done", rec
        assert c.get(f"/api/recordings/{rec['id']}/knee-angle").json()["n_total"] == 1200
        assert _row(c, rec["id"]).job_attempts == 1
        assert c.app.state.jobs.wait_idle(5)


def test_a_job_delivered_twice_gives_its_result_once(settings_factory, sample_files, monkeypatch):
    settings = settings_factory(broker_url=NO_REDIS, rate_limit_storage="memory://")
    with QueueApp(settings, _stub_broker(settings)) as c:
        jobs = c.app.state.jobs
        sid = calibrated_session(c, sample_files)
        calls = _counting(monkeypatch)
        rid = upload(c, sid, sample_files["walking"], "trial", motion="walking").json()["id"]
        jobs.submit(rid)  # the same message twice more, as after redeliveries
        jobs.submit(rid)
        assert wait_for(c, rid)["status"] == "done"
        assert jobs.wait_idle(30)
        time.sleep(0.5)  # the duplicates are taken off the queue
        assert calls == ["fusion"]  # they found a finished generation and ran nothing
        assert _row(c, rid).job_attempts == 1

        # a calibration recording delivered three times calibrates its session once
        sid2 = new_session(c)
        wait_for(c, upload(c, sid2, sample_files["still"], "still").json()["id"])
        aa_id = upload(c, sid2, sample_files["aa"], "aa").json()["id"]
        jobs.submit(aa_id)
        jobs.submit(aa_id)
        assert wait_for(c, aa_id)["status"] == "done"
        assert jobs.wait_idle(30)
        with session_scope(c.app.state.sessionmaker) as db:
            assert db.get(Session, sid2).calibration_version == 1


def test_two_claims_of_one_generation_write_the_newest_result_once(settings_factory, sample_files, monkeypatch):
    """Two workers run the same job at once (one was thought dead): only the newer claim writes."""
    settings = settings_factory(broker_url=NO_REDIS, rate_limit_storage="memory://")
    both_running, real = threading.Barrier(2, timeout=30), processing.run_job
    calls = []

    def gated(job, progress):
        calls.append(job.method)
        both_running.wait()
        return real(job, progress)

    with QueueApp(settings, _stub_broker(settings), threads=2) as c:
        sid = calibrated_session(c, sample_files)
        monkeypatch.setattr(processing, "run_job", gated)
        rid = upload(c, sid, sample_files["walking"], "trial", motion="walking").json()["id"]
        c.app.state.jobs.submit(rid)
        rec = wait_for(c, rid)
        assert c.app.state.jobs.wait_idle(30)
        assert rec["status"] == "done" and len(calls) == 2
        assert _row(c, rid).job_attempts == 2
        assert len(rec["warnings"]) == len(set(rec["warnings"]))
        assert c.get(f"/api/recordings/{rid}/knee-angle").json()["n_total"] == 1200


def test_of_two_claims_read_at_once_one_wins_and_the_other_reads_again(settings_factory, sample_files):
    """No lost update of the attempt counter: both read attempts n, only one may write n + 1."""
    from kneetrack.service.job_work import Claim, _take

    settings = settings_factory(broker_url=NO_REDIS, rate_limit_storage="memory://")
    with QueueApp(settings, _stub_broker(settings)) as c:
        rid = wait_for(c, upload(c, new_session(c), sample_files["walking"], "trial").json()["id"])["id"]
        factory = c.app.state.sessionmaker
        with session_scope(factory) as db:
            db.execute(update(Recording).where(Recording.id == rid).values(status="queued"))
        with session_scope(factory) as a_db, session_scope(factory) as b_db:
            a, b = a_db.get(Recording, rid), b_db.get(Recording, rid)
            generation, attempts = a.job_generation, a.job_attempts
            assert b.job_attempts == attempts
            assert _take(a_db, Recording, a) == Claim(generation, attempts + 1)
            a_db.commit()
            assert _take(b_db, Recording, b) is None
        row = _row(c, rid)
        assert (row.status, row.job_attempts) == ("processing", attempts + 1)


def test_a_job_that_keeps_failing_ends_failed_with_its_reason(settings_factory, sample_files, monkeypatch):
    settings = settings_factory(broker_url=NO_REDIS, rate_limit_storage="memory://", job_max_attempts=2)
    with QueueApp(settings, _stub_broker(settings)) as c:
        sid = new_session(c)
        calls = _counting(monkeypatch, fail=RuntimeError("disk on fire"))
        rec = wait_for(c, upload(c, sid, sample_files["walking"], "trial").json()["id"], timeout_s=30)
        assert rec["status"] == "failed", rec
        assert "RuntimeError: disk on fire" in rec["error"] and "tried 2 times" in rec["error"]
        assert len(calls) == 2


def test_bad_input_fails_at_once(settings_factory, sample_files, monkeypatch):
    settings = settings_factory(broker_url=NO_REDIS, rate_limit_storage="memory://")
    with QueueApp(settings, _stub_broker(settings)) as c:
        sid = new_session(c)
        calls = _counting(monkeypatch, fail=InputError("the thigh column is missing"))
        rec = wait_for(c, upload(c, sid, sample_files["walking"], "trial").json()["id"])
        assert rec["status"] == "failed" and "thigh column is missing" in rec["error"]
        assert len(calls) == 1


def test_a_job_whose_workers_died_each_time_is_failed_by_the_next_claim(settings_factory, sample_files):
    settings = settings_factory(broker_url=NO_REDIS, rate_limit_storage="memory://", job_max_attempts=2)
    with QueueApp(settings, _stub_broker(settings)) as c:
        sid = calibrated_session(c, sample_files)
        rid = wait_for(c, upload(c, sid, sample_files["walking"], "trial").json()["id"])["id"]
        with session_scope(c.app.state.sessionmaker) as db:  # as after two kill -9 of its worker mid-job
            rec = db.get(Recording, rid)
            rec.status, rec.job_attempts, rec.job_generation = "processing", 2, rec.job_generation + 1
            rec.result_method = None  # no previous result to keep
        c.app.state.jobs.submit(rid)
        rec = wait_for(c, rid)
        assert rec["status"] == "failed" and "stopped 2 times before it finished" in rec["error"]


def test_a_starting_worker_enqueues_no_job_another_worker_is_running(settings_factory, sample_files):
    """Its start-up resume takes what is queued and what is processing with no progress for a long
    while (its worker gone), not a job whose progress is fresh (another worker's, running)."""
    settings = settings_factory(broker_url=NO_REDIS, rate_limit_storage="memory://")
    with QueueApp(settings, _stub_broker(settings)) as c:
        sid = new_session(c)
        rids = [wait_for(c, upload(c, sid, sample_files["walking"], "trial").json()["id"])["id"] for _ in range(3)]
        assert c.app.state.jobs.wait_idle(30)
        c.app.state.jobs.actors.serve(None)  # nothing runs what resume sends: the rows stay as set here
        stale = models.utcnow() - dt.timedelta(seconds=job_queue.stale_after_s(settings) + 60)
        with session_scope(c.app.state.sessionmaker) as db:
            for rid, status, at in zip(rids, ("queued", "processing", "processing"),
                                       (models.utcnow(), stale, models.utcnow())):
                db.execute(update(Recording).where(Recording.id == rid).values(status=status, updated_at=at))
        assert c.app.state.jobs.resume_unfinished() == rids[:2]


def test_the_in_process_runner_retries_unexpected_errors_a_bounded_number_of_times(settings_factory, sample_files,
                                                                                  monkeypatch):
    with TestClient(create_app(settings_factory(job_max_attempts=2))) as c:
        signed_in(c)
        sid = new_session(c)
        calls = _counting(monkeypatch, fail=RuntimeError("flaky disk"))
        rec = wait_for(c, upload(c, sid, sample_files["walking"], "trial").json()["id"], timeout_s=30)
        assert c.app.state.jobs.wait_idle(30)
        assert rec["status"] == "failed" and "tried 2 times" in rec["error"] and len(calls) == 2


# ----------------------------------------------------------------- real Redis
def test_an_upload_goes_through_redis(settings_factory, sample_files, redis_namespace):
    settings = settings_factory(broker_url=REDIS_URL, broker_namespace=redis_namespace, worker_heartbeat_s=2.0)
    with QueueApp(settings, job_queue.redis_broker(settings, min_backoff_ms=20)) as c:
        sid = calibrated_session(c, sample_files)
        rec = wait_for(c, upload(c, sid, sample_files["walking"], "trial", motion="walking").json()["id"])
        assert rec["status"] == "done", rec
        assert c.get(f"/api/recordings/{rec['id']}/knee-angle").json()["n_total"] == 1200


def test_a_busy_worker_keeps_its_job(settings_factory, sample_files, redis_namespace, monkeypatch):
    """A job four times longer than the heartbeat timeout is not handed to an idle second worker:
    the busy worker's heartbeats go on (its delay-queue consumer polls) while its job runs."""
    heartbeat_s = 1.0
    settings = settings_factory(broker_url=REDIS_URL, broker_namespace=redis_namespace,
                                worker_heartbeat_s=heartbeat_s)
    calls, real = [], processing.run_job

    def slow(job, progress):
        calls.append(job.method)
        t_end = time.monotonic() + 4 * heartbeat_s
        while time.monotonic() < t_end:
            progress(0.5)
            time.sleep(0.05)
        return real(job, progress)

    with QueueApp(settings, job_queue.redis_broker(settings), poll_ms=job_queue.poll_ms(settings)) as c:
        sid = calibrated_session(c, sample_files)
        state = c.app.state
        other_runner = job_queue.DramatiqJobRunner(settings, state.sessionmaker,
                                                   broker=job_queue.redis_broker(settings))
        other = job_queue.QueueWorker(other_runner.actors, JobWork(state.sessionmaker, state.store, other_runner.submit,
                                                                   threading.Event(), 3),
                                      threads=1, poll_ms_=job_queue.poll_ms(settings))
        other.start()
        try:
            monkeypatch.setattr(processing, "run_job", slow)
            rid = upload(c, sid, sample_files["walking"], "trial", motion="walking").json()["id"]
            rec = wait_for(c, rid, timeout_s=60)
        finally:
            other.stop(timeout_s=10)
        assert rec["status"] == "done" and calls == ["fusion"]
        assert _row(c, rid).job_attempts == 1
