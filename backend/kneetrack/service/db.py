"""Engine and session factory, built from the settings in the app's lifespan
(never at import time), and the Alembic upgrade run on startup."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

from kneetrack.service.settings import Settings

_PACKAGE_DIR = Path(__file__).resolve().parent


def make_engine(settings: Settings) -> Engine:
    url = settings.database_url
    if url.startswith("sqlite"):
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30})

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record):  # WAL: readers never block the job writer
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.close()

        return engine
    connect_args = {}
    if settings.database_schema:
        connect_args["options"] = f"-csearch_path={settings.database_schema}"
    return create_engine(url, pool_pre_ping=True, connect_args=connect_args)


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(bind=engine, expire_on_commit=False)


@contextmanager
def session_scope(factory: sessionmaker[Session]) -> Iterator[Session]:
    """A session committed on success, rolled back on error."""
    db = factory()
    try:
        yield db
        db.commit()
    except BaseException:
        db.rollback()
        raise
    finally:
        db.close()


def run_migrations(engine: Engine) -> None:
    """``alembic upgrade head`` on ``engine`` (the alembic.ini ships in the package); on PostgreSQL
    under an advisory lock, so that server processes starting together upgrade it once."""
    from alembic import command
    from alembic.config import Config

    cfg = Config(str(_PACKAGE_DIR / "alembic.ini"))
    cfg.set_main_option("script_location", str(_PACKAGE_DIR / "migrations"))
    sqlite = engine.dialect.name == "sqlite"
    with engine.connect() as connection:
        if sqlite:  # SQLite alters a table by copying it: with foreign keys on, dropping the old copy
            # would cascade-delete every row that refers to it. Off outside the transaction, checked after.
            _sqlite_pragma(connection, "PRAGMA foreign_keys=OFF")
        try:
            with connection.begin():
                if engine.dialect.name == "postgresql":
                    _lock_for_migrations(connection)
                cfg.attributes["connection"] = connection
                command.upgrade(cfg, "head")
            if sqlite:
                broken = _sqlite_pragma(connection, "PRAGMA foreign_key_check")
                if broken:
                    raise RuntimeError(f"the database upgrade left rows whose references are broken: {broken[:5]}")
        finally:
            if sqlite:
                _sqlite_pragma(connection, "PRAGMA foreign_keys=ON")


# pg_advisory_xact_lock's key: one upgrade at a time per database (any schema); a constant of ours
MIGRATION_LOCK_KEY = int.from_bytes(b"ktmigr1", "big")


def _lock_for_migrations(connection) -> None:
    """Wait until no other process upgrades this PostgreSQL database; held until the transaction ends.
    Several server processes start at once in a club's deployment: the first upgrades, the others then
    find the database at head (Alembic reads the version after the lock is taken)."""
    connection.exec_driver_sql(f"SELECT pg_advisory_xact_lock({MIGRATION_LOCK_KEY})")


def _sqlite_pragma(connection, sql: str) -> list:
    result = connection.exec_driver_sql(sql)
    rows = result.fetchall() if result.returns_rows else []
    connection.commit()  # ends SQLAlchemy's autobegun transaction (a PRAGMA starts none in SQLite)
    return rows
