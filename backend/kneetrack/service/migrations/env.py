"""Alembic environment: uses the connection the app hands over
(``config.attributes["connection"]``), else builds one from the settings."""

from __future__ import annotations

from alembic import context

from kneetrack.service.models import Base

target_metadata = Base.metadata


def _run(connection) -> None:
    context.configure(connection=connection, target_metadata=target_metadata, render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    connection = context.config.attributes.get("connection")
    if connection is not None:
        _run(connection)
        return
    from kneetrack.service.db import make_engine
    from kneetrack.service.settings import get_settings

    engine = make_engine(get_settings())
    with engine.begin() as conn:
        _run(conn)
    engine.dispose()


if context.is_offline_mode():
    raise SystemExit("kneetrack migrations run online only (alembic upgrade head).")
run_migrations_online()
