"""Log-in rate limits (the ``limits`` library): per user name and per client address.

Where the counts live (:func:`storage_uri`): ``Settings.rate_limit_storage`` when it is set; else the
broker's Redis (``Settings.broker_url``), so that every server process of a deployment counts the
same attempts (keys under :data:`KEY_PREFIX`); else in this process's memory (the laptop default).
A shared storage that cannot be reached does not stop log-ins: the attempts are then counted in
this process's memory (each process limits on its own) until it answers again.
"""

from __future__ import annotations

import logging

from limits import parse
from limits.errors import StorageError
from limits.storage import MemoryStorage, storage_from_string
from limits.strategies import MovingWindowRateLimiter

from kneetrack.service.errors import ServiceError

log = logging.getLogger(__name__)

KEY_PREFIX = "kneetrack-login"  # the Redis keys: KEY_PREFIX:LIMITER/login-user/<name>/...
REDIS_TIMEOUT_S = 1.0  # a log-in does not wait longer than this for an unreachable Redis


class TooManyAttempts(ServiceError):
    status_code = 429


def storage_uri(settings) -> str:
    """The `limits` storage for ``settings``: rate_limit_storage, else broker_url, else memory://."""
    return settings.rate_limit_storage or settings.broker_url or "memory://"


def _storage(uri: str, key_prefix: str):
    scheme = uri.split("://", 1)[0]
    options: dict = {}
    if scheme.startswith(("redis", "valkey")):
        options["key_prefix"] = key_prefix
    if scheme in ("redis", "rediss", "valkey", "valkeys"):
        options.update(socket_connect_timeout=REDIS_TIMEOUT_S, socket_timeout=REDIS_TIMEOUT_S)
    return storage_from_string(uri, wrap_exceptions=True, **options)


class LoginLimiter:
    def __init__(self, limit: str = "10/minute", storage_uri: str = "memory://", *, key_prefix: str | None = None):
        self.limit = parse(limit)
        self.storage_uri = storage_uri
        self.limiter = MovingWindowRateLimiter(_storage(storage_uri, key_prefix or KEY_PREFIX))
        self._local: MovingWindowRateLimiter | None = None  # while a shared storage is unreachable

    @property
    def shared(self) -> bool:
        """True when the counts are in a storage other processes see (not this process's memory)."""
        return not isinstance(self.limiter.storage, MemoryStorage)

    def hit(self, username: str, address: str) -> None:
        """Count one attempt for the name and for the address; TooManyAttempts when either is used up."""
        name, addr = username.strip().lower()[:100], address or "-"
        try:
            ok = self._hit(self.limiter, name, addr)
            if self._local is not None:
                log.warning("the log-in rate limit storage answers again; counting there")
                self._local = None
        except StorageError as exc:
            if self._local is None:
                log.warning("the log-in rate limit storage is unreachable (%s); counting in this process "
                            "until it answers", type(exc.storage_error).__name__)
                self._local = MovingWindowRateLimiter(MemoryStorage())
            ok = self._hit(self._local, name, addr)
        if not ok:
            raise TooManyAttempts("Too many log-in attempts; wait a minute and try again.")

    def _hit(self, limiter: MovingWindowRateLimiter, name: str, addr: str) -> bool:
        ok_user = limiter.hit(self.limit, "login-user", name)
        ok_addr = limiter.hit(self.limit, "login-address", addr)
        return ok_user and ok_addr

    def reset(self) -> None:
        """Forget every count (of this deployment: the keys under its prefix)."""
        self.limiter.storage.reset()
        self._local = None
