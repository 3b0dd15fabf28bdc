"""Pydantic schemas per direction (…Create = request body, …Public = response)."""

from __future__ import annotations

import datetime as dt
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from kneetrack import estimators
from kneetrack.service.api.params import MAX_ID
from kneetrack.vocab import JobStatus, Role, Side

Method = Literal[estimators.names()]  # the registered estimators: a new one is accepted without an edit here


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


# ------------------------------------------------------------------ athletes
class AthleteCreate(_Strict):
    name: str = Field(min_length=1, max_length=200)
    notes: str = Field(default="", max_length=10_000)
    side: Side = Side.RIGHT

    @field_validator("name")
    @classmethod
    def _name_not_blank(cls, v: str) -> str:
        if not v.strip():
            raise ValueError("the athlete needs a name")
        return v.strip()


class AthleteUpdate(_Strict):
    """PATCH: only the fields sent change."""
    name: str | None = Field(default=None, min_length=1, max_length=200)
    notes: str | None = Field(default=None, max_length=10_000)
    side: Side | None = None

    @field_validator("name")
    @classmethod
    def _name_not_blank(cls, v: str | None) -> str | None:
        if v is not None and not v.strip():
            raise ValueError("the athlete needs a name")
        return v.strip() if v is not None else v


class AthletePublic(BaseModel):
    id: int
    name: str
    notes: str
    side: Side
    created_at: dt.datetime
    n_sessions: int


# ------------------------------------------------------------------ sessions
_THRESHOLD = Field(default=None, gt=0, le=100, description=(
    "Both legs: a stride metric is flagged where its limb symmetry index exceeds this many percent "
    "(null: the default 10 %); a change re-flags without processing again"))


class SessionCreate(_Strict):
    athlete_id: int = Field(ge=1, le=MAX_ID)
    date: dt.date
    notes: str = Field(default="", max_length=10_000)
    side: Side = Side.RIGHT
    symmetry_threshold_pct: float | None = _THRESHOLD


class SessionUpdate(_Strict):
    """PATCH: only the fields sent change; a new ``side`` reprocesses the session's recordings."""
    date: dt.date | None = None
    notes: str | None = Field(default=None, max_length=10_000)
    side: Side | None = None
    symmetry_threshold_pct: float | None = _THRESHOLD


class CalibrationPublic(BaseModel):
    status: Literal["accepted"] = "accepted"
    still_recording_id: int | None
    aa_recording_id: int | None
    quality: dict[str, Any]


class SessionPublic(BaseModel):
    id: int
    athlete_id: int
    athlete_name: str
    date: dt.date
    notes: str
    side: Side
    created_at: dt.datetime
    calibration: CalibrationPublic | None
    n_recordings: int
    symmetry_threshold_pct: float  # both legs: the threshold in use (the default 10 % when none was set)


# ---------------------------------------------------------------- recordings
class FilePublic(BaseModel):
    name: str
    size_bytes: int
    sha256: str


class RecordingUpdate(_Strict):
    """PATCH: only the fields sent change; a new ``motion`` label re-runs the analysis."""
    motion: str | None = Field(default=None, max_length=100)
    notes: str | None = Field(default=None, max_length=10_000)


class RecordingQueued(BaseModel):
    id: int
    status: JobStatus


class RecordingPublic(BaseModel):
    id: int
    session_id: int
    role: Role
    motion: str
    notes: str
    format: str
    method: str
    status: JobStatus
    progress_pct: float
    error: str | None
    created_at: dt.datetime
    updated_at: dt.datetime
    files: list[FilePublic]
    calibration_quality: dict[str, Any] | None
    conversion: dict[str, Any] | None
    summary: dict[str, Any] | None
    health: dict[str, Any] | None
    warnings: list[str]
    reference: dict[str, Any] | None
    sensor_labels: list[str] | None = Field(
        default=None, description="A failed file of several sensors: the sensors it holds, to choose the thigh "
        "and the shank from (reprocess with reader_options columns 'thigh=LABEL,shank=LABEL').")
    sensor_format: str | None = Field(default=None, description="The format of that file (with sensor_labels).")


class AthleteDetail(AthletePublic):
    sessions: list[SessionPublic]


class SessionDetail(SessionPublic):
    recordings: list[RecordingPublic]


