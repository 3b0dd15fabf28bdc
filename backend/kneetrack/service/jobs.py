"""Background processing behind one interface, :class:`JobRunner`: the laptop default runs jobs in
a thread pool of this process (:class:`ThreadJobRunner`, never on the event loop); with
``Settings.broker_url`` set they go to ``kneetrack worker`` processes through Dramatiq
(job_queue.py). Either way the job bodies are job_work.py's, and progress and results are written
to the database, so any request (or a restarted server, or another process) sees them.

Rules:
* A job claims a recording in state ``queued``/``processing`` and the generation
  it had then; every (re)queue bumps ``job_generation``, and a job whose
  generation is stale discards its result (a newer request is pending).
* On startup every ``queued``/``processing`` recording is queued again, so a
  restart (or a kill) loses nothing. On shutdown running jobs stop at their next
  progress report and are left ``queued``. A job is tried at most ``job_max_attempts``
  times (job_work.py), counted in the database.
* ``still``/``aa``: after the file is read, the session's newest still + AA pair
  is calibrated; on success the calibration is accepted and every trial of the
  session processed with another calibration (or none) is queued again —
  a trial uploaded before the calibration is processed calibration-free at once
  and *reprocessed* when the calibration arrives (session_calibration.py).
* A method comparison (``GET .../knee-angle?method=``) is a job of its own, a function of
  (recording id, generation, method): it computes the angle of that generation of the
  recording with the other method into a MethodResult and its FileStore file; a result for
  an older generation is discarded.
"""

from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import wait as wait_futures
from typing import Protocol

from sqlalchemy import select
from sqlalchemy.orm import Session as DbSession
from sqlalchemy.orm import sessionmaker

from kneetrack.service.db import session_scope
from kneetrack.service.job_work import PENDING, JobCancelled, JobWork, RetryLater
from kneetrack.service.models import MethodResult, Recording
from kneetrack.service.settings import Settings
from kneetrack.service.storage import FileStore
from kneetrack.vocab import JobStatus

log = logging.getLogger("kneetrack.service.jobs")
_RETRY_DELAY_S = 1.0  # the in-process runner's wait before an unexpected error's next attempt, times the attempt

__all__ = ["JobCancelled", "JobRunner", "ThreadJobRunner", "make_job_runner", "pending_jobs"]


class JobRunner(Protocol):
    """What routes, uploads, the live hooks and the demo loader need of a job runner."""

    def submit(self, recording_id: int) -> None:
        """Process the recording (its current generation)."""

    def submit_method(self, recording_id: int, generation: int, method: str) -> None:
        """Compute generation ``generation`` of the recording with ``method`` (its MethodResult row
        must be queued)."""

    def submit_report(self, session_id: int, fingerprint: str) -> None:
        """Render the session's report (as it is at ``fingerprint``: report/content.py)."""

    def resume_unfinished(self) -> list[int]:
        """Queue again what was left queued or processing; returns the recordings' ids."""

    def wait_idle(self, timeout_s: float = 60.0) -> bool:
        """Block until no job is queued or running (tests, the demo loader); False on timeout."""

    def shutdown(self, timeout_s: float = 10.0) -> None:
        """Stop (running jobs of this process stop at their next progress report, left queued)."""


def make_job_runner(settings: Settings, factory: sessionmaker[DbSession], store: FileStore) -> JobRunner:
    """The thread pool of this process, or (``settings.broker_url`` set) the Dramatiq queue that
    ``kneetrack worker`` processes serve; this process then only enqueues."""
    if settings.broker_url:
        from kneetrack.service.job_queue import DramatiqJobRunner

        return DramatiqJobRunner(settings, factory)
    return ThreadJobRunner(factory, store, workers=settings.workers, max_attempts=settings.job_max_attempts)


