"""``kneetrack report SESSION_ID -o report.pdf``: a session's report (the PDF of
``GET /api/sessions/{id}/report.pdf``) from a data folder, without a server."""

from __future__ import annotations

import argparse
from pathlib import Path

from kneetrack.errors import InputError


def register(subparsers: argparse._SubParsersAction) -> None:
    from kneetrack.cli.serve import add_storage_options

    p = subparsers.add_parser("report", help="write a session's report (PDF) from a data folder",
                              description="Write the report of a session (the PDF the dashboard's Report button "
                                          "gives) from a kneetrack data folder, without a server. Settings also "
                                          "come from KNEETRACK_* environment variables.")
    p.add_argument("session_id", type=int, metavar="SESSION_ID", help="the session (its number in the dashboard)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="REPORT.pdf", help="the PDF to write")
    add_storage_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from kneetrack.cli.serve import _settings
    from kneetrack.service.db import make_engine, make_sessionmaker, run_migrations, session_scope
    from kneetrack.service.models import Session
    from kneetrack.service.report import jobs as report_jobs
    from kneetrack.service.storage import FileStore

    settings = _settings(args)
    if settings.database_kind == "sqlite" and not Path(settings.data_dir).is_dir():
        raise InputError(f"no kneetrack data folder at {settings.data_dir}: give the folder the server keeps its "
                         "data in (--data-dir, or KNEETRACK_DATA_DIR).")
    engine = make_engine(settings)
    try:
        if settings.run_migrations:
            run_migrations(engine)
        with session_scope(make_sessionmaker(engine)) as db:
            s = db.get(Session, args.session_id)
            if s is None:
                raise InputError(f"there is no session {args.session_id} in {settings.data_dir}; the dashboard "
                                 "shows each session's number in its address (#/sessions/N).")
            data = report_jobs.report_now(db, FileStore(settings.data_dir), s)
    finally:
        engine.dispose()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_bytes(data)
    print(f"kneetrack report: session {args.session_id} written to {args.output} ({len(data) // 1024} kB)")
    return 0
