"""The log-in rate limit: per user name and per address; its counts in the broker's Redis when the
service has a broker (every server process counts the same attempts), in memory otherwise.

The Redis tests use the server at 127.0.0.1:6379 under a random key prefix (removed afterwards) and
skip with the reason when it is not reachable."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from kneetrack.service.app import create_app
from kneetrack.service.auth import ratelimit
from kneetrack.service.auth.ratelimit import LoginLimiter, TooManyAttempts, storage_uri
from kneetrack.service.settings import Settings

REDIS_URL = "redis://127.0.0.1:6379/0"
LIMIT = 3



@pytest.fixture
def redis_prefix(monkeypatch, redis_namespace):
    """A key prefix of this test's own (other test runs share the server); its keys go afterwards."""
    monkeypatch.setattr(ratelimit, "KEY_PREFIX", redis_namespace)
    return redis_namespace


def _settings(tmp_path, name: str, **kw) -> Settings:
    return Settings(data_dir=tmp_path / name, login_rate_limit=f"{LIMIT}/minute", **kw)


def _attempts(client: TestClient, n: int, username: str = "nobody") -> list[int]:
    return [client.post("/api/auth/login", json={"username": username, "password": "wrong"}).status_code
            for _ in range(n)]


def test_the_storage_follows_the_settings(tmp_path):
    assert storage_uri(_settings(tmp_path, "a")) == "memory://"
    assert storage_uri(_settings(tmp_path, "b", broker_url=REDIS_URL)) == REDIS_URL
    assert storage_uri(_settings(tmp_path, "c", broker_url=REDIS_URL,
                                 rate_limit_storage="memory://")) == "memory://"  # set explicitly: kept
    assert not LoginLimiter(storage_uri="memory://").shared
    assert LoginLimiter(storage_uri=REDIS_URL).shared  # (connects only when counting)


def test_without_a_broker_each_process_counts_its_own(tmp_path):
    """Two apps stand for two server processes: in memory, neither sees the other's attempts."""
    with TestClient(create_app(_settings(tmp_path, "a"))) as a, TestClient(create_app(_settings(tmp_path, "b"))) as b:
        assert _attempts(a, LIMIT + 1) == [401] * LIMIT + [429]
        assert _attempts(b, 1) == [401]


def test_with_a_broker_the_processes_share_the_count(tmp_path, redis_prefix):
    with TestClient(create_app(_settings(tmp_path, "a", broker_url=REDIS_URL))) as a, \
            TestClient(create_app(_settings(tmp_path, "b", broker_url=REDIS_URL))) as b:
        assert a.app.state.login_limiter.shared
        assert _attempts(a, LIMIT - 1) == [401] * (LIMIT - 1)
        assert _attempts(b, 2) == [401, 429]  # the third attempt, made to the other process
        r = a.post("/api/auth/login", json={"username": "nobody", "password": "wrong"})
        assert r.status_code == 429 and "wait a minute" in r.json()["detail"]
    import redis

    assert list(redis.Redis.from_url(REDIS_URL).scan_iter(f"{redis_prefix}:*"))  # the counts are in Redis


def test_per_user_name_and_per_address_in_redis(redis_prefix):
    one, other = LoginLimiter(f"{LIMIT}/minute", REDIS_URL), LoginLimiter(f"{LIMIT}/minute", REDIS_URL)
    for _ in range(LIMIT):
        one.hit("Coach", "192.0.2.1")
    with pytest.raises(TooManyAttempts):
        other.hit(" coach ", "192.0.2.2")  # the same name (case, spaces) from another address
    with pytest.raises(TooManyAttempts):
        other.hit("someone-else", "192.0.2.1")  # another name from the same address
    other.hit("someone-else", "192.0.2.3")  # neither used up
    one.reset()  # this deployment's counts only
    other.hit("coach", "192.0.2.1")


def test_an_unreachable_redis_does_not_stop_log_ins(tmp_path, caplog):
    """Nothing listens on port 1: log-ins still answer (401, not 500) and are limited in the process.
    (Named as the limiter's storage: a server whose broker does not answer does not start at all.)"""
    with TestClient(create_app(_settings(tmp_path, "a", rate_limit_storage="redis://127.0.0.1:1/0"))) as a:
        assert _attempts(a, LIMIT + 1) == [401] * LIMIT + [429]
    assert "unreachable" in caplog.text
