"""Background processing. Jobs run in a thread pool (never on the event loop);
their progress and results are written to the database, so any request (or a
restarted server) sees them.

Rules:
* A job claims a recording in state ``queued``/``processing`` and the generation
  it had then; every (re)queue bumps ``job_generation``, and a job whose
  generation is stale discards its result (a newer request is pending).
* On startup every ``queued``/``processing`` recording is queued again, so a
  restart (or a kill) loses nothing. On shutdown running jobs stop at their next
  progress report and are left ``queued``.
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
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import wait as wait_futures
from pathlib import Path

import numpy as np
from sqlalchemy import select, update
from sqlalchemy.orm import Session as DbSession
from sqlalchemy.orm import sessionmaker

from kneetrack.errors import CalibrationError, KneetrackError
from kneetrack.service import processing, session_calibration
from kneetrack.service.db import session_scope
from kneetrack.service.job_inputs import job_input, load_reference, mark_queued, reference_file, trial_calibration
from kneetrack.service.messages import coach_message
from kneetrack.service.models import MethodResult, Recording, utcnow
from kneetrack.service.storage import FileStore
from kneetrack.vocab import JobStatus, Role

log = logging.getLogger("kneetrack.service.jobs")
_PROGRESS_MIN_INTERVAL_S = 0.25
_PENDING = (JobStatus.QUEUED, JobStatus.PROCESSING)


class JobCancelled(Exception):
    """Raised inside a job when the server shuts down."""


class JobRunner:
    """A small thread pool plus the bookkeeping around :func:`processing.run_job`."""

    def __init__(self, factory: sessionmaker[DbSession], store: FileStore, workers: int = 1):
        self.factory = factory
        self.store = store
        self._executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="kneetrack-job")
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._futures: set[Future] = set()
        self._waiting: set[tuple] = set()  # submitted, not started: no need to submit twice

    # ----------------------------------------------------------- public API
    def submit(self, recording_id: int) -> None:
        """Process the recording (its current generation)."""
        self._submit(("recording", recording_id), self._process, recording_id)

    def submit_method(self, recording_id: int, generation: int, method: str) -> None:
        """Compute generation ``generation`` of the recording with ``method`` (its MethodResult row
        must be queued)."""
        self._submit(("method", recording_id, generation, method), self._compare, recording_id, generation, method)

    def _submit(self, key: tuple, fn: Callable[..., None], *args) -> None:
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
        with session_scope(self.factory) as db:
            recs = db.scalars(select(Recording).where(Recording.status.in_(_PENDING))
                              .order_by(Recording.id)).all()
            methods = db.scalars(select(MethodResult).where(MethodResult.status.in_(_PENDING))
                                 .order_by(MethodResult.id)).all()
            for row in (*recs, *methods):
                row.status = JobStatus.QUEUED
            ids = [r.id for r in recs]
            comparisons = [(m.recording_id, m.job_generation, m.method) for m in methods]
        for rid in ids:
            self.submit(rid)
        for args in comparisons:
            self.submit_method(*args)
        if ids:
            log.info("resuming %d unfinished recording(s): %s", len(ids), ids)
        return ids

    def wait_idle(self, timeout_s: float = 60.0) -> bool:
        """Block until no job is queued or running (tests, the demo loader)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                pending = list(self._futures)
            if not pending:
                return True
            wait_futures(pending, timeout=max(0.0, deadline - time.monotonic()))
        return False

    def shutdown(self, timeout_s: float = 10.0) -> None:
        self._stopping.set()
        with self._lock:
            pending = list(self._futures)
        self._executor.shutdown(wait=False, cancel_futures=True)
        wait_futures(pending, timeout=timeout_s)

    # ------------------------------------------------------------ internals
    def _run(self, key: tuple, fn: Callable[..., None], *args) -> None:
        with self._lock:
            self._waiting.discard(key)
        if self._stopping.is_set():
            return
        try:
            fn(*args)
        except JobCancelled:
            log.info("%s: stopped by shutdown, left queued", key)
        except Exception:  # never let a job kill the pool; the recording says what happened
            log.exception("%s: unexpected error in the job runner", key)

    def _claim(self, recording_id: int):
        with session_scope(self.factory) as db:
            rec = db.get(Recording, recording_id)
            if rec is None or rec.status not in _PENDING:
                return None
            rec.status, rec.progress_pct, rec.error = JobStatus.PROCESSING, 0.0, None
            cal = trial_calibration(rec)
            return rec.job_generation, rec.session.calibration_version, job_input(rec, self.store, cal)

    def _progress_writer(self, model: type[Recording] | type[MethodResult], *where) -> Callable[[float], None]:
        """A job's progress callback: writes progress_pct of the ``model`` row(s) ``where`` says, at
        most every 0.25 s; raises JobCancelled when the server stops."""
        last = [0.0, -1.0]

        def progress(frac: float) -> None:
            if self._stopping.is_set():
                raise JobCancelled()
            now, pct = time.monotonic(), round(100.0 * min(max(float(frac), 0.0), 1.0), 1)
            if now - last[0] < _PROGRESS_MIN_INTERVAL_S or pct <= last[1]:
                return
            last[0], last[1] = now, pct
            with session_scope(self.factory) as db:
                db.execute(update(model).where(*where).values(progress_pct=pct, updated_at=utcnow()))

        return progress

    def _process(self, recording_id: int) -> None:
        claimed = self._claim(recording_id)
        if claimed is None:
            return
        generation, cal_version, job = claimed
        try:
            out = processing.run_job(job, self._progress_writer(Recording, Recording.id == recording_id,
                                                                Recording.job_generation == generation))
        except JobCancelled:
            self._set_status(recording_id, generation, JobStatus.QUEUED, None)
            raise
        except KneetrackError as exc:
            self._fail(recording_id, generation, coach_message(str(exc), job.display_names()),
                       exc.quality if isinstance(exc, CalibrationError) else None)
            return
        except Exception as exc:
            if self._deleted(recording_id):  # its files went from under it
                log.info("recording %d was deleted while it was processed", recording_id)
                return
            log.exception("recording %d failed", recording_id)
            self._fail(recording_id, generation, _unexpected(exc, job))
            return
        used = cal_version if job.calibration is not None else None
        self._store_result(recording_id, generation, cal_version, used, out, _settings_of(job))

    # ---------------------------------------------------- method comparisons
    def _compare(self, recording_id: int, generation: int, method: str) -> None:
        """The angle of generation ``generation`` of the recording by ``method``, into its MethodResult."""
        job = self._claim_method(recording_id, generation, method)
        if job is None:
            return
        progress = self._progress_writer(MethodResult, MethodResult.recording_id == recording_id,
                                         MethodResult.method == method, MethodResult.job_generation == generation)
        try:
            out = processing.run_job(job, progress)
        except JobCancelled:
            self._finish_method(recording_id, generation, method, JobStatus.QUEUED)
            raise
        except KneetrackError as exc:
            self._finish_method(recording_id, generation, method, JobStatus.FAILED,
                                coach_message(str(exc), job.display_names()))
            return
        except Exception as exc:
            if self._deleted(recording_id):
                return
            log.exception("recording %d: the %s comparison failed", recording_id, method)
            self._finish_method(recording_id, generation, method, JobStatus.FAILED, _unexpected(exc, job))
            return
        self.store.save_method_angle(recording_id, method, generation, out.t_s, out.knee_flexion_deg)
        if not self._finish_method(recording_id, generation, method, JobStatus.DONE):
            self.store.discard_method_angle(recording_id, method, generation)  # superseded meanwhile
            if self._deleted(recording_id):
                self.store.remove_recording(recording_id)

    def _claim_method(self, recording_id: int, generation: int, method: str) -> processing.JobInput | None:
        with session_scope(self.factory) as db:
            row = _method_row(db, recording_id, generation, method)
            if row is None or row.status not in _PENDING:
                return None
            row.status, row.progress_pct, row.error = JobStatus.PROCESSING, 0.0, None
            rec = row.recording
            return job_input(rec, self.store, trial_calibration(rec), method=method)

    def _finish_method(self, recording_id: int, generation: int, method: str, status: JobStatus,
                       error: str | None = None) -> bool:
        """Record how the comparison ended; False if the row no longer belongs to ``generation``."""
        with session_scope(self.factory) as db:
            row = _method_row(db, recording_id, generation, method)
            if row is None:
                return False
            row.status, row.error = status, error
            row.progress_pct = 100.0 if status == JobStatus.DONE else 0.0
            return True

    # --------------------------------------------------------------- status
    def _deleted(self, recording_id: int) -> bool:
        """True if the recording was deleted (its job stops without a word and writes nothing)."""
        with session_scope(self.factory) as db:
            return db.get(Recording, recording_id) is None

    def _set_status(self, recording_id: int, generation: int, status: str, error: str | None) -> None:
        with session_scope(self.factory) as db:
            db.execute(update(Recording).where(Recording.id == recording_id,
                                               Recording.job_generation == generation)
                       .values(status=status, error=error, updated_at=utcnow()))

    def _fail(self, recording_id: int, generation: int, message: str, quality: dict | None = None) -> None:
        with session_scope(self.factory) as db:
            rec = db.get(Recording, recording_id)
            if rec is None or rec.job_generation != generation:
                return
            if self._keep_previous_result(rec, message):
                return
            rec.status, rec.error, rec.progress_pct = JobStatus.FAILED, message, 0.0
            if quality:
                rec.calibration_quality = processing.json_safe(quality)

    def _keep_previous_result(self, rec: Recording, message: str) -> bool:
        """A trial that has a result and whose reprocessing failed keeps that result, and the settings
        it was computed with; its warnings say what failed. False: nothing to keep."""
        previous = self.store.load_result_settings(rec.id)
        if Role(rec.role).is_calibration or rec.result_method is None or previous is None:
            return False
        rec.method, rec.format = previous["method"], previous["format"]
        rec.reader_options, rec.params = previous["reader_options"], previous["params"]
        rec.status, rec.progress_pct, rec.error = JobStatus.DONE, 100.0, None
        kept = [w for w in (rec.warnings or []) if not str(w).startswith(_KEPT)]
        rec.warnings = [f"{_KEPT}: {message}", *kept]
        return True

    def _store_result(self, recording_id: int, generation: int, cal_version: int, cal_version_used: int | None,
                      out: processing.JobOutput, settings: dict) -> None:
        self.store.clear_method_angles(recording_id)  # per-method comparisons of the previous result
        self.store.save_angle(recording_id, out.t_s, out.knee_flexion_deg)
        self.store.save_strides(recording_id, out.strides)
        self.store.save_result_settings(recording_id, settings)
        requeue_self = False
        with session_scope(self.factory) as db:
            rec = db.get(Recording, recording_id)
            if rec is None:  # deleted while it ran: what was just written goes too
                self.store.remove_recording(recording_id)
                return
            if rec.job_generation != generation:
                return  # superseded by a newer request, which is queued
            rec.parsed = True
            rec.summary, rec.health, rec.conversion = out.summary, out.health, out.conversion
            rec.warnings = [coach_message(w, self._names(rec)) for w in out.warnings]
            rec.result_method = out.method
            role, session_id = Role(rec.role), rec.session_id
            if not role.is_calibration:
                rec.calibration_quality = out.calibration_quality
            if role != Role.CONTINUOUS:
                rec.calibration_version_used = cal_version_used
            rec.reference_metrics = self._reference_metrics(rec, out)
            if role.is_calibration:  # done only once the session's calibration is settled
                rec.progress_pct, rec.error = 95.0, None
            else:
                rec.status, rec.progress_pct, rec.error = JobStatus.DONE, 100.0, None
            if role == Role.TRIAL and rec.session.calibration_version != cal_version:
                mark_queued(rec)  # the calibration changed while this trial ran
                requeue_self = True
        if requeue_self:
            self.submit(recording_id)
        if role.is_calibration:
            try:
                self.refresh_calibration(session_id, trigger_id=recording_id)
            finally:
                with session_scope(self.factory) as db:
                    db.execute(update(Recording).where(Recording.id == recording_id,
                                                       Recording.job_generation == generation,
                                                       Recording.status == JobStatus.PROCESSING)
                               .values(status=JobStatus.DONE, progress_pct=100.0, updated_at=utcnow()))

    def _names(self, rec: Recording) -> dict[Path, str]:
        """Stored path -> the name each of the recording's files was uploaded as."""
        return {self.store.abspath(f.rel_path): f.name for f in rec.files}

    def _reference_metrics(self, rec: Recording, out: processing.JobOutput) -> dict | None:
        path = reference_file(rec, self.store)
        if path is None or not np.isfinite(out.knee_flexion_deg).any():
            return None
        try:
            t_ref, ref = load_reference(rec, path)
            return processing.reference_metrics(out.t_s, out.knee_flexion_deg, t_ref, ref)
        except Exception as exc:  # keep the angle; say why the comparison is missing
            rec.warnings = list(rec.warnings or []) + [
                coach_message(f"Reference comparison failed: {exc}", self._names(rec))]
            return None

    # ----------------------------------------------------------- calibration
    def refresh_calibration(self, session_id: int, trigger_id: int | None = None) -> None:
        """Calibrate the session from its newest readable still + AA pair (if both exist)."""
        session_calibration.refresh(self.factory, self.store, self.submit, session_id, trigger_id)


def _method_row(db: DbSession, recording_id: int, generation: int, method: str) -> MethodResult | None:
    """The recording's MethodResult for ``method`` if it is for ``generation`` of a recording that is
    still at that generation."""
    row = db.scalars(select(MethodResult).where(MethodResult.recording_id == recording_id,
                                                MethodResult.method == method)).first()
    if row is None or row.job_generation != generation or row.recording.job_generation != generation:
        return None
    return row


_KEPT = "Reprocessing failed, so the previous result is kept"


def _settings_of(job: processing.JobInput) -> dict:
    return {"method": job.method, "format": job.format, "reader_options": dict(job.reader_options),
            "params": dict(job.params)}


def _unexpected(exc: Exception, job: processing.JobInput) -> str:
    return coach_message(
        f"Processing failed unexpectedly ({type(exc).__name__}: {exc}). The uploaded files are "
        "kept; reprocess the recording once the problem is fixed.", job.display_names())
