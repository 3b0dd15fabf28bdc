"""SQLAlchemy 2.0 ORM models. JSON columns hold the core's JSON-safe reports
(summary, quality, health); angle series live in files (see storage.py)."""

from __future__ import annotations

import datetime as dt
import enum
from typing import Any

from sqlalchemy import JSON, BigInteger, Boolean, Date, DateTime, Float, ForeignKey, Integer, String, Text
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship
from sqlalchemy.schema import UniqueConstraint
from sqlalchemy.types import TypeDecorator

from kneetrack.vocab import AuditAction, FileRole, JobStatus, Role, Side, TokenKind, UserRole


def utcnow() -> dt.datetime:
    return dt.datetime.now(dt.timezone.utc)


class Words(TypeDecorator):
    """A vocabulary of kneetrack.vocab stored as its words in a VARCHAR column: written as the
    value, read back as the member (so rows compare equal to plain strings too)."""

    impl = String
    cache_ok = True

    def __init__(self, vocabulary: type[enum.Enum], length: int):
        super().__init__(length)
        self.vocabulary = vocabulary

    def process_bind_param(self, value, dialect):
        return None if value is None else self.vocabulary(value).value

    def process_result_value(self, value, dialect):
        return None if value is None else self.vocabulary(value)


# SQLite without AUTOINCREMENT hands a deleted newest row's id out again (Postgres sequences never do)
NEVER_REUSE_IDS = {"sqlite_autoincrement": True}


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class Club(Base):
    """A club: the unit of access. Every athlete belongs to one; a user sees only their club's data."""

    __tablename__ = "clubs"
    __table_args__ = NEVER_REUSE_IDS

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    users: Mapped[list[User]] = relationship(back_populates="club", cascade="all, delete-orphan")


class User(Base):
    """A person who logs in: an admin, coach or athlete of one club (``athlete_id``: the athlete
    an athlete-user is; their own sessions are all they can read)."""

    __tablename__ = "users"
    __table_args__ = NEVER_REUSE_IDS

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    club_id: Mapped[int] = mapped_column(ForeignKey("clubs.id", ondelete="CASCADE"), index=True)
    username: Mapped[str] = mapped_column(String(100), unique=True)
    password_hash: Mapped[str] = mapped_column(String(255))
    role: Mapped[UserRole] = mapped_column(Words(UserRole, 20))
    athlete_id: Mapped[int | None] = mapped_column(ForeignKey("athletes.id", ondelete="SET NULL"), nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    password_changed_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    club: Mapped[Club] = relationship(back_populates="users")


class Token(Base):
    """A secret handed out (a log-in session, a gateway's ingest token, the set-up link, a log-in
    link). Only its SHA-256 is stored; it expires, and it can be revoked."""

    __tablename__ = "tokens"
    __table_args__ = NEVER_REUSE_IDS

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    kind: Mapped[TokenKind] = mapped_column(Words(TokenKind, 20), index=True)
    token_sha256: Mapped[str] = mapped_column(String(64), unique=True)
    user_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), nullable=True, index=True)
    session_id: Mapped[int | None] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"), nullable=True,
                                                   index=True)  # a gateway token's live session
    label: Mapped[str] = mapped_column(String(200), default="")
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    expires_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    revoked_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    last_used_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    address: Mapped[str] = mapped_column(String(100), default="")  # where it was created from


class AuditEvent(Base):
    """Who did what with which athlete's data, when, from where. Keeps names, not foreign keys:
    the event outlives the user and the athlete (a deletion is recorded, its data is not)."""

    __tablename__ = "audit_events"
    __table_args__ = NEVER_REUSE_IDS

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    club_id: Mapped[int | None] = mapped_column(Integer, nullable=True, index=True)
    user_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    username: Mapped[str] = mapped_column(String(100), default="")
    action: Mapped[AuditAction] = mapped_column(Words(AuditAction, 20))
    athlete_id: Mapped[int | None] = mapped_column(Integer, nullable=True, index=True)
    target: Mapped[str] = mapped_column(String(200), default="")  # e.g. "recording 12"
    address: Mapped[str] = mapped_column(String(100), default="")
    detail: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


