"""What a job is given: a recording's stored files and settings as :class:`processing.JobInput`,
its reference file, and the bookkeeping of (re)queueing it. No HTTP, no threads."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kneetrack.io.reference import read_reference
from kneetrack.service import processing
from kneetrack.service.models import Recording
from kneetrack.service.storage import FileStore
from kneetrack.vocab import FileRole, JobStatus, Role


def job_input(rec: Recording, store: FileStore, calibration: dict | None = None,
              method: str | None = None) -> processing.JobInput:
    """What :func:`processing.run_job` needs of ``rec`` (with ``method`` instead of its own)."""
    inputs = rec.input_files
    return processing.JobInput(
        role=Role(rec.role), motion=rec.motion, method=method or rec.method, params=dict(rec.params or {}),
        format=rec.format, reader_options=dict(rec.reader_options or {}), side=rec.session.side,
        files={FileRole(f.role): store.abspath(f.rel_path) for f in inputs}, calibration=calibration,
        names={FileRole(f.role): f.name for f in inputs},
    )


def trial_calibration(rec: Recording) -> dict | None:
    """The session calibration a recording's job uses (continuous recordings find their own)."""
    return rec.session.calibration if rec.role != Role.CONTINUOUS else None


def mark_queued(rec: Recording) -> None:
    rec.status, rec.progress_pct, rec.error = JobStatus.QUEUED, 0.0, None
    rec.job_generation = (rec.job_generation or 0) + 1
    rec.job_attempts = 0


def reference_file(rec: Recording, store: FileStore) -> Path | None:
    refs = rec.reference_files
    return store.abspath(refs[-1].rel_path) if refs else None


def load_reference(rec: Recording, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The reference angle (t s, deg) of ``rec`` from ``path``; an OpenSim file's knee column is
    the session's leg (kneetrack.io.reference)."""
    t, angle, _ = read_reference(path, side=rec.session.side if rec.session else None)
    return t, angle
