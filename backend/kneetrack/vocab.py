"""The vocabularies: every word the core, the service, the live sessions, the schemas and the
database share, spelled once. Each is a ``str`` enum, so a member compares equal to its value
(``Role.STILL == "still"``), serialises as it (JSON, SQL) and can be built from it
(``Role("still")``); ``values()`` lists them for error messages and JSON schemas."""

from __future__ import annotations

import enum


class _Words(str, enum.Enum):
    """A vocabulary: members are their own words (``str(Role.STILL) == "still"``)."""

    def __str__(self) -> str:
        return self.value

    @classmethod
    def values(cls) -> tuple[str, ...]:
        return tuple(m.value for m in cls)


class Side(_Words):
    """The leg the sensors are on: one leg (two sensors), or both (four sensors: a bilateral
    session, ``kneetrack.bilateral``)."""
    LEFT = "left"
    RIGHT = "right"
    BOTH = "both"

    @property
    def is_bilateral(self) -> bool:
        return self is Side.BOTH


LEGS = (Side.LEFT, Side.RIGHT)  # the sides a one-leg recording (and each leg of a bilateral one) may have


class Segment(_Words):
    """The body segment a sensor is strapped to."""
    THIGH = "thigh"
    SHANK = "shank"


class Role(_Words):
    """What a recording is in its session: the calibration's still standing and AA rotation, a
    trial of one motion, or a continuous recording with still + AA found inside it."""
    STILL = "still"
    AA = "aa"
    TRIAL = "trial"
    CONTINUOUS = "continuous"

    @property
    def is_calibration(self) -> bool:
        return self in (Role.STILL, Role.AA)


CALIBRATION_ROLES = (Role.STILL, Role.AA)


class FileRole(_Words):
    """What an uploaded file is in its recording: one file holding both sensors (both legs' four in a
    bilateral session), one sensor's of a one-leg pair, or one of a bilateral session's four sensors."""
    FILE = "file"
    THIGH = "thigh"
    SHANK = "shank"
    LEFT_THIGH = "left_thigh"
    LEFT_SHANK = "left_shank"
    RIGHT_THIGH = "right_thigh"
    RIGHT_SHANK = "right_shank"


PAIR_FILE_ROLES = (FileRole.THIGH, FileRole.SHANK)  # one leg's two sensor files
BILATERAL_FILE_ROLES = (FileRole.LEFT_THIGH, FileRole.LEFT_SHANK, FileRole.RIGHT_THIGH, FileRole.RIGHT_SHANK)


class JobStatus(_Words):
    """Where a recording's processing job stands."""
    QUEUED = "queued"
    PROCESSING = "processing"
    DONE = "done"
    FAILED = "failed"

    @property
    def is_pending(self) -> bool:
        return self in (JobStatus.QUEUED, JobStatus.PROCESSING)

    @property
    def is_finished(self) -> bool:
        return self in (JobStatus.DONE, JobStatus.FAILED)


class Phase(_Words):
    """Where a live session stands (docs/protocol.md, "Phases")."""
    IDLE = "idle"
    STILL = "still"
    STILL_DONE = "still_done"
    AA = "aa"
    CALIBRATING = "calibrating"
    REVIEW = "review"
    READY = "ready"
    MOTION_CALIBRATING = "motion_calibrating"
    LIVE = "live"
    STOPPING = "stopping"
    STOPPED = "stopped"


class PhaseRequest(_Words):
    """What a coach's browser may ask a live session to do (POST .../phase)."""
    STILL = "still"
    AA = "aa"
    ACCEPT = "accept"
    REDO = "redo"
    MOTION = "motion"
    LIVE = "live"
    STOP = "stop"


class SampleTiming(_Words):
    """What a sample's value stands for: the value at its time stamp, or the mean over the
    interval before it (Xsens devices' strapdown integration)."""
    AT_TIME_STAMPS = "at_time_stamps"
    INTERVAL_MEAN = "interval_mean"


class UserRole(_Words):
    """What a user may do in their club: manage its users (admin), work with its athletes'
    sessions, recordings and live sessions (coach), or read their own sessions (athlete)."""
    ADMIN = "admin"
    COACH = "coach"
    ATHLETE = "athlete"


class TokenKind(_Words):
    """What a stored token opens: a user's log-in session (cookie or bearer), one live session's
    ingest socket (a sensor gateway), the first admin's set-up, or a one-time log-in link."""
    SESSION = "session"
    GATEWAY = "gateway"
    SETUP = "setup"
    LOGIN_LINK = "login_link"


class AuditAction(_Words):
    """What an audit event records was done with an athlete's data."""
    VIEW = "view"
    UPLOAD = "upload"
    CHANGE = "change"
    EXPORT = "export"
    DELETE = "delete"
    LOGIN = "login"
    LOGIN_FAILED = "login_failed"
    LOGOUT = "logout"
    USER = "user"  # a user added, changed or removed
