"""The job bodies, run by either job runner (jobs.py: threads in this process; job_queue.py:
``kneetrack worker`` processes through Dramatiq): claim a recording (or a method comparison),
process it, write the result, count the attempt. No threads and no broker here.

Rules (the module doc of jobs.py has the rest):
* A claim is (generation, attempt): every (re)queue bumps ``job_generation`` and resets
  ``job_attempts``; every claim increments ``job_attempts``. A job writes its result only while
  the row is still at the generation *and* the attempt it claimed, so a job delivered twice (a
  worker thought dead, a resume at start-up) writes its result once: the newest claim wins, and a
  finished generation is never claimed again.
* Bad input (KneetrackError) fails at once. Any other error is retried (``RetryLater``) until
  ``max_attempts`` claims were made; then the row is ``failed`` with the reason. A claim that
  finds the attempts used up (its workers were killed mid-job each time) fails it too.
* ``JobCancelled`` (the runner is stopping): the row is left ``queued``, the attempt not counted.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session as DbSession
from sqlalchemy.orm import sessionmaker

from kneetrack.errors import CalibrationError, KneetrackError, SensorChoiceError
from kneetrack.service import bilateral_results, bouts_results, processing, session_calibration
from kneetrack.service.db import session_scope
from kneetrack.service.job_inputs import job_input, load_reference, mark_queued, reference_file, trial_calibration
from kneetrack.service.messages import coach_message, sensor_choice_message
from kneetrack.service.models import MethodResult, Recording, utcnow
from kneetrack.service.storage import FileStore
from kneetrack.vocab import JobStatus, Role

log = logging.getLogger("kneetrack.service.jobs")
_PROGRESS_MIN_INTERVAL_S = 0.25
PENDING = (JobStatus.QUEUED, JobStatus.PROCESSING)
_CLAIM_TRIES = 5  # claims of one job racing each other (each loser reads the row again)


class JobCancelled(Exception):
    """Raised inside a job when its runner stops."""


class RetryLater(Exception):
    """An unexpected error with attempts left: the row is queued again; the runner runs it again later."""

    def __init__(self, message: str, attempt: int):
        super().__init__(message)
        self.attempt = attempt


@dataclass(frozen=True)
class Claim:
    generation: int
    attempt: int


class JobWork:
    """What a job does, given the database, the files, how to queue a recording again (``submit``),
    when to stop (``stopping``) and how many claims a job gets (``max_attempts``)."""

    def __init__(self, factory: sessionmaker[DbSession], store: FileStore, submit: Callable[[int], None],
                 stopping: threading.Event, max_attempts: int = 3):
        self.factory, self.store, self.submit = factory, store, submit
        self.stopping, self.max_attempts = stopping, max_attempts

    # ----------------------------------------------------------- recordings
    def process(self, recording_id: int) -> None:
        """Process the recording at its current generation (nothing if it is not pending)."""
        claimed = self._claim(recording_id)
        if claimed is None:
            return
        claim, cal_version, job = claimed
        where = (Recording.id == recording_id, *_current(Recording, claim))
        try:
            out = processing.run_job(job, self._progress_writer(Recording, *where))
        except JobCancelled:
            self._release(Recording, where)
            raise
        except SensorChoiceError as exc:  # the coach picks the sensors: the dashboard offers the labels
            self._fail(recording_id, claim, sensor_choice_message(exc),
                       conversion={"sensor_labels": exc.sensor_labels, "format": exc.file_format})
            return
        except KneetrackError as exc:
            self._fail(recording_id, claim, coach_message(str(exc), job.display_names()),
                       exc.quality if isinstance(exc, CalibrationError) else None)
            return
        except Exception as exc:
            if self._deleted(recording_id):  # its files went from under it
                log.info("recording %d was deleted while it was processed", recording_id)
                return
            log.exception("recording %d failed (attempt %d of %d)", recording_id, claim.attempt, self.max_attempts)
            self._retry_or_fail(Recording, where, claim, _unexpected(exc, job),
                                lambda msg: self._fail(recording_id, claim, msg))
            return
        used = cal_version if job.calibration is not None else None
        self._store_result(recording_id, claim, cal_version, used, out, _settings_of(job))

    def _claim(self, recording_id: int) -> tuple[Claim, int, processing.JobInput] | None:
        for _ in range(_CLAIM_TRIES):
            with session_scope(self.factory) as db:
                rec = db.get(Recording, recording_id)
                if rec is None or rec.status not in PENDING:
                    return None
                if (rec.job_attempts or 0) >= self.max_attempts:
                    exhausted = Claim(rec.job_generation, rec.job_attempts)
                    break
                claim = _take(db, Recording, rec)
                if claim is None:  # another claim came in between: read the row again
                    continue
                return claim, rec.session.calibration_version, job_input(rec, self.store, trial_calibration(rec))
        else:
            return None
        self._fail(recording_id, exhausted, _stopped_message(exhausted.attempt))
        return None

    # ---------------------------------------------------------- reports
    def report(self, session_id: int, fingerprint: str) -> None:
        """Render the session's report (report/jobs.py: its state is kept beside the PDF)."""
        from kneetrack.service.report import jobs as report_jobs

        report_jobs.build(self.factory, self.store, session_id, fingerprint)

    # ---------------------------------------------------- method comparisons
    def compare(self, recording_id: int, generation: int, method: str) -> None:
        """The angle of generation ``generation`` of the recording by ``method``, into its MethodResult."""
        claimed = self._claim_method(recording_id, generation, method)
        if claimed is None:
            return
        claim, job = claimed
        where = (MethodResult.recording_id == recording_id, MethodResult.method == method,
                 *_current(MethodResult, claim))
        try:
            out = processing.run_job(job, self._progress_writer(MethodResult, *where))
        except JobCancelled:
            self._release(MethodResult, where)
            raise
        except KneetrackError as exc:
            self._finish_method(recording_id, claim, method, JobStatus.FAILED,
                                coach_message(str(exc), job.display_names()))
            return
        except Exception as exc:
            if self._deleted(recording_id):
                return
            log.exception("recording %d: the %s comparison failed (attempt %d)", recording_id, method, claim.attempt)
            self._retry_or_fail(MethodResult, where, claim, _unexpected(exc, job), lambda msg: self._finish_method(
                recording_id, claim, method, JobStatus.FAILED, msg))
            return
        self.store.save_method_angle(recording_id, method, generation, out.t_s, out.knee_flexion_deg)
        if not self._finish_method(recording_id, claim, method, JobStatus.DONE):
            if self._method_generation_gone(recording_id, generation, method):
                self.store.discard_method_angle(recording_id, method, generation)  # superseded meanwhile
            if self._deleted(recording_id):
                self.store.remove_recording(recording_id)

    def _claim_method(self, recording_id: int, generation: int, method: str
                      ) -> tuple[Claim, processing.JobInput] | None:
        for _ in range(_CLAIM_TRIES):
            with session_scope(self.factory) as db:
                row = _method_row(db, recording_id, generation, method)
                if row is None or row.status not in PENDING:
                    return None
                if (row.job_attempts or 0) >= self.max_attempts:
                    row.status, row.progress_pct = JobStatus.FAILED, 0.0
                    row.error = _stopped_message(row.job_attempts)
                    return None
                claim = _take(db, MethodResult, row)
                if claim is not None:
                    rec = row.recording
                    return claim, job_input(rec, self.store, trial_calibration(rec), method=method)
        return None

    def _finish_method(self, recording_id: int, claim: Claim, method: str, status: JobStatus,
                       error: str | None = None) -> bool:
        """Record how the comparison ended; False if the row is no longer this claim's."""
        with session_scope(self.factory) as db:
            row = _method_row(db, recording_id, claim.generation, method)
            if row is None or row.job_attempts != claim.attempt:
                return False
            row.status, row.error = status, error
            row.progress_pct = 100.0 if status == JobStatus.DONE else 0.0
            return True

    def _method_generation_gone(self, recording_id: int, generation: int, method: str) -> bool:
        with session_scope(self.factory) as db:
            return _method_row(db, recording_id, generation, method) is None

    # ----------------------------------------------------- attempts, status
    def _progress_writer(self, model: type[Recording] | type[MethodResult], *where) -> Callable[[float], None]:
        """A job's progress callback: writes progress_pct of the ``model`` row(s) ``where`` says, at
        most every 0.25 s; raises JobCancelled when the runner stops."""
        last = [0.0, -1.0]

        def progress(frac: float) -> None:
            if self.stopping.is_set():
                raise JobCancelled()
            now, pct = time.monotonic(), round(100.0 * min(max(float(frac), 0.0), 1.0), 1)
            if now - last[0] < _PROGRESS_MIN_INTERVAL_S or pct <= last[1]:
                return
            last[0], last[1] = now, pct
            with session_scope(self.factory) as db:
                db.execute(update(model).where(*where).values(progress_pct=pct, updated_at=utcnow()))

        return progress

    def _release(self, model: type[Recording] | type[MethodResult], where: tuple) -> None:
        """A stopped job: its row queued again, the attempt not counted."""
        with session_scope(self.factory) as db:
            db.execute(update(model).where(*where).values(status=JobStatus.QUEUED, progress_pct=0.0,
                                                          job_attempts=model.job_attempts - 1, updated_at=utcnow()))

    def _retry_or_fail(self, model, where: tuple, claim: Claim, message: str, fail: Callable[[str], object]) -> None:
        if claim.attempt >= self.max_attempts:
            fail(f"{message} (tried {claim.attempt} times)")
            return
        with session_scope(self.factory) as db:
            queued = db.execute(update(model).where(*where).values(status=JobStatus.QUEUED, progress_pct=0.0,
                                                                   updated_at=utcnow())).rowcount
        if queued:
            raise RetryLater(message, claim.attempt)

    def _deleted(self, recording_id: int) -> bool:
        """True if the recording was deleted (its job stops without a word and writes nothing)."""
        with session_scope(self.factory) as db:
            return db.get(Recording, recording_id) is None

    def _fail(self, recording_id: int, claim: Claim, message: str, quality: dict | None = None,
              conversion: dict | None = None) -> None:
        with session_scope(self.factory) as db:
            rec = db.get(Recording, recording_id)
            if rec is None or (rec.job_generation, rec.job_attempts) != (claim.generation, claim.attempt):
                return
            if self._keep_previous_result(rec, message):
                return
            rec.status, rec.error, rec.progress_pct = JobStatus.FAILED, message, 0.0
            rec.conversion = conversion  # what the reader found that the coach must choose from, else nothing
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

    # --------------------------------------------------------------- result
    def _store_result(self, recording_id: int, claim: Claim, cal_version: int, cal_version_used: int | None,
                      out: processing.JobOutput, settings: dict) -> None:
        self.store.clear_method_angles(recording_id)  # per-method comparisons of the previous result
        self.store.save_angle(recording_id, out.t_s, out.knee_flexion_deg)
        self.store.save_strides(recording_id, out.strides)
        bilateral_results.save(self.store, recording_id, out.t_s, out.bilateral)  # both legs, or none
        bouts_results.save_detection(self.store, recording_id, out.bout_signals, out.bout_spans)
        bouts_results.refresh(self.store, recording_id)  # the coach's corrections, if any, applied anew
        self.store.save_result_settings(recording_id, settings)
        requeue_self = False
        with session_scope(self.factory) as db:
            rec = db.get(Recording, recording_id)
            if rec is None:  # deleted while it ran: what was just written goes too
                self.store.remove_recording(recording_id)
                return
            if (rec.job_generation, rec.job_attempts) != (claim.generation, claim.attempt):
                return  # superseded by a newer request (queued) or a newer claim of this one (running)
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
                                                       *_current(Recording, claim),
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
            if out.bilateral is not None:
                return bilateral_results.reference_metrics(path, out.t_s, out.knee_flexion_deg,
                                                           out.bilateral["knee_flexion_right_deg"])
            t_ref, ref = load_reference(rec, path)
            return processing.reference_metrics(out.t_s, out.knee_flexion_deg, t_ref, ref)
        except Exception as exc:  # keep the angle; say why the comparison is missing
            rec.warnings = list(rec.warnings or []) + [
                coach_message(f"Reference comparison failed: {exc}", self._names(rec))]
            return None

    def refresh_calibration(self, session_id: int, trigger_id: int | None = None) -> None:
        """Calibrate the session from its newest readable still + AA pair (if both exist)."""
        session_calibration.refresh(self.factory, self.store, self.submit, session_id, trigger_id)


