"""Processing jobs on Dramatiq over Redis (``Settings.broker_url``): the web process only enqueues
(:class:`DramatiqJobRunner`); ``kneetrack worker`` processes run the actors, whose bodies are
job_work.py's (the same as the in-process runner's).

Delivery is at least once. A message is acked only after its actor returned; a worker killed
mid-job leaves its unacked messages in Redis, and the broker's maintenance moves them back to the
queue once the worker has sent no heartbeat for ``worker_heartbeat_s`` (dramatiq's
brokers/redis/dispatch.lua). Every broker command is a heartbeat; a busy worker keeps sending
them through its delay-queue consumer, which polls every ``poll_ms`` however busy the main
queue's is. Maintenance runs on every command here (dramatiq's default: one in a thousand), so a
dead worker's job is requeued by the next poll of any live worker after the heartbeat timeout.
Running twice is harmless: claims are counted and the newest writes (job_work.py). A worker that
starts enqueues what is queued, or processing with no progress written for ``stale_after_s`` (its
messages may have been lost with a Redis that restarted empty), not a job another worker is running.
"""

from __future__ import annotations

import datetime as dt
import logging
import time

import dramatiq
from dramatiq.brokers.redis import MAINTENANCE_SCALE, RedisBroker
from dramatiq.middleware import Retries
from sqlalchemy import and_, func, or_, select
from sqlalchemy.orm import Session as DbSession
from sqlalchemy.orm import sessionmaker

from kneetrack.service.db import session_scope
from kneetrack.service.job_work import PENDING, JobCancelled, JobWork
from kneetrack.service.models import MethodResult, Recording, utcnow
from kneetrack.service.settings import Settings
from kneetrack.vocab import JobStatus

log = logging.getLogger("kneetrack.service.job_queue")
QUEUE = "kneetrack-jobs"
_MIN_BACKOFF_MS = 1000
_MAX_BACKOFF_MS = 60_000
_WAIT_IDLE_POLL_S = 0.1


def poll_ms(settings: Settings) -> int:
    """How often an idle worker asks Redis for work (each ask is also its heartbeat): a fifth of
    the heartbeat timeout, at most a second."""
    return int(min(1000.0, max(50.0, settings.worker_heartbeat_s * 1000.0 / 5)))


def redis_broker(settings: Settings, *, min_backoff_ms: int = _MIN_BACKOFF_MS) -> RedisBroker:
    """The broker of ``settings.broker_url`` with kneetrack's middleware: Retries only (no time limit:
    a long recording takes as long as it takes; no age limit: a queued job never expires)."""
    return RedisBroker(url=settings.broker_url, namespace=f"{settings.broker_namespace}:dramatiq",
                       heartbeat_timeout=int(settings.worker_heartbeat_s * 1000),
                       maintenance_chance=MAINTENANCE_SCALE,
                       middleware=[retries(settings, min_backoff_ms)])


def retries(settings: Settings, min_backoff_ms: int = _MIN_BACKOFF_MS) -> Retries:
    """Dramatiq's retries of an actor that raised (job_work.RetryLater, or the database being
    unreachable), bounded; job_work counts the attempts that matter in the database, since a worker
    killed with -9 raises nothing."""
    return Retries(max_retries=settings.job_max_attempts, min_backoff=min_backoff_ms, max_backoff=_MAX_BACKOFF_MS)


class JobActors:
    """The two actors on one broker. Sending needs nothing else; running needs :meth:`serve` first
    (a worker process): the job bodies it runs."""

    def __init__(self, broker: dramatiq.Broker):
        self.broker = broker
        self.work: JobWork | None = None
        self.process = dramatiq.actor(self._process, broker=broker, actor_name="kneetrack_process",
                                      queue_name=QUEUE)
        self.compare = dramatiq.actor(self._compare, broker=broker, actor_name="kneetrack_compare",
                                      queue_name=QUEUE)
        self.report = dramatiq.actor(self._report, broker=broker, actor_name="kneetrack_report",
                                     queue_name=QUEUE)

    def serve(self, work: JobWork) -> None:
        self.work = work

    def send(self, recording_id: int) -> None:
        self.process.send(int(recording_id))

    def send_method(self, recording_id: int, generation: int, method: str) -> None:
        self.compare.send(int(recording_id), int(generation), str(method))

    def send_report(self, session_id: int, fingerprint: str) -> None:
        self.report.send(int(session_id), str(fingerprint))

    def _report(self, session_id: int, fingerprint: str) -> None:
        self._work().report(session_id, fingerprint)  # never raises: a failure is kept as the report's state

    def _process(self, recording_id: int) -> None:
        try:
            self._work().process(recording_id)
        except JobCancelled:  # the worker is stopping: the row is queued, so is a new message
            self.send(recording_id)

    def _compare(self, recording_id: int, generation: int, method: str) -> None:
        try:
            self._work().compare(recording_id, generation, method)
        except JobCancelled:
            self.send_method(recording_id, generation, method)

    def _work(self) -> JobWork:
        if self.work is None:
            raise RuntimeError("this process only sends jobs: run `kneetrack worker` to process them")
        return self.work