class ReprocessRequest(_Strict):
    method: Method = estimators.default()
    params: dict[str, Any] | None = None
    format: str | None = Field(default=None, description="Read the stored files as this format instead.")
    reader_options: dict[str, Any] | None = Field(
        default=None, description="columns / acc_unit / gyr_unit / rate_hz for the reader.")


class MethodPublic(BaseModel):
    """One knee-angle method a recording can be processed with (GET /api/methods)."""

    name: str = Field(description="What the API and the command line call it (the 'method' field, --method)")
    label: str = Field(description="How the dashboard names it")
    needs_calibration: bool = Field(description="True: needs the session's still-standing and AA-rotation recordings")
    default: bool = Field(description="True for the method used when none is chosen")
class MethodResultPending(BaseModel):
    """202 of ``GET .../knee-angle?method=``: the angle by that method is being computed."""
    recording_id: int
    method: str
    status: JobStatus
    progress_pct: float
    detail: str


class KneeAngleSeries(BaseModel):
    recording_id: int
    method: str
    t: list[float]
    knee_flexion_deg: list[float | None]  # both legs: the left leg's
    decimated: bool
    n_total: int
    side: Literal["both"] | None = None  # a recording of both legs: the two fields below
    knee_flexion_left_deg: list[float | None] | None = None
    knee_flexion_right_deg: list[float | None] | None = None


class StrideItem(BaseModel):
    model_config = ConfigDict(extra="allow")
    index: int
    t_start_s: float
    t_end_s: float
    range_of_motion_deg: float | None = None


class CyclePublic(BaseModel):
    pct: list[float]
    mean_deg: list[float | None]
    sd_deg: list[float | None]
    curves_deg: list[list[float | None]]


class StridesPublic(BaseModel):
    kind: Literal["gait", "repetitions", "bouts", "none"]  # bouts: cycles of several activities (see the bouts)
    items: list[StrideItem]
    cycle: CyclePublic | None
    activity: str | None = None  # from the bouts: the activity whose cycle this is


class BoutCorrection(BaseModel):
    """One correction of a recording's bouts (docs/api.md, "Bouts")."""

    op: Literal["relabel", "split", "merge", "trim", "reset"] | None = Field(
        None, description="required; optional here only so that a recording not found answers 404 first")
    bout_index: int | None = Field(None, ge=0, description="the bout as listed now (from 0); or give t_s")
    t_s: float | None = Field(None, description="a time inside the bout (s); for split: where to split")
    activity: Literal["standing", "walking", "running", "squats", "jumps", "other"] | None = None
    pace: Literal["jogging", "running"] | None = None
    t_start_s: float | None = Field(None, description="trim: keep from here (s); null: the start")
    t_end_s: float | None = Field(None, description="trim: keep to here (s); null: the end")


class ReferencePublic(BaseModel):
    t: list[float]
    reference_deg: list[float | None]
    estimate_deg: list[float | None]
    error_deg: list[float | None]
    metrics: dict[str, Any]


# ------------------------------------------------------------------ videos (docs/api.md, "Videos")
class VideoPublic(BaseModel):
    id: int
    recording_id: int
    name: str
    size_bytes: int
    sha256: str
    container: Literal["mp4", "mov", "webm"]
    media_type: str
    frame_rate_hz: float | None
    duration_s: float | None
    width_px: int | None
    height_px: int | None
    offset_s: float = Field(description="video time = recording time + offset_s")
    synced_at: dt.datetime | None
    uploaded_by: str
    created_at: dt.datetime
    content_url: str


class VideoUpdate(_Strict):
    offset_s: float | None = Field(default=None, ge=-86_400.0, le=86_400.0,
                                   description="video time = recording time + offset_s")
    frame_rate_hz: float | None = Field(default=None, ge=1.0, le=1000.0)


class ImpactPublic(BaseModel):
    contact_t_s: float
    peak_t_s: float
    peak_m_s2: float
    landing: bool


class SyncSuggestion(BaseModel):
    video_id: int
    recording_id: int
    sensor: str
    impacts: list[ImpactPublic]
    best: int
    event_t_s: float
    offset_s: float
    video_t_s: float
    frame_rate_hz: float | None


class ProgressPoint(BaseModel):
    session_id: int
    date: dt.date
    recording_id: int
    motion: str
    mean: float | None
    sd: float | None
    n: int


class ProgressPublic(BaseModel):
    athlete_id: int
    motion: str | None
    metric: str
    points: list[ProgressPoint]


class HealthPublic(BaseModel):
    status: str
    database: str
    version: str
