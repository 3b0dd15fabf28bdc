"""Shared pytest fixtures."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# The service answers only the Host names it is configured for (loopback by default); Starlette's
# TestClient sends "Host: testserver". Tests of the default set allowed_hosts themselves.
os.environ.setdefault("KNEETRACK_ALLOWED_HOSTS", "127.0.0.1,localhost,::1,testserver")


def shared_data_dir() -> Path | None:
    """../shared/data beside the checkout (or $KNEETRACK_SHARED/data), if present."""
    for cand in (os.environ.get("KNEETRACK_SHARED"), REPO.parent / "shared", Path("/work/shared")):
        if cand and (Path(cand) / "data").is_dir():
            return Path(cand) / "data"
    return None


@pytest.fixture(scope="session")
def shared_data() -> Path:
    d = shared_data_dir()
    if d is None:
        pytest.skip("../shared/data is not present on this machine (validation data is not shipped with the repo)")
    return d


def pytest_collection_modifyitems(config, items):
    """Run the browser tests last: Playwright's sync API keeps an asyncio loop running in the
    main thread for the rest of the session, which would break tests that call asyncio.run."""
    items.sort(key=lambda item: "/e2e/" in str(item.fspath).replace("\\", "/"))


REDIS_URL = "redis://127.0.0.1:6379/0"  # the machine's Redis (the club deployment's tests)


@pytest.fixture
def redis_namespace():
    """A private Redis key prefix (other test runs share the server), its keys deleted afterwards;
    the test is skipped, saying why, where Redis is not installed or not running."""
    try:
        import redis

        client = redis.Redis.from_url(REDIS_URL, socket_connect_timeout=2)
        client.ping()
    except Exception as exc:
        pytest.skip(f"Redis at 127.0.0.1:6379 is not reachable ({exc}); start redis-server to run this test")
    ns = f"kt-test-{uuid.uuid4().hex[:10]}"
    yield ns
    keys = list(client.scan_iter(match=f"{ns}:*"))
    if keys:
        client.delete(*keys)
    client.close()
