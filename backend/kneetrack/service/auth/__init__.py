"""Accounts and access control: passwords (Argon2), tokens (only their SHA-256 stored),
log-in rate limits, and the checks every route and WebSocket goes through (:mod:`.access`)."""
