"""docker-compose.yml / Dockerfile: the app plus PostgreSQL, data on volumes, health checks.
(Docker itself is not run here; these checks catch a broken edit of the files.)"""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def test_compose_has_app_and_postgres_with_volumes_and_health_checks():
    yaml = pytest.importorskip("yaml", reason="PyYAML is not installed")
    spec = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    db, app = spec["services"]["db"], spec["services"]["app"]
    assert db["image"].startswith("postgres") and "healthcheck" in db and "healthcheck" in app
    assert app["depends_on"]["db"]["condition"] == "service_healthy"
    url = app["environment"]["KNEETRACK_DATABASE_URL"]
    assert url.startswith("postgresql+psycopg2://") and "@db:5432/" in url
    assert any(v.endswith(":/data") for v in app["volumes"]) and app["environment"]["KNEETRACK_DATA_DIR"] == "/data"
    assert any(v.endswith(":/var/lib/postgresql/data") for v in db["volumes"])
    assert set(spec["volumes"]) >= {"pgdata", "appdata"}


def test_dockerfile_installs_postgres_extra_and_serves_on_all_interfaces():
    text = (REPO / "Dockerfile").read_text()
    assert '.[postgres]' in text and "HEALTHCHECK" in text and "/health" in text
    assert '"serve", "--host", "0.0.0.0"' in text
