"""Several server processes starting at once on one PostgreSQL database (the club deployment's
api-a and api-b containers, or `kneetrack serve --workers N` restarted by its supervisor) upgrade
it once: the upgrade runs under a PostgreSQL advisory lock, the others wait and find it done."""

from __future__ import annotations

import threading

import pytest

from kneetrack.service.db import make_engine, run_migrations


@pytest.mark.postgres
@pytest.mark.parametrize("settings_factory", ["postgresql"], indirect=True)
def test_concurrent_upgrades_of_a_fresh_postgresql_schema_all_succeed(settings_factory):
    settings = settings_factory()
    engines = [make_engine(settings) for _ in range(4)]
    errors: list[BaseException] = []
    start = threading.Barrier(len(engines))

    def upgrade(engine):
        start.wait()
        try:
            run_migrations(engine)
        except BaseException as exc:  # collected: the assertion names them
            errors.append(exc)

    threads = [threading.Thread(target=upgrade, args=(e,)) for e in engines]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    try:
        assert not any(t.is_alive() for t in threads), "an upgrade still waits after 60 s (a deadlock?)"
        assert errors == []
        with engines[0].connect() as c:
            assert c.exec_driver_sql("SELECT COUNT(*) FROM alembic_version").scalar() == 1
            assert c.exec_driver_sql("SELECT COUNT(*) FROM clubs").scalar() >= 0
    finally:
        for e in engines:
            e.dispose()
