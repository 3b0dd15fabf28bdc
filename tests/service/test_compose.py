"""docker-compose.yml, the club deployment (docs/deployment.md): PostgreSQL, Redis, two API processes,
two workers and nginx in front, one shared data volume. Docker is not run here (no engine on these
machines): the file is read with PyYAML and checked against the commands' real options, the
settings' own validation and deploy/nginx.conf (which tests/service/test_nginx_proxy.py runs)."""

from __future__ import annotations

import ipaddress
import os
import re
import shlex
from pathlib import Path

import pytest

from kneetrack.cli import _COMMAND_MODULES, build_parser

REPO = Path(__file__).resolve().parents[2]
APIS, WORKERS = ("api-a", "api-b"), ("worker-a", "worker-b")


@pytest.fixture(scope="module")
def spec() -> dict:
    yaml = pytest.importorskip("yaml", reason="PyYAML is not installed (pip install -e '.[test]')")
    return yaml.safe_load((REPO / "docker-compose.yml").read_text())


@pytest.fixture(scope="module")
def services(spec) -> dict:
    return spec["services"]


def _settings(environment: dict, monkeypatch):
    """The Settings a container with ``environment`` builds (the service's own validation)."""
    from kneetrack.service.settings import Settings

    for name in [n for n in os.environ if n.startswith("KNEETRACK_")]:
        monkeypatch.delenv(name)
    for name, value in environment.items():
        monkeypatch.setenv(name, str(value))
    return Settings()


def test_the_club_deployment_has_its_services(services):
    assert set(services) >= {"postgres", "redis", *APIS, *WORKERS, "nginx"}
    assert services["postgres"]["image"].startswith("postgres:") and services["redis"]["image"].startswith("redis:")
    for name in (*APIS, *WORKERS):
        deps = services[name]["depends_on"]
        assert deps["postgres"]["condition"] == deps["redis"]["condition"] == "service_healthy", name
    assert {services["nginx"]["depends_on"][a]["condition"] for a in APIS} == {"service_healthy"}


def test_every_service_has_a_health_check_and_workers_do_not_inherit_the_images_http_one(services):
    for name, service in services.items():
        assert "healthcheck" in service, name
    for name in WORKERS:  # the Dockerfile's HEALTHCHECK asks /health, which a worker does not serve
        assert "/health" not in " ".join(services[name]["healthcheck"]["test"]), name
    for name in APIS:
        assert "http://127.0.0.1:8000/health" in " ".join(services[name]["healthcheck"]["test"])


def test_commands_use_the_real_options(services):
    for name in APIS:
        command = services[name]["command"]
        assert command[:2] == ["kneetrack", "serve"]
        args = build_parser("serve").parse_args(command[1:])
        assert args.host == "0.0.0.0" and args.port == 8000
    if "worker" not in _COMMAND_MODULES:
        pytest.skip("`kneetrack worker` is not on this branch yet (branch queue)")
    worker = build_parser("worker")
    for name in WORKERS:
        command = services[name]["command"]
        assert command[:2] == ["kneetrack", "worker"]
        worker.parse_args(command[1:])  # exits (SystemExit) on an option that does not exist


def test_api_and_workers_share_settings_and_one_data_volume(services, monkeypatch):
    envs = [services[n]["environment"] for n in (*APIS, *WORKERS)]
    assert all(e == envs[0] for e in envs)  # one deployment: the same database, broker and folder
    settings = _settings(envs[0], monkeypatch)
    assert settings.database_kind == "postgresql" and "@postgres:5432/" in settings.database_url
    assert settings.broker_url.startswith("redis://redis:6379/")
    assert settings.rate_limit_storage.startswith("redis://redis:6379/")  # log-in limits across processes
    assert str(settings.data_dir) == "/data"
    mounts = {tuple(v.split(":")[:2]) for n in (*APIS, *WORKERS) for v in services[n]["volumes"]}
    assert mounts == {("kneetrack-data", "/data")}


def test_forwarded_headers_are_believed_from_nginx_only(spec, services, monkeypatch):
    settings = _settings(services["api-a"]["environment"], monkeypatch)
    nginx_ip = services["nginx"]["networks"]["kneetrack"]["ipv4_address"]
    assert settings.forwarded_allow_ips == [nginx_ip]
    subnet = ipaddress.ip_network(spec["networks"]["kneetrack"]["ipam"]["config"][0]["subnet"])
    assert ipaddress.ip_address(nginx_ip) in subnet
    for name in (*APIS, *WORKERS):
        assert services[name]["networks"] == ["kneetrack"], name


def test_published_on_loopback_only_and_the_host_allow_list_is_not_open(services, monkeypatch):
    published = {}
    for name, service in services.items():
        for port in service.get("ports", []):
            assert str(port).startswith("127.0.0.1:"), (name, port)
            published[name] = port
    assert set(published) == {"nginx", "laptop"}  # the database, Redis and the API processes are not
    hosts = _settings(services["api-a"]["environment"], monkeypatch).allowed_hosts
    assert "127.0.0.1" in hosts and "*" not in hosts  # the health checks ask 127.0.0.1


def test_the_laptop_container_is_the_single_process_default(services, monkeypatch):
    laptop = services["laptop"]
    assert laptop["profiles"] == ["laptop"]  # not started by a plain `docker compose up`
    settings = _settings(laptop["environment"], monkeypatch)
    assert settings.broker_url == "" and settings.database_kind == "sqlite" and settings.serve_workers == 1
    assert [v.split(":")[1] for v in laptop["volumes"]] == ["/data"]
    assert not {v.split(":")[0] for v in laptop["volumes"]} & {"kneetrack-data", "pgdata", "redisdata"}


def test_nginx_conf_matches_the_compose_file(services):
    nginx = services["nginx"]
    assert "./deploy/nginx.conf:/etc/nginx/nginx.conf:ro" in nginx["volumes"]
    conf = (REPO / "deploy" / "nginx.conf").read_text()
    upstreams = re.findall(r"^\s*server ([\w-]+):(\d+)", conf, re.M)
    ports = {build_parser("serve").parse_args(services[a]["command"][1:]).port for a in APIS}
    assert sorted(upstreams) == sorted((a, str(p)) for a in APIS for p in ports)
    assert re.search(r"listen 80;", conf) and nginx["ports"] == ["127.0.0.1:8000:80"]
    for header in ("Upgrade $http_upgrade", "Connection $connection_upgrade", "Host $host",
                   "X-Forwarded-For $remote_addr", "X-Forwarded-Proto $scheme"):
        assert f"proxy_set_header {header};" in conf, header
    ws = re.search(r"location /ws/ \{(.*?)\}", conf, re.S).group(1)
    assert int(re.search(r"proxy_read_timeout (\d+)s;", ws).group(1)) >= 3600
    body_mb = int(re.search(r"client_max_body_size (\d+)m;", conf).group(1))
    assert body_mb >= float(services["api-a"]["environment"]["KNEETRACK_MAX_UPLOAD_MB"])
    assert "healthcheck" in nginx and shlex.join(nginx["healthcheck"]["test"]).endswith("http://127.0.0.1/health")
