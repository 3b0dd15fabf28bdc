"""Routes of sessions of both legs: a recording's left-right symmetry (at its session's
threshold) and an athlete's symmetry over sessions. Behind the API's log-in like every route of
``/api`` (app.py); the lookups are scoped to the user's club (crud)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from kneetrack.service import bilateral_progress, bilateral_results, crud
from kneetrack.service.api.deps import CurrentUser, DbDep, StoreDep
from kneetrack.service.api.params import Id
from kneetrack.service.audit import AuditDep
from kneetrack.service.bilateral_schemas import SymmetryProgressPublic, SymmetryPublic
from kneetrack.service.errors import BadRequest
from kneetrack.symmetry import METRICS
from kneetrack.vocab import AuditAction

router = APIRouter(tags=["both legs"])


@router.get("/recordings/{recording_id}/symmetry", response_model=SymmetryPublic)
def recording_symmetry(recording_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, audit: AuditDep):
    """Each leg's strides, bouts and normalised cycle, and their symmetry at the session's threshold."""
    rec = crud.get_recording(db, user, recording_id)
    if not bilateral_results.is_bilateral(rec):
        raise BadRequest(f"Recording {rec.id} is of one leg; the symmetry is of sessions of both legs.")
    out = bilateral_results.symmetry_json(store, rec)
    audit(db, AuditAction.VIEW, athlete_id=rec.session.athlete_id, target=f"recording {rec.id} symmetry")
    return out


@router.get("/athletes/{athlete_id}/symmetry-progress", response_model=SymmetryProgressPublic)
def symmetry_progress(athlete_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, audit: AuditDep,
                      motion: str | None = None,
                      metric: Annotated[str, Query(description=f"one of {', '.join(METRICS)}")] = METRICS[0]):
    """Per recording of the athlete's sessions of both legs: left, right and their symmetry index."""
    out = bilateral_progress.symmetry_progress(db, user, store, athlete_id, motion, metric)
    audit(db, AuditAction.VIEW, athlete_id=athlete_id, target=f"athlete {athlete_id} symmetry progress")
    return out