class Athlete(Base):
    __tablename__ = "athletes"
    __table_args__ = NEVER_REUSE_IDS

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    club_id: Mapped[int] = mapped_column(ForeignKey("clubs.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(200), index=True)
    notes: Mapped[str] = mapped_column(Text, default="")
    side: Mapped[Side] = mapped_column(Words(Side, 5), default=Side.RIGHT)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    sessions: Mapped[list[Session]] = relationship(
        back_populates="athlete", cascade="all, delete-orphan", order_by="Session.date"
    )


class Session(Base):
    __tablename__ = "sessions"
    __table_args__ = NEVER_REUSE_IDS

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    athlete_id: Mapped[int] = mapped_column(ForeignKey("athletes.id", ondelete="CASCADE"), index=True)
    date: Mapped[dt.date] = mapped_column(Date)
    notes: Mapped[str] = mapped_column(Text, default="")
    side: Mapped[Side] = mapped_column(Words(Side, 5), default=Side.RIGHT)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    # The accepted calibration (Calibration.to_dict()), its quality and where it came from.
    calibration: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    calibration_quality: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    calibration_still_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    calibration_aa_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    # Incremented on every accepted calibration; trials remember the version they used.
    calibration_version: Mapped[int] = mapped_column(Integer, default=0)
    # Both legs: |symmetry index| above this flags a stride metric (None: the default 10 %).
    symmetry_threshold_pct: Mapped[float | None] = mapped_column(Float, nullable=True)

    athlete: Mapped[Athlete] = relationship(back_populates="sessions")
    recordings: Mapped[list[Recording]] = relationship(
        back_populates="session", cascade="all, delete-orphan", order_by="Recording.id"
    )


class Recording(Base):
    __tablename__ = "recordings"
    __table_args__ = NEVER_REUSE_IDS

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"), index=True)
    role: Mapped[Role] = mapped_column(Words(Role, 20))
    motion: Mapped[str] = mapped_column(String(100), default="")
    notes: Mapped[str] = mapped_column(Text, default="")
    format: Mapped[str] = mapped_column(String(40), default="auto")
    method: Mapped[str] = mapped_column(String(20), default="fusion")
    params: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    reader_options: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    status: Mapped[JobStatus] = mapped_column(Words(JobStatus, 20), default=JobStatus.QUEUED, index=True)
    progress_pct: Mapped[float] = mapped_column(Float, default=0.0)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow, onupdate=utcnow)
    # Results (null until processed)
    parsed: Mapped[bool] = mapped_column(Boolean, default=False)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    calibration_quality: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    conversion: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    health: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    warnings: Mapped[list[Any]] = mapped_column(JSON, default=list)
    reference_metrics: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    result_method: Mapped[str | None] = mapped_column(String(20), nullable=True)
    calibration_version_used: Mapped[int | None] = mapped_column(Integer, nullable=True)
    # Incremented on every (re)queue; a job only writes results for the generation it claimed.
    job_generation: Mapped[int] = mapped_column(Integer, default=0)
    # Claims of this generation so far (job_work.py): bounded by Settings.job_max_attempts.
    job_attempts: Mapped[int] = mapped_column(Integer, default=0)

    session: Mapped[Session] = relationship(back_populates="recordings")
    files: Mapped[list[StoredFile]] = relationship(
        back_populates="recording", cascade="all, delete-orphan", order_by="StoredFile.id"
    )
    method_results: Mapped[list[MethodResult]] = relationship(
        back_populates="recording", cascade="all, delete-orphan", order_by="MethodResult.id"
    )
    videos: Mapped[list[Video]] = relationship(
        back_populates="recording", cascade="all, delete-orphan", order_by="Video.id"
    )

    @property
    def input_files(self) -> list[StoredFile]:
        """The files as received for processing (one file, or thigh + shank), in upload order."""
        return [f for f in self.files if f.is_input]

    @property
    def reference_files(self) -> list[StoredFile]:
        """The accepted reference angle files, oldest first."""
        return [f for f in self.files if f.role == StoredFile.REFERENCE]


class MethodResult(Base):
    """A recording's angle computed with another method than its own, for a comparison
    (``GET .../knee-angle?method=``): a queued job like the recording's processing, for one
    generation of the recording (a reprocess makes it stale)."""

    __tablename__ = "method_results"
    __table_args__ = (UniqueConstraint("recording_id", "method"), NEVER_REUSE_IDS)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    recording_id: Mapped[int] = mapped_column(ForeignKey("recordings.id", ondelete="CASCADE"), index=True)
    method: Mapped[str] = mapped_column(String(20))
    job_generation: Mapped[int] = mapped_column(Integer)  # the recording's generation it was computed for
    job_attempts: Mapped[int] = mapped_column(Integer, default=0)  # claims of this generation so far
    status: Mapped[JobStatus] = mapped_column(Words(JobStatus, 20), default=JobStatus.QUEUED, index=True)
    progress_pct: Mapped[float] = mapped_column(Float, default=0.0)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    updated_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow, onupdate=utcnow)

    recording: Mapped[Recording] = relationship(back_populates="method_results")


class StoredFile(Base):
    """One file as received: ``role`` is a FileRole (inputs), ``reference``, or ``reference_rejected``
    (a reference file that could not be read, kept as received)."""

    __tablename__ = "stored_files"
    __table_args__ = NEVER_REUSE_IDS
    REFERENCE = "reference"
    REFERENCE_REJECTED = "reference_rejected"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    recording_id: Mapped[int] = mapped_column(ForeignKey("recordings.id", ondelete="CASCADE"), index=True)
    role: Mapped[str] = mapped_column(String(20))
    name: Mapped[str] = mapped_column(String(255))
    rel_path: Mapped[str] = mapped_column(String(500))
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    sha256: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    recording: Mapped[Recording] = relationship(back_populates="files")

    @property
    def is_input(self) -> bool:
        return self.role in FileRole.values()


class Video(Base):
    """A video of a recording (a phone's MP4/MOV or a WebM), kept as received under the recording's
    folder. ``offset_s`` places it on the sensors' clock: video time = recording time + offset_s
    (``synced_at``: when a coach last set it). The frame rate is read from the file's headers at
    upload (null when they do not say it). ``uploaded_by`` keeps the name: the video outlives its
    uploader's account."""

    __tablename__ = "videos"
    __table_args__ = NEVER_REUSE_IDS

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    recording_id: Mapped[int] = mapped_column(ForeignKey("recordings.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(255))
    rel_path: Mapped[str] = mapped_column(String(500))
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    sha256: Mapped[str] = mapped_column(String(64))
    container: Mapped[str] = mapped_column(String(10))  # mp4, mov, webm, mkv (from the file's first bytes)
    media_type: Mapped[str] = mapped_column(String(40))
    frame_rate_hz: Mapped[float | None] = mapped_column(Float, nullable=True)
    duration_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    width_px: Mapped[int | None] = mapped_column(Integer, nullable=True)
    height_px: Mapped[int | None] = mapped_column(Integer, nullable=True)
    offset_s: Mapped[float] = mapped_column(Float, default=0.0)
    synced_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    uploaded_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"), nullable=True)
    uploaded_by: Mapped[str] = mapped_column(String(100), default="")
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    recording: Mapped[Recording] = relationship(back_populates="videos")
