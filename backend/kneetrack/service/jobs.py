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
  and *reprocessed* when the calibration arrives.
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
from kneetrack.service import processing
from kneetrack.service.db import session_scope
from kneetrack.service.models import Recording, Session, utcnow
from kneetrack.service.storage import FileStore

log = logging.getLogger("kneetrack.service.jobs")
INPUT_ROLES = ("file", "thigh", "shank")
_PROGRESS_MIN_INTERVAL_S = 0.25


class JobCancelled(Exception):
    """Raised inside a job when the server shuts down."""


def job_input(rec: Recording, store: FileStore, calibration: dict | None = None) -> processing.JobInput:
    files = {f.role: store.abspath(f.rel_path) for f in rec.files if f.role in INPUT_ROLES}
    return processing.JobInput(
        role=rec.role, motion=rec.motion, method=rec.method, params=dict(rec.params or {}),
        format=rec.format, reader_options=dict(rec.reader_options or {}), side=rec.session.side,
        files=files, calibration=calibration,
    )


def mark_queued(rec: Recording) -> None:
    rec.status, rec.progress_pct, rec.error = "queued", 0.0, None
    rec.job_generation = (rec.job_generation or 0) + 1


def reference_file(rec: Recording, store: FileStore) -> Path | None:
    refs = [f for f in rec.files if f.role == "reference"]
    return store.abspath(refs[-1].rel_path) if refs else None


