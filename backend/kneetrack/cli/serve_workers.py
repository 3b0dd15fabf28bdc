"""``kneetrack serve --workers N``: N uvicorn processes on one port (uvicorn's own supervisor, which
restarts a process that dies), each building the app from the environment (``create_app`` as an
app factory). This module only decides and prepares; it opens no socket:

* more than one process needs a broker (``Settings.broker_url``): a live session, its viewers and
  the processing jobs of one process are invisible to another without it;
* the database is upgraded once, here, before the processes start (they are told not to);
* the command line's own values (``--data-dir``, ``--database-url``, ...) reach the processes as the
  ``KNEETRACK_*`` variables they read.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from kneetrack.errors import KneetrackError

APP_FACTORY = "kneetrack.service.app:create_app"
ENV_PREFIX = "KNEETRACK_"


class CannotShare(KneetrackError):
    """Several server processes asked for where they could not share their work."""


def check_can_share(settings, n_workers: int) -> None:
    """Refuse ``n_workers`` > 1 without a broker, in the operator's words."""
    if n_workers > 1 and not settings.broker_url:
        raise CannotShare(
            f"{n_workers} server processes need a broker to share live sessions and processing jobs (a "
            "gateway, its viewers and a phase press may each reach a different process): set "
            "KNEETRACK_BROKER_URL=redis://127.0.0.1:6379/0 (or --broker-url) and start `kneetrack worker` "
            "for the processing, or run one process (--workers 1). See docs/deployment.md.")


def notes(settings, n_workers: int) -> list[str]:
    """What an operator should know about running ``n_workers`` processes with these settings."""
    if n_workers < 2:
        return []
    out = []
    if settings.database_kind == "sqlite":
        out.append(f"kneetrack: {n_workers} server processes on one SQLite file: fine on this machine; for "
                   "processes on several machines use PostgreSQL (KNEETRACK_DATABASE_URL).")
    if settings.rate_limit_storage.startswith("memory:"):
        out.append(f"kneetrack: log-in attempts are counted by each of the {n_workers} processes on its own (up to "
                   f"{n_workers} x {settings.login_rate_limit}); to count them together set "
                   "KNEETRACK_RATE_LIMIT_STORAGE=redis://HOST:6379/1.")
    return out


def env_value(value: Any) -> str:
    """A setting's value written as its ``KNEETRACK_*`` variable (lists comma-separated)."""
    if isinstance(value, list | tuple):
        return ",".join(str(v) for v in value)
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def child_environment(settings, names: Iterable[str]) -> dict[str, str]:
    """The variables that give each process the parent's value of the settings ``names`` (the ones
    set on the command line) and keep it from upgrading the database again."""
    env = {f"{ENV_PREFIX}{name.upper()}": env_value(getattr(settings, name)) for name in names}
    env[f"{ENV_PREFIX}RUN_MIGRATIONS"] = "false"
    return env


def prepare_database(settings) -> str | None:
    """Upgrade the database once; the first run's set-up token when it has no user yet, else None."""
    from kneetrack.service.auth import accounts
    from kneetrack.service.db import make_engine, make_sessionmaker, run_migrations, session_scope

    settings.data_dir.mkdir(parents=True, exist_ok=True)  # the SQLite file's folder; files of every process
    engine = make_engine(settings)
    try:
        if settings.run_migrations:
            run_migrations(engine)
        with session_scope(make_sessionmaker(engine)) as db:
            return accounts.setup_link_token(db, settings)
    finally:
        engine.dispose()
