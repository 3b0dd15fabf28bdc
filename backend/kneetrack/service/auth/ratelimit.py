"""Log-in rate limits (the ``limits`` library): per user name and per client address.

The storage comes from ``Settings.rate_limit_storage``: in memory by default (one process),
``redis://...`` for several workers.
"""

from __future__ import annotations

from limits import parse
from limits.storage import storage_from_string
from limits.strategies import MovingWindowRateLimiter

from kneetrack.service.errors import ServiceError


class TooManyAttempts(ServiceError):
    status_code = 429


class LoginLimiter:
    def __init__(self, limit: str = "10/minute", storage_uri: str = "memory://"):
        self.limit = parse(limit)
        self.limiter = MovingWindowRateLimiter(storage_from_string(storage_uri))

    def hit(self, username: str, address: str) -> None:
        """Count one attempt for the name and for the address; TooManyAttempts when either is used up."""
        ok_user = self.limiter.hit(self.limit, "login-user", username.strip().lower()[:100])
        ok_addr = self.limiter.hit(self.limit, "login-address", address or "-")
        if not (ok_user and ok_addr):
            raise TooManyAttempts("Too many log-in attempts; wait a minute and try again.")

    def reset(self) -> None:
        self.limiter.storage.reset()
