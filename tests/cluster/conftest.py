"""Redis (127.0.0.1:6379) for the cluster tests: skipped with the reason when it is not there;
every test gets a random key namespace and its keys are removed afterwards."""

from __future__ import annotations

import pytest

REDIS_URL = "redis://127.0.0.1:6379/0"


@pytest.fixture
def namespace(redis_namespace):
    return redis_namespace


def aioredis():
    import redis.asyncio

    return redis.asyncio.Redis.from_url(REDIS_URL, decode_responses=True)
