"""The session report as a background job: ``GET /api/sessions/{id}/report.pdf`` asks
:func:`request_report`, which answers the PDF kept for the session as it is now (its
:func:`content.fingerprint`), or queues the job (the job runner's ``submit_report``: a thread of
this process, or a ``kneetrack worker`` through Dramatiq) and says it is pending. The job,
:func:`build`, renders the PDF and keeps it (store.py); the next request finds it. The command
line and the session zip render in their own thread (:func:`report_now`)."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy.orm import Session as DbSession
from sqlalchemy.orm import sessionmaker

from kneetrack.service.db import session_scope
from kneetrack.service.errors import Unprocessable
from kneetrack.service.models import Session
from kneetrack.service.report import content, pdf
from kneetrack.service.report.store import ReportStore
from kneetrack.service.storage import FileStore

log = logging.getLogger("kneetrack.service.report")
QUEUED, DONE, FAILED = "queued", "done", "failed"
STALE_S = 300.0  # a report queued this long ago with no result: its job was lost, queue it again


@dataclass(frozen=True)
class Pending:
    session_id: int
    status: str

    def json(self) -> dict:
        return {"session_id": self.session_id, "status": self.status,
                "detail": "The report is being made; ask again in a moment."}


def request_report(db: DbSession, store: FileStore, submit, s: Session) -> Path | Pending:
    """The report of ``s`` (already checked to be visible) if it is made, else Pending (the job is
    queued with ``submit(session_id, fingerprint)`` unless it already is). A report that failed for
    this state of the session raises Unprocessable with the reason."""
    reports = ReportStore(store.data_dir)
    fp = content.fingerprint(db, s)
    path = reports.ready(s.id, fp)
    if path is not None:
        return path
    state = reports.state(s.id) or {}
    if state.get("fingerprint") == fp and state.get("status") == FAILED:
        raise Unprocessable(state.get("error") or "The report could not be made.")
    if state.get("status") == QUEUED and time.time() - float(state.get("at", 0)) < STALE_S:
        return Pending(s.id, QUEUED)  # one job at a time per session; a change meanwhile: the next after it
    reports.set_state(s.id, fp, QUEUED)
    submit(s.id, fp)
    return Pending(s.id, QUEUED)


def render_session(db: DbSession, store: FileStore, s: Session) -> tuple[str, bytes]:
    """(fingerprint, PDF) of the session as it is now."""
    return content.fingerprint(db, s), pdf.render(content.gather(db, store, s), content.today())


def report_now(db: DbSession, store: FileStore, s: Session) -> bytes:
    """The report of ``s``: the one kept if it is current, else rendered here (and kept)."""
    reports = ReportStore(store.data_dir)
    path = reports.ready(s.id, content.fingerprint(db, s))
    if path is not None:
        return path.read_bytes()
    fp, data = render_session(db, store, s)
    reports.save_pdf(s.id, fp, data)
    return data


def build(factory: sessionmaker[DbSession], store: FileStore, session_id: int, fingerprint: str) -> None:
    """The job body (either job runner): render the session's report and keep it. Harmless to run
    twice; a session changed meanwhile gets the report of its new state."""
    reports = ReportStore(store.data_dir)
    try:
        with session_scope(factory) as db:
            s = db.get(Session, session_id)
            if s is None:  # deleted meanwhile
                reports.remove_session(session_id)
                return
            current = content.fingerprint(db, s)
            if reports.ready(session_id, current):  # made meanwhile (the zip, the command line)
                reports.set_state(session_id, current, DONE)
                return
            fp, data = render_session(db, store, s)
        reports.save_pdf(session_id, fp, data)
        reports.set_state(session_id, fp, DONE)
    except Exception as exc:  # the reason is kept for the next request; the job never retries by itself
        log.exception("session %d: the report failed", session_id)
        reports.set_state(session_id, fingerprint, FAILED,
                          f"The report could not be made ({type(exc).__name__}: {exc}). Change or reprocess "
                          "a recording of the session and ask again, or report the problem.")