def load_reference(rec: Recording, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The reference angle (t s, deg) of ``rec`` from ``path``; an OpenSim file's knee column is
    the session's leg (kneetrack.io.reference)."""
    from kneetrack.io.reference import read_reference

    t, angle, _ = read_reference(path, side=rec.session.side if rec.session else None)
    return t, angle


class JobRunner:
    """A small thread pool plus the bookkeeping around :func:`processing.run_job`."""

    def __init__(self, factory: sessionmaker[DbSession], store: FileStore, workers: int = 1):
        self.factory = factory
        self.store = store
        self._executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="kneetrack-job")
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._futures: set[Future] = set()
        self._waiting: set[int] = set()  # submitted, not started: no need to submit twice

    # ----------------------------------------------------------- public API
    def submit(self, recording_id: int) -> None:
        with self._lock:
            if self._stopping.is_set() or recording_id in self._waiting:
                return
            self._waiting.add(recording_id)
            fut = self._executor.submit(self._run, recording_id)
            self._futures.add(fut)
            fut.add_done_callback(self._futures.discard)

    def resume_unfinished(self) -> list[int]:
        """Queue again what a previous server left queued or processing."""
        with session_scope(self.factory) as db:
            recs = db.scalars(select(Recording).where(Recording.status.in_(("queued", "processing")))
                              .order_by(Recording.id)).all()
            for rec in recs:
                if rec.status == "processing":
                    rec.status = "queued"
            ids = [r.id for r in recs]
        for rid in ids:
            self.submit(rid)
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
    def _run(self, recording_id: int) -> None:
        with self._lock:
            self._waiting.discard(recording_id)
        if self._stopping.is_set():
            return
        try:
            self._process(recording_id)
        except JobCancelled:
            log.info("recording %d: stopped by shutdown, left queued", recording_id)
        except Exception:  # never let a job kill the pool; the recording says what happened
            log.exception("recording %d: unexpected error in the job runner", recording_id)

    def _claim(self, recording_id: int):
        with session_scope(self.factory) as db:
            rec = db.get(Recording, recording_id)
            if rec is None or rec.status not in ("queued", "processing"):
                return None
            rec.status, rec.progress_pct, rec.error = "processing", 0.0, None
            session = rec.session
            cal = session.calibration if rec.role in ("trial", "still", "aa") else None
            return rec.job_generation, session.calibration_version, job_input(rec, self.store, cal)

    def _progress_writer(self, recording_id: int, generation: int) -> Callable[[float], None]:
        last = [0.0, -1.0]

        def progress(frac: float) -> None:
            if self._stopping.is_set():
                raise JobCancelled()
            now, pct = time.monotonic(), round(100.0 * min(max(float(frac), 0.0), 1.0), 1)
            if now - last[0] < _PROGRESS_MIN_INTERVAL_S or pct <= last[1]:
                return
            last[0], last[1] = now, pct
            with session_scope(self.factory) as db:
                db.execute(update(Recording).where(Recording.id == recording_id,
                                                   Recording.job_generation == generation)
                           .values(progress_pct=pct, updated_at=utcnow()))

        return progress

    def _process(self, recording_id: int) -> None:
        claimed = self._claim(recording_id)
        if claimed is None:
            return
        generation, cal_version, job = claimed
        try:
            out = processing.run_job(job, self._progress_writer(recording_id, generation))
        except JobCancelled:
            self._set_status(recording_id, generation, "queued", None)
            raise
        except KneetrackError as exc:
            self._fail(recording_id, generation, processing.coach_message(str(exc), job.files),
                       getattr(exc, "quality", None))
            return
        except Exception as exc:
            log.exception("recording %d failed", recording_id)
            self._fail(recording_id, generation, processing.coach_message(
                       f"Processing failed unexpectedly ({type(exc).__name__}: {exc}). The uploaded files are "
                       "kept; reprocess the recording once the problem is fixed.", job.files), None)
            return
        used = cal_version if job.calibration is not None else None
        self._store_result(recording_id, generation, cal_version, used, out)

    def _set_status(self, recording_id: int, generation: int, status: str, error: str | None) -> None:
        with session_scope(self.factory) as db:
            db.execute(update(Recording).where(Recording.id == recording_id,
                                               Recording.job_generation == generation)
                       .values(status=status, error=error, updated_at=utcnow()))

    def _fail(self, recording_id: int, generation: int, message: str, quality: dict | None) -> None:
        with session_scope(self.factory) as db:
            rec = db.get(Recording, recording_id)
            if rec is None or rec.job_generation != generation:
                return
            rec.status, rec.error, rec.progress_pct = "failed", message, 0.0
            if quality:
                rec.calibration_quality = processing.json_safe(quality)

    def _store_result(self, recording_id: int, generation: int, cal_version: int, cal_version_used: int | None,
                      out: processing.JobOutput) -> None:
        for cached in self.store.results_dir(recording_id).glob("knee_angle.*.npy"):
            cached.unlink(missing_ok=True)  # per-method comparisons of the previous result
        self.store.save_angle(recording_id, out.t_s, out.knee_flexion_deg)
        self.store.save_json(recording_id, "strides.json", out.strides)
        requeue_self = False
        with session_scope(self.factory) as db:
            rec = db.get(Recording, recording_id)
            if rec is None or rec.job_generation != generation:
                return  # superseded by a newer request, which is queued
            rec.parsed = True
            rec.summary, rec.health, rec.conversion = out.summary, out.health, out.conversion
            rec.warnings, rec.result_method = out.warnings, out.method
            if rec.role in ("trial", "continuous"):
                rec.calibration_quality = out.calibration_quality
            if rec.role in ("trial", "still", "aa"):
                rec.calibration_version_used = cal_version_used
            rec.reference_metrics = self._reference_metrics(rec, out)
            role, session_id = rec.role, rec.session_id
            if role in ("still", "aa"):  # done only once the session's calibration is settled
                rec.progress_pct, rec.error = 95.0, None
            else:
                rec.status, rec.progress_pct, rec.error = "done", 100.0, None
            if role == "trial" and rec.session.calibration_version != cal_version:
                mark_queued(rec)  # the calibration changed while this trial ran
                requeue_self = True
        if requeue_self:
            self.submit(recording_id)
        if role in ("still", "aa"):
            try:
                self.refresh_calibration(session_id, trigger_id=recording_id)
            finally:
                with session_scope(self.factory) as db:
                    db.execute(update(Recording).where(Recording.id == recording_id,
                                                       Recording.job_generation == generation,
                                                       Recording.status == "processing")
                               .values(status="done", progress_pct=100.0, updated_at=utcnow()))

    def _reference_metrics(self, rec: Recording, out: processing.JobOutput) -> dict | None:
        path = reference_file(rec, self.store)
        if path is None or not np.isfinite(out.knee_flexion_deg).any():
            return None
        try:
            t_ref, ref = load_reference(rec, path)
            return processing.reference_metrics(out.t_s, out.knee_flexion_deg, t_ref, ref)
        except Exception as exc:  # keep the angle; say why the comparison is missing
            rec.warnings = list(rec.warnings or []) + [f"Reference comparison failed: {exc}"]
            return None

    # ----------------------------------------------------------- calibration
    def refresh_calibration(self, session_id: int, trigger_id: int | None = None) -> None:
        """Calibrate the session from its newest readable still + AA pair (if both exist)."""
        with session_scope(self.factory) as db:
            session = db.get(Session, session_id)
            if session.calibration is not None and trigger_id in (session.calibration_still_id,
                                                                  session.calibration_aa_id):
                return  # this recording is part of the accepted calibration (re-read for its angle)
            pair = {}
            for role in ("still", "aa"):
                pair[role] = db.scalars(select(Recording).where(
                    Recording.session_id == session_id, Recording.role == role, Recording.parsed.is_(True),
                    Recording.status.in_(("done", "failed")) | (Recording.id == trigger_id))
                    .order_by(Recording.id.desc())).first()
            if pair["still"] is None or pair["aa"] is None:
                missing = "AA-rotation" if pair["aa"] is None else "still-standing"
                trig = db.get(Recording, trigger_id) if trigger_id else None
                note = f"Waiting for the {missing} recording to calibrate this session."
                if trig is not None and note not in (trig.warnings or []):
                    trig.warnings = list(trig.warnings or []) + [note]
                return
            if (session.calibration is not None and session.calibration_still_id == pair["still"].id
                    and session.calibration_aa_id == pair["aa"].id):
                return
            still_in, aa_in = job_input(pair["still"], self.store), job_input(pair["aa"], self.store)
            still_id, aa_id, side = pair["still"].id, pair["aa"].id, session.side
        files = {**{f"still_{k}": v for k, v in still_in.files.items()},
                 **{f"aa_{k}": v for k, v in aa_in.files.items()}}
        target = trigger_id or max(still_id, aa_id)
        try:
            cal = processing.calibrate_from_files(still_in, aa_in, side)
        except CalibrationError as exc:
            self._calibration_failed(target, processing.coach_message(str(exc), files), exc.quality)
            return
        except KneetrackError as exc:
            self._calibration_failed(target, processing.coach_message(f"Calibration failed: {exc}", files), None)
            return
        self._accept_calibration(session_id, still_id, aa_id, cal)

    def _calibration_failed(self, recording_id: int, message: str, quality: dict | None) -> None:
        with session_scope(self.factory) as db:
            rec = db.get(Recording, recording_id)
            if rec is not None:
                rec.status, rec.error = "failed", f"Calibration failed: {message}" if not message.startswith(
                    "Calibration failed") else message
                rec.calibration_quality = processing.json_safe(quality) if quality else None

    def _accept_calibration(self, session_id: int, still_id: int, aa_id: int, cal) -> None:
        quality = processing.json_safe(getattr(cal, "quality", {}) or {})
        with session_scope(self.factory) as db:
            session = db.get(Session, session_id)
            session.calibration = processing.json_safe(cal.to_dict())
            session.calibration_quality = quality
            session.calibration_still_id, session.calibration_aa_id = still_id, aa_id
            session.calibration_version = (session.calibration_version or 0) + 1
            to_requeue = []
            for rid in (still_id, aa_id):
                r = db.get(Recording, rid)
                r.calibration_quality, r.error = quality, None
                if r.status == "failed":
                    r.status = "done"
                r.warnings = [w for w in (r.warnings or []) if not w.startswith("Waiting for the")]
                # its angle (if any) came from another calibration: recompute it with this one
                stale = r.calibration_version_used != session.calibration_version
                if stale and r.status in ("done", "processing"):
                    mark_queued(r)
                    to_requeue.append(r.id)
            for r in session.recordings:
                if r.role == "trial" and r.status in ("done", "failed") and \
                        r.calibration_version_used != session.calibration_version:
                    mark_queued(r)
                    to_requeue.append(r.id)
        for rid in to_requeue:
            self.submit(rid)