def pending_jobs(factory: sessionmaker[DbSession], *, mark_queued: bool
                 ) -> tuple[list[int], list[tuple[int, int, str]]]:
    """The recordings and the method comparisons (recording id, generation, method) left queued or
    processing, oldest first; with ``mark_queued`` their rows say ``queued`` again."""
    with session_scope(factory) as db:
        recs = db.scalars(select(Recording).where(Recording.status.in_(PENDING)).order_by(Recording.id)).all()
        methods = db.scalars(select(MethodResult).where(MethodResult.status.in_(PENDING))
                             .order_by(MethodResult.id)).all()
        if mark_queued:
            for row in (*recs, *methods):
                row.status = JobStatus.QUEUED
        return [r.id for r in recs], [(m.recording_id, m.job_generation, m.method) for m in methods]


class ThreadJobRunner:
    """The laptop default: a small thread pool in this process running job_work's bodies."""

    def __init__(self, factory: sessionmaker[DbSession], store: FileStore, workers: int = 1, max_attempts: int = 3):
        self.factory = factory
        self.store = store
        self._executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="kneetrack-job")
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._futures: set[Future] = set()
        self._waiting: set[tuple] = set()  # submitted, not started: no need to submit twice
        self._retries: set[threading.Timer] = set()
        self.work = JobWork(factory, store, self.submit, self._stopping, max_attempts)

    # ----------------------------------------------------------- public API
    def submit(self, recording_id: int) -> None:
        self._submit(("recording", recording_id), self.work.process, recording_id)

    def submit_method(self, recording_id: int, generation: int, method: str) -> None:
        self._submit(("method", recording_id, generation, method), self.work.compare, recording_id, generation,
                     method)

    def submit_report(self, session_id: int, fingerprint: str) -> None:
        self._submit(("report", session_id, fingerprint), self.work.report, session_id, fingerprint)

    def _submit(self, key: tuple, fn, *args) -> None:
        with self._lock:
            if self._stopping.is_set() or key in self._waiting:
                return
            self._waiting.add(key)
            fut = self._executor.submit(self._run, key, fn, *args)
            self._futures.add(fut)
            fut.add_done_callback(self._futures.discard)

    def resume_unfinished(self) -> list[int]:
        """Queue again what a previous server left queued or processing (recordings, then method
        comparisons); returns the recordings' ids."""
        ids, comparisons = pending_jobs(self.factory, mark_queued=True)
        for rid in ids:
            self.submit(rid)
        for args in comparisons:
            self.submit_method(*args)
        if ids:
            log.info("resuming %d unfinished recording(s): %s", len(ids), ids)
        return ids

    def wait_idle(self, timeout_s: float = 60.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                pending = list(self._futures)
                retrying = bool(self._retries)
            if not pending and not retrying:
                return True
            if pending:
                wait_futures(pending, timeout=max(0.0, deadline - time.monotonic()))
            else:
                time.sleep(0.05)
        return False

    def shutdown(self, timeout_s: float = 10.0) -> None:
        self._stopping.set()
        with self._lock:
            pending = list(self._futures)
            for timer in self._retries:
                timer.cancel()  # its row stays queued: the next start resumes it
            self._retries.clear()
        self._executor.shutdown(wait=False, cancel_futures=True)
        wait_futures(pending, timeout=timeout_s)

    # ------------------------------------------------------------ internals
    def _run(self, key: tuple, fn, *args) -> None:
        with self._lock:
            self._waiting.discard(key)
        if self._stopping.is_set():
            return
        try:
            fn(*args)
        except JobCancelled:
            log.info("%s: stopped by shutdown, left queued", key)
        except RetryLater as retry:
            self._retry_later(_RETRY_DELAY_S * retry.attempt, key, fn, *args)
        except Exception:  # never let a job kill the pool; the recording says what happened
            log.exception("%s: unexpected error in the job runner", key)

    def _retry_later(self, delay_s: float, key: tuple, fn, *args) -> None:
        def again() -> None:
            with self._lock:
                self._retries.discard(timer)
            self._submit(key, fn, *args)

        timer = threading.Timer(delay_s, again)
        timer.daemon = True
        with self._lock:
            if self._stopping.is_set():
                return
            self._retries.add(timer)
        timer.start()
