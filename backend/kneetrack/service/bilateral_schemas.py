"""Response schemas of the routes of sessions of both legs (docs/api.md, "Both legs")."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict


class LegPublic(BaseModel):
    model_config = ConfigDict(extra="allow")
    strides: list[dict[str, Any]]
    stride_summary: dict[str, Any] | None
    strides_error: str | None = None
    cycle: dict[str, Any] | None
    bouts: list[dict[str, Any]]
    calibration_quality: dict[str, Any] | None
    reference: dict[str, Any] | None


class LegsPublic(BaseModel):
    left: LegPublic
    right: LegPublic


class SymmetryPublic(BaseModel):
    recording_id: int
    threshold_pct: float
    symmetry: dict[str, Any] | None  # kneetrack.symmetry.symmetry(); None without gait strides of both legs
    # kneetrack.symmetry_reps.repetition_symmetry() of the squat and jump bouts; None without repetitions of both legs
    repetition_symmetry: dict[str, Any] | None = None
    legs: LegsPublic


class SymmetryPoint(BaseModel):
    session_id: int
    date: str
    recording_id: int
    motion: str
    left: float
    right: float
    si_pct: float | None
    flagged: bool
    threshold_pct: float
    n_pairs: int


class SymmetryProgressPublic(BaseModel):
    athlete_id: int
    motion: str | None
    metric: str
    definition: str
    points: list[SymmetryPoint]
