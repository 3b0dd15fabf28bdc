"""Redis (127.0.0.1:6379) for the cluster tests: skipped with the reason when it is not there;
every test gets a random key namespace and its keys are removed afterwards."""

from __future__ import annotations

import uuid

import pytest

REDIS_URL = "redis://127.0.0.1:6379/0"


def redis_reason() -> str | None:
    try:
        import redis
    except ImportError:
        return "the redis package is not installed (pip install redis)"
    try:
        redis.Redis.from_url(REDIS_URL, socket_connect_timeout=2).ping()
    except Exception as exc:
        return f"Redis at 127.0.0.1:6379 is not reachable ({exc}); the live cluster needs it"
    return None


@pytest.fixture
def namespace():
    reason = redis_reason()
    if reason:
        pytest.skip(reason)
    import redis

    ns = f"kt-test-{uuid.uuid4().hex[:10]}"
    yield ns
    client = redis.Redis.from_url(REDIS_URL)
    keys = list(client.scan_iter(f"{ns}:*"))
    if keys:
        client.delete(*keys)
    client.close()


def aioredis():
    import redis.asyncio

    return redis.asyncio.Redis.from_url(REDIS_URL, decode_responses=True)
