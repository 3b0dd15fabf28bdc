"""``kneetrack serve`` and ``kneetrack demo``: run the session service with uvicorn."""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("serve", help="run the coach's dashboard and API server",
                              description="Run the kneetrack web service (API at /docs, dashboard at /). "
                                          "Settings also come from KNEETRACK_* environment variables.")
    _common(p)
    p.add_argument("--host", default="127.0.0.1", help="interface to listen on (0.0.0.0 for all; default %(default)s)")
    p.set_defaults(func=_serve)

    d = subparsers.add_parser("demo", help="run the server with the sample session loaded and processed",
                              description="Start the server with sample_sessions/athlete-01 loaded as one athlete "
                                          "and session, already processed (idempotent on restart).")
    _common(d)
    d.add_argument("--host", default="127.0.0.1", help="interface to listen on (default %(default)s)")
    d.add_argument("--samples", type=Path, default=None,
                   help="folder of sample sessions (default: the sample_sessions/ shipped with kneetrack)")
    d.set_defaults(func=_demo)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", type=int, default=8000, help="TCP port (default %(default)s)")
    add_storage_options(p)
    p.add_argument("--max-upload-mb", type=float, default=None, help="largest upload accepted (default 600)")


def add_storage_options(p: argparse.ArgumentParser) -> None:
    """--data-dir and --database-url (also used by `kneetrack users`)."""
    p.add_argument("--data-dir", type=Path, default=None,
                   help="uploads, results and the SQLite database (default $KNEETRACK_DATA_DIR or ./kneetrack-data)")
    p.add_argument("--database-url", default=None, help="SQLAlchemy URL (default SQLite in the data dir)")


def _settings(args: argparse.Namespace):
    from kneetrack.service.settings import Settings

    overrides = {}
    if args.data_dir is not None:
        overrides["data_dir"] = args.data_dir
    if args.database_url:
        overrides["database_url"] = args.database_url
    if getattr(args, "max_upload_mb", None) is not None:
        overrides["max_upload_mb"] = args.max_upload_mb
    return Settings(**overrides)


def _base_url(host: str, port: int) -> str:
    host = "127.0.0.1" if host in ("0.0.0.0", "") else host
    return f"http://{'[' + host + ']' if ':' in host else host}:{port}"


def _run(app, host: str, port: int) -> int:
    import uvicorn

    print(f"kneetrack: open {_base_url(host, port)}/ (API docs at /docs); Ctrl+C to stop")
    # no per-message deflate: browsers offer it and it costs CPU on 1000 Hz live streams
    uvicorn.run(app, host=host, port=port, log_level=os.environ.get("KNEETRACK_LOG_LEVEL", "info"),
                ws_per_message_deflate=False)
    return 0


def _serve(args: argparse.Namespace) -> int:
    from kneetrack.service.app import create_app
    from kneetrack.service.auth.links import on_startup, setup_link

    settings = _settings(args)
    print(f"kneetrack: data in {settings.data_dir} ({settings.database_kind})")
    base = _base_url(args.host, args.port)

    def first_run(app) -> str | None:
        link = setup_link(app, base)
        return link and (f"kneetrack: no user yet. Create the first admin (this link works once, for a while):\n"
                         f"    {link}")

    return _run(on_startup(create_app(settings), first_run), args.host, args.port)


def _demo(args: argparse.Namespace) -> int:
    from kneetrack.service.auth.links import on_startup
    from kneetrack.service.demo import create_demo_app

    settings = _settings(args)
    print(f"kneetrack: demo data in {settings.data_dir}")
    base = _base_url(args.host, args.port)
    app = on_startup(create_demo_app(settings, samples_dir=args.samples),
                     lambda a: f"kneetrack demo: open this link to log in as the demo coach (once):\n"
                               f"    {base}{a.state.login_link}")
    return _run(app, args.host, args.port)