class DramatiqJobRunner:
    """The job runner of a process that only enqueues (the web process); ``kneetrack worker``
    (cli/worker.py) runs the jobs and calls :meth:`resume_unfinished` when it starts."""

    def __init__(self, settings: Settings, factory: sessionmaker[DbSession], broker: dramatiq.Broker | None = None):
        self.settings, self.factory = settings, factory
        self.actors = JobActors(broker if broker is not None else redis_broker(settings))
        self.broker = self.actors.broker

    def submit(self, recording_id: int) -> None:
        self.actors.send(recording_id)

    def submit_method(self, recording_id: int, generation: int, method: str) -> None:
        self.actors.send_method(recording_id, generation, method)

    def submit_report(self, session_id: int, fingerprint: str) -> None:
        self.actors.send_report(session_id, fingerprint)

    def resume_unfinished(self) -> list[int]:
        """Enqueue every recording and comparison left queued, or processing with no progress for
        :func:`stale_after_s` (its worker is gone; a killed worker's message also comes back from the
        broker, and whichever claim is newer writes the result). A job another worker is running is
        left to it. Returns the recordings' ids."""
        ids, comparisons = unclaimed_jobs(self.factory, utcnow() - dt.timedelta(seconds=stale_after_s(self.settings)))
        for rid in ids:
            self.submit(rid)
        for args in comparisons:
            self.submit_method(*args)
        if ids or comparisons:
            log.info("enqueued %d unfinished recording(s) and %d comparison(s) again", len(ids), len(comparisons))
        return ids

    def wait_idle(self, timeout_s: float = 60.0) -> bool:
        """Poll the database until no recording or comparison is queued or processing."""
        deadline = time.monotonic() + timeout_s
        while True:
            if pending_count(self.factory) == 0:
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(_WAIT_IDLE_POLL_S)

    def shutdown(self, timeout_s: float = 10.0) -> None:
        self.broker.close()


def stale_after_s(settings: Settings) -> float:
    """A job ``processing`` with no progress written for this long has no worker left on it (a running
    job writes its progress every few seconds at most)."""
    return max(300.0, 30.0 * settings.worker_heartbeat_s)


def unclaimed_jobs(factory: sessionmaker[DbSession], stale_before: dt.datetime
                   ) -> tuple[list[int], list[tuple[int, int, str]]]:
    """The recordings and comparisons (recording id, generation, method) queued, or processing but not
    updated since ``stale_before``; oldest first."""
    def unclaimed(model):
        return or_(model.status == JobStatus.QUEUED,
                   and_(model.status == JobStatus.PROCESSING, model.updated_at < stale_before))

    with session_scope(factory) as db:
        ids = list(db.scalars(select(Recording.id).where(unclaimed(Recording)).order_by(Recording.id)))
        methods = db.execute(select(MethodResult.recording_id, MethodResult.job_generation, MethodResult.method)
                             .where(unclaimed(MethodResult)).order_by(MethodResult.id)).all()
        return ids, [(int(r), int(g), str(m)) for r, g, m in methods]


def pending_count(factory: sessionmaker[DbSession]) -> int:
    with session_scope(factory) as db:
        return sum(db.scalar(select(func.count()).select_from(m).where(m.status.in_(PENDING))) or 0
                   for m in (Recording, MethodResult))


class QueueWorker:
    """Dramatiq worker threads in this process serving ``actors`` (``kneetrack worker``, tests)."""

    def __init__(self, actors: JobActors, work: JobWork, threads: int, poll_ms_: int):
        actors.serve(work)
        self.work = work
        self.worker = dramatiq.Worker(actors.broker, worker_threads=threads, worker_timeout=poll_ms_)
        # one message per thread: a second one fetched early would wait behind a long job on this worker
        # instead of going to an idle one
        self.worker.queue_prefetch = threads

    def start(self) -> None:
        self.worker.start()

    def stop(self, timeout_s: float = 30.0) -> None:
        """Running jobs stop at their next progress report (their rows queued, new messages sent)."""
        self.work.stopping.set()
        self.worker.stop(timeout=int(timeout_s * 1000))
