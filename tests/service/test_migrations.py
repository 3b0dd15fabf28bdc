"""The database upgrade keeps what is stored, on SQLite and PostgreSQL: migration 0003 (accounts)
rebuilds SQLite tables, which with foreign keys on would have cascade-deleted every session and
recording; and afterwards no id of a deleted row is handed out again."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic import command
from alembic.config import Config

from kneetrack.service import db as service_db
from kneetrack.service.db import make_engine, run_migrations

_MIGRATIONS = Path(service_db.__file__).resolve().parent


def _upgrade(engine, revision: str) -> None:
    cfg = Config(str(_MIGRATIONS / "alembic.ini"))
    cfg.set_main_option("script_location", str(_MIGRATIONS / "migrations"))
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, revision)


def _fill_v2(engine) -> None:
    with engine.begin() as c:
        c.exec_driver_sql("INSERT INTO athletes (name, notes, side, created_at) VALUES ('Ada', '', 'left', CURRENT_TIMESTAMP)")
        c.exec_driver_sql("INSERT INTO sessions (athlete_id, date, notes, side, created_at, calibration_version) "
                          "VALUES (1, '2026-12-01', '', 'left', CURRENT_TIMESTAMP, 0)")
        c.exec_driver_sql(
            "INSERT INTO recordings (session_id, role, motion, format, method, params, reader_options, status, "
            "progress_pct, created_at, updated_at, parsed, warnings, job_generation) VALUES "
            "(1, 'trial', 'walking', 'auto', 'fusion', '{}', '{}', 'done', 100, CURRENT_TIMESTAMP, "
            "CURRENT_TIMESTAMP, TRUE, '[]', 1)")
        c.exec_driver_sql("INSERT INTO stored_files (recording_id, role, name, rel_path, size_bytes, sha256, created_at) "
                          "VALUES (1, 'file', 'walk.csv', 'recordings/1/input/file__walk.csv', 10, 'x', CURRENT_TIMESTAMP)")


@pytest.fixture
def engine(settings_factory):  # SQLite and PostgreSQL (settings_factory's params)
    settings = settings_factory()
    eng = make_engine(settings)
    yield eng
    eng.dispose()


def test_upgrading_a_database_with_sessions_keeps_every_row(engine):
    _upgrade(engine, "0002")
    _fill_v2(engine)
    run_migrations(engine)  # as the app does at start
    with engine.connect() as c:
        assert c.exec_driver_sql("SELECT id, club_id, name FROM athletes").all() == [(1, 1, "Ada")]
        assert c.exec_driver_sql("SELECT COUNT(*) FROM sessions").scalar() == 1
        assert c.exec_driver_sql("SELECT COUNT(*) FROM recordings").scalar() == 1
        assert c.exec_driver_sql("SELECT name FROM stored_files").scalar() == "walk.csv"
        assert c.exec_driver_sql("SELECT name FROM clubs").scalar() == "Club"


def test_a_deleted_rows_id_is_not_handed_out_again(engine):
    run_migrations(engine)
    with engine.begin() as c:
        c.exec_driver_sql("INSERT INTO clubs (name, created_at) VALUES ('A', CURRENT_TIMESTAMP)")
        for table in ("athletes",):
            c.exec_driver_sql(f"INSERT INTO {table} (club_id, name, notes, side, created_at) "
                              "VALUES (1, 'x', '', 'left', CURRENT_TIMESTAMP)")
            first = c.exec_driver_sql(f"SELECT MAX(id) FROM {table}").scalar()
            c.exec_driver_sql(f"DELETE FROM {table} WHERE id = {first}")
            c.exec_driver_sql(f"INSERT INTO {table} (club_id, name, notes, side, created_at) "
                              "VALUES (1, 'y', '', 'left', CURRENT_TIMESTAMP)")
            assert c.exec_driver_sql(f"SELECT MAX(id) FROM {table}").scalar() == first + 1
    if engine.dialect.name == "sqlite":
        with engine.connect() as c:
            for table in ("athletes", "sessions", "recordings", "stored_files", "method_results", "clubs", "users",
                          "tokens", "audit_events"):
                sql = c.exec_driver_sql("SELECT sql FROM sqlite_master WHERE name = ?", (table,)).scalar()
                assert "AUTOINCREMENT" in sql, table
            assert c.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1  # back on after the upgrade
