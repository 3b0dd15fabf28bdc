"""The service's settings: one pydantic-settings class, read once.

Every field can be set from the environment with the ``KNEETRACK_`` prefix,
e.g. ``KNEETRACK_DATABASE_URL=postgresql+psycopg2://...`` or ``KNEETRACK_MAX_UPLOAD_MB=100``.
"""

from __future__ import annotations

import ipaddress
import json
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


def shipped_dir(name: str) -> Path:
    """The repository folder ``name`` (``frontend`` or ``sample_sessions``) wherever it is:
    inside the package as ``kneetrack/_<name>`` when installed from a wheel (setup.py copies
    it there), else the checkout's own folder (an editable install, or ``PYTHONPATH=backend``)."""
    packaged = resources.files("kneetrack") / f"_{name}"
    if packaged.is_dir():
        return Path(packaged)
    return Path(__file__).resolve().parents[3] / name  # the repository root, from backend/kneetrack/service


def _default_frontend_dir() -> Path:
    return shipped_dir("frontend")


def default_samples_dir() -> Path:
    """The sample sessions ``kneetrack demo`` loads unless given ``--samples``."""
    return shipped_dir("sample_sessions")


LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")


def _is_ip_or_network(text: str) -> bool:
    try:
        ipaddress.ip_network(text.strip(), strict=False)
    except ValueError:
        return False
    return True


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="KNEETRACK_", extra="ignore")

    data_dir: Path = Field(default=Path("./kneetrack-data"), description="Uploaded files, results, SQLite db.")
    database_url: str = Field(default="", description="SQLAlchemy URL; default SQLite in data_dir.")
    max_upload_mb: float = Field(default=600.0, gt=0, description="Largest accepted upload (all files of one request).")
    max_video_mb: float = Field(default=4096.0, gt=0, description="Largest accepted video (a phone's minutes "
                                "of 4K are a few GB); streamed to disk, never held in memory.")
    frontend_dir: Path = Field(default_factory=_default_frontend_dir)
    workers: int = Field(default=1, ge=1, le=16, description="Background processing threads.")
    database_schema: str | None = Field(default=None, description="PostgreSQL schema (tests use a private one).")
    run_migrations: bool = True
    resume_jobs: bool = Field(default=True, description="Re-queue queued/processing recordings on startup.")
    allowed_hosts: Annotated[list[str], NoDecode] = Field(
        default_factory=lambda: list(LOOPBACK_HOSTS),
        description="Host headers answered (others get 400); comma-separated in the environment, "
                    "'*.example.org' for subdomains, '*' for any.")
    allowed_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Origins (scheme://host[:port]) besides the server's own whose pages may change data "
                    "or open WebSockets; comma-separated in the environment.")
    max_form_fields: int = Field(default=64, ge=1, description="Most text fields in one upload form.")
    max_form_field_bytes: int = Field(default=256 * 1024, ge=1024,
                                      description="Most bytes of all text fields of one upload form together.")
    max_angle_points: int = Field(default=50_000, ge=2,
                                  description="Most points of a knee-angle JSON answer (more: ask for CSV).")

    @field_validator("allowed_hosts", "allowed_origins", mode="before")
    @classmethod
    def _split_list(cls, value: Any) -> Any:
        if isinstance(value, str):
            value = value.strip()
            if value.startswith("["):
                return json.loads(value)
            return [v.strip() for v in value.split(",") if v.strip()]
        return value
    # a club's deployment (docs/deployment.md): unset = everything in this one process
    broker_url: str = Field(
        default="",
        description="redis://host:6379/0: processing jobs go to `kneetrack worker` processes through it and "
                    "live sessions are shared between several server processes (a lease per session, viewers "
                    "and phase requests through pub/sub). Empty: jobs in this process's thread pool, live "
                    "sessions in this process only (the laptop default).")
    # the task queue of a club's deployment (job_queue.py, `kneetrack worker`, docs/workers.md)
    job_max_attempts: int = Field(
        default=3, ge=1, le=20,
        description="Tries of a processing job before it is marked failed with its reason: unexpected errors "
                    "and workers killed mid-job count, bad input fails at once.")
    worker_heartbeat_s: float = Field(
        default=10.0, ge=0.5, le=3600.0,
        description="A worker not heard from for this long is taken for dead and its jobs go to another worker.")
    broker_namespace: str = Field(
        default="kneetrack", pattern=r"^[A-Za-z0-9_.-]+$",
        description="Prefix of every Redis key kneetrack writes (two deployments can share one Redis).")
    live_lease_s: float = Field(
        default=3.0, gt=0.2, le=60.0,
        description="How long a server process's claim on a live session lasts without renewal (renewed every "
                    "third of it): a dead process's live sessions move to another one after at most this.")
    live_strides_process: bool = Field(
        default=True,
        description="Segment the live strides in a helper process beside each server process (its numpy work then "
                    "never holds the server's GIL while live angles wait); false: in a thread of the server.")
    # accounts (kneetrack.service.auth)
    session_hours: float = Field(default=12.0, gt=0, description="How long a log-in lasts.")
    gateway_token_days: float = Field(default=30.0, gt=0, description="How long a gateway's ingest token lasts.")
    link_minutes: float = Field(default=60.0, gt=0, description="How long a set-up or log-in link lasts.")
    login_rate_limit: str = Field(default="10/minute", description="Log-in attempts per user name and per address.")
    rate_limit_storage: str = Field(default="", description="`limits` storage URI of the log-in counts, e.g. "
                                    "redis://host:6379. Empty: the broker's Redis when broker_url is set (every "
                                    "server process counts the same attempts), else memory:// (this process).")
    # how `kneetrack serve` runs (docs/deployment.md)
    serve_workers: int = Field(
        default=1, ge=1, le=64,
        description="Server processes `kneetrack serve` starts on its port (`--workers`); more than one needs "
                    "broker_url (live sessions and jobs are then shared through the broker).")
    forwarded_allow_ips: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Addresses or networks (10.0.0.5, 172.30.57.0/24) of the reverse proxies whose "
                    "X-Forwarded-For and X-Forwarded-Proto are believed: the client's address (log-in limits, "
                    "the audit log) and https. Empty (the default): never believed, from anyone; '*': from any "
                    "peer (only when nothing but the proxy can reach the port).")

    @field_validator("forwarded_allow_ips", mode="before")
    @classmethod
    def _proxy_addresses(cls, value: Any) -> Any:
        value = cls._split_list(value)
        for item in value if isinstance(value, list) else ():
            if item != "*" and not _is_ip_or_network(str(item)):
                raise ValueError(f"{item!r} is not an IP address or network: list the reverse proxy's address as "
                                 "the server sees it (e.g. 127.0.0.1, 10.0.0.5 or 172.30.57.0/24), not a host name")
        return value

    @model_validator(mode="after")
    def _fill_defaults(self) -> Settings:
        self.data_dir = Path(self.data_dir).expanduser().resolve()
        if not self.database_url:
            self.database_url = f"sqlite:///{self.data_dir / 'kneetrack.db'}"
        return self

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)

    @property
    def max_video_bytes(self) -> int:
        return int(self.max_video_mb * 1024 * 1024)

    @property
    def database_kind(self) -> str:
        """'sqlite' or 'postgresql' (the dialect name, for /health)."""
        return self.database_url.split(":", 1)[0].split("+", 1)[0]


@lru_cache
def get_settings() -> Settings:
    return Settings()
