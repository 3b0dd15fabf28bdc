"""A session's report and exports (docs/api.md, "Session report and exports"):

* ``GET /api/sessions/{id}/report.pdf``: the report, made in the background: 202 (poll the same
  URL) until it is ready, then the PDF;
* ``GET /api/sessions/{id}/strides.csv``, ``.../summary.csv``, ``.../tables.xlsx``: the
  stride/repetition table and the per-recording (per-bout) summary;
* ``GET /api/sessions/{id}/export.zip``: the session in one zip (files as uploaded, results as CSV,
  the tables, the report, metadata.json)."""

from __future__ import annotations

import json
from typing import Any

from fastapi import APIRouter, Request
from fastapi.encoders import jsonable_encoder
from fastapi.responses import FileResponse, JSONResponse, Response

from kneetrack.service import crud
from kneetrack.service.api.deps import CurrentUser, DbDep, JobsDep, StoreDep
from kneetrack.service.api.params import Id
from kneetrack.service.api.routes.export import _session, _Zip, zip_response
from kneetrack.service.audit import AuditDep
from kneetrack.service.db import session_scope
from kneetrack.service.report import content, tables
from kneetrack.service.report import jobs as report_jobs
from kneetrack.vocab import AuditAction

router = APIRouter(prefix="/sessions", tags=["sessions"])
_XLSX = "application/vnd.openxmlformats-officedocument.spreadsheetml.sheet"
_ZIP_FORMAT = "kneetrack session export 1"


@router.get("/{session_id}/report.pdf", response_class=FileResponse,
            responses={200: {"content": {"application/pdf": {}}, "description": "The report"},
                       202: {"description": "The report is being made: ask the same URL again (Retry-After)"},
                       422: {"description": "The report could not be made (the reason)"}})
def session_report(session_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, jobs: JobsDep, audit: AuditDep):
    """The session's report as PDF, for the coach to hand the athlete. Made by a background job: the
    first request queues it and answers 202 ``{session_id, status, detail}``; ask again until 200."""
    s = crud.get_session(db, user, session_id)
    out = report_jobs.request_report(db, store, jobs.submit_report, s)
    audit(db, AuditAction.VIEW, athlete_id=s.athlete_id, target=f"session {s.id} report")
    if isinstance(out, report_jobs.Pending):
        return JSONResponse(out.json(), status_code=202, headers={"Retry-After": "1"})
    return FileResponse(out, media_type="application/pdf",
                        filename=f"session-{s.id}-{s.date.isoformat()}-report.pdf")


def _tables(db, store, s) -> dict:
    return tables.tables(content.gather(db, store, s, with_angle=False))


@router.get("/{session_id}/strides.csv", responses={200: {"content": {"text/csv": {}}}})
def strides_csv(session_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, audit: AuditDep):
    """One row per stride or repetition of the session's processed trials (units in the headers)."""
    return _csv(db, store, user, session_id, audit, "strides")


@router.get("/{session_id}/summary.csv", responses={200: {"content": {"text/csv": {}}}})
def summary_csv(session_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, audit: AuditDep):
    """One row per processed trial (per activity bout once results hold bouts)."""
    return _csv(db, store, user, session_id, audit, "summary")


def _csv(db, store, user, session_id: int, audit, which: str) -> Response:
    s = crud.get_session(db, user, session_id)
    text = tables.to_csv(_tables(db, store, s)[which])
    audit(db, AuditAction.EXPORT, athlete_id=s.athlete_id, target=f"session {s.id} {which}.csv")
    return Response(text, media_type="text/csv; charset=utf-8", headers={
        "Content-Disposition": f'attachment; filename="session-{s.id}-{which}.csv"'})


@router.get("/{session_id}/tables.xlsx", responses={200: {"content": {_XLSX: {}}}})
def tables_xlsx(session_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, audit: AuditDep):
    """The two tables as one Excel workbook, a sheet each ("Strides", "Summary")."""
    s = crud.get_session(db, user, session_id)
    data = tables.to_xlsx(_tables(db, store, s))
    audit(db, AuditAction.EXPORT, athlete_id=s.athlete_id, target=f"session {s.id} tables.xlsx")
    return Response(data, media_type=_XLSX, headers={
        "Content-Disposition": f'attachment; filename="session-{s.id}-tables.xlsx"'})


def build_session_zip(db, store, live_root, s, fileobj: Any) -> int:
    """Write the session's zip into ``fileobj`` (the athlete export's layout for the session's
    folder, plus the tables and the report); returns the number of files."""
    z = _Zip(fileobj)
    meta = {"format": _ZIP_FORMAT, "athlete": jsonable_encoder(crud.athlete_public(db, s.athlete)),
            "session": _session(z, db, store, live_root, s)}
    frames = _tables(db, store, s)
    meta["tables"] = {key: z.text(f"{key}.csv", tables.to_csv(frame)) for key, frame in frames.items()}
    z.zip.writestr("tables.xlsx", tables.to_xlsx(frames))
    meta["tables_xlsx"] = "tables.xlsx"
    z.zip.writestr("report.pdf", report_jobs.report_now(db, store, s))
    meta["report_pdf"] = "report.pdf"
    z.n_files += 2
    z.text("metadata.json", json.dumps(meta, indent=1))
    z.zip.close()
    return z.n_files


@router.get("/{session_id}/export.zip", responses={200: {"content": {"application/zip": {}}}})
async def session_zip(session_id: Id, user: CurrentUser, request: Request, audit: AuditDep):
    """The session as one zip: its files as uploaded, each recording's knee angle as CSV, the
    stride and summary tables (CSV and .xlsx), the report (PDF) and metadata.json."""
    state = request.app.state

    def build(spool) -> None:
        with session_scope(state.sessionmaker) as db:
            s = crud.get_session(db, user, session_id)
            n = build_session_zip(db, state.store, state.live_hub.root, s, spool)
            audit(db, AuditAction.EXPORT, athlete_id=s.athlete_id, target=f"session {s.id}",
                  detail={"files": n, "bytes": spool.tell()})

    return await zip_response(build, f"session-{session_id}-export.zip")