def _take(db: DbSession, model: type[Recording] | type[MethodResult], row: Recording | MethodResult
          ) -> Claim | None:
    """Claim ``row`` (read in ``db``) as it was read: one UPDATE that increments its attempts only if
    nobody changed its generation, attempts or status since (two workers claiming at once: one wins,
    the other reads the row again). The claim, or None when it was taken meanwhile."""
    generation, attempts = row.job_generation, row.job_attempts or 0
    won = db.execute(
        update(model).where(model.id == row.id, model.job_generation == generation,
                            func.coalesce(model.job_attempts, 0) == attempts, model.status.in_(PENDING))
        .values(job_attempts=attempts + 1, status=JobStatus.PROCESSING, progress_pct=0.0, error=None,
                updated_at=utcnow())
        .execution_options(synchronize_session=False)).rowcount
    return Claim(generation, attempts + 1) if won else None


def _current(model: type[Recording] | type[MethodResult], claim: Claim) -> tuple:
    """SQL conditions: the row is still at the claim's generation and attempt."""
    return model.job_generation == claim.generation, model.job_attempts == claim.attempt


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


def _stopped_message(attempts: int) -> str:
    return (f"Processing stopped {attempts} times before it finished (its worker was stopped or killed, "
            "for example for lack of memory). The uploaded files are kept; reprocess the recording to try "
            "again, on a machine with more memory if this one ran out.")
