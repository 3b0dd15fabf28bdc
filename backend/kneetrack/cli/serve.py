"""``kneetrack serve`` and ``kneetrack demo``: run the session service with uvicorn."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from kneetrack.errors import KneetrackError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("serve", help="run the coach's dashboard and API server",
                              description="Run the kneetrack web service (API at /docs, dashboard at /). "
                                          "Settings also come from KNEETRACK_* environment variables.")
    _common(p)
    p.add_argument("--host", default="127.0.0.1", help="interface to listen on (0.0.0.0 for all; default %(default)s)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="server processes on this port (default $KNEETRACK_SERVE_WORKERS or 1); more than one "
                        "needs a broker (--broker-url), docs/deployment.md")
    p.add_argument("--broker-url", default=None,
                   help="redis://host:6379/0: share live sessions between server processes and hand processing "
                        "to `kneetrack worker` (default $KNEETRACK_BROKER_URL; empty: all in this process)")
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
    p.add_argument("--forwarded-allow-ips", default=None, metavar="ADDRESSES",
                   help="comma-separated addresses or networks of the reverse proxy in front, whose "
                        "X-Forwarded-For/-Proto are believed (default $KNEETRACK_FORWARDED_ALLOW_IPS or none: "
                        "never believed)")


def add_storage_options(p: argparse.ArgumentParser) -> None:
    """--data-dir and --database-url (also used by `kneetrack users`)."""
    p.add_argument("--data-dir", type=Path, default=None,
                   help="uploads, results and the SQLite database (default $KNEETRACK_DATA_DIR or ./kneetrack-data)")
    p.add_argument("--database-url", default=None, help="SQLAlchemy URL (default SQLite in the data dir)")


# command-line option -> setting (the option's value when given)
_OVERRIDES = {"data_dir": "data_dir", "database_url": "database_url", "max_upload_mb": "max_upload_mb",
              "forwarded_allow_ips": "forwarded_allow_ips", "broker_url": "broker_url", "workers": "serve_workers"}


def _overrides(args: argparse.Namespace) -> dict:
    values = {setting: getattr(args, option, None) for option, setting in _OVERRIDES.items()}
    return {k: v for k, v in values.items() if v is not None and v != ""}


def _settings(args: argparse.Namespace):
    from pydantic import ValidationError

    from kneetrack.service.settings import Settings

    try:
        return Settings(**_overrides(args))
    except ValidationError as exc:
        raise KneetrackError("; ".join(_setting_error(e) for e in exc.errors())) from None


def _setting_error(error: dict) -> str:
    name = str(error["loc"][0]) if error.get("loc") else "?"
    option = next((o for o, s in _OVERRIDES.items() if s == name), name)
    message = str(error.get("msg", "")).removeprefix("Value error, ")
    return f"--{option.replace('_', '-')} / KNEETRACK_{name.upper()}: {message}"


def _base_url(host: str, port: int) -> str:
    host = "127.0.0.1" if host in ("0.0.0.0", "") else host
    return f"http://{'[' + host + ']' if ':' in host else host}:{port}"


def uvicorn_options(settings) -> dict:
    """uvicorn's options from the settings: X-Forwarded-* believed only from the listed proxies
    (uvicorn alone would believe them from 127.0.0.1)."""
    proxies = list(settings.forwarded_allow_ips)
    return {"log_level": os.environ.get("KNEETRACK_LOG_LEVEL", "info"),
            # no per-message deflate: browsers offer it and it costs CPU on 1000 Hz live streams
            "ws_per_message_deflate": False,
            "proxy_headers": bool(proxies), "forwarded_allow_ips": ",".join(proxies) if proxies else None}


def _run(app, settings, host: str, port: int, **extra) -> int:
    import uvicorn

    print(f"kneetrack: open {_base_url(host, port)}/ (API docs at /docs); Ctrl+C to stop")
    uvicorn.run(app, host=host, port=port, **uvicorn_options(settings), **extra)
    return 0


def _first_run_message(link: str | None) -> str | None:
    return link and (f"kneetrack: no user yet. Create the first admin (this link works once, for a while):\n"
                     f"    {link}")


def _serve(args: argparse.Namespace) -> int:
    from kneetrack.service.auth.links import on_startup, setup_link

    settings = _settings(args)
    print(f"kneetrack: data in {settings.data_dir} ({settings.database_kind})")
    base = _base_url(args.host, args.port)
    if settings.serve_workers > 1:
        return _serve_processes(settings, args, base)
    from kneetrack.service.app import create_app

    app = on_startup(create_app(settings), lambda a: _first_run_message(setup_link(a, base)))
    return _run(app, settings, args.host, args.port)


def _serve_processes(settings, args: argparse.Namespace, base: str) -> int:
    from kneetrack.cli import serve_workers

    n = settings.serve_workers
    serve_workers.check_can_share(settings, n)
    for note in serve_workers.notes(settings, n):
        print(note)
    token = serve_workers.prepare_database(settings)
    message = _first_run_message(token and f"{base}/#/setup?token={token}")
    if message:
        print(message, flush=True)
    os.environ.update(serve_workers.child_environment(settings, _overrides(args)))
    print(f"kneetrack: {n} server processes (broker {_redacted(settings.broker_url)})")
    return _run(serve_workers.APP_FACTORY, settings, args.host, args.port, factory=True, workers=n)


def _redacted(url: str) -> str:
    """``url`` without its password (printed)."""
    scheme, sep, rest = url.partition("://")
    creds, at, host = rest.rpartition("@")
    return f"{scheme}{sep}{creds.split(':', 1)[0]}:***@{host}" if at and ":" in creds else url


def _demo(args: argparse.Namespace) -> int:
    from kneetrack.service.auth.links import on_startup
    from kneetrack.service.demo import create_demo_app

    settings = _settings(args)
    print(f"kneetrack: demo data in {settings.data_dir}")
    base = _base_url(args.host, args.port)
    app = on_startup(create_demo_app(settings, samples_dir=args.samples),
                     lambda a: f"kneetrack demo: open this link to log in as the demo coach (once):\n"
                               f"    {base}{a.state.login_link}")
    return _run(app, settings, args.host, args.port)
