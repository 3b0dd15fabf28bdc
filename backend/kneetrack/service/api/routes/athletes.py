from __future__ import annotations

from fastapi import APIRouter, Query, Request, Response

from kneetrack.service import crud, deletion, edits, results, schemas
from kneetrack.service.api.deps import CurrentUser, DbDep, StoreDep
from kneetrack.service.api.params import Id
from kneetrack.service.audit import AuditDep
from kneetrack.vocab import AuditAction

router = APIRouter(prefix="/athletes", tags=["athletes"])


@router.post("", status_code=201, response_model=schemas.AthletePublic)
def create_athlete(body: schemas.AthleteCreate, user: CurrentUser, db: DbDep, audit: AuditDep):
    a = crud.create_athlete(db, user, body)
    audit(db, AuditAction.CHANGE, athlete_id=a.id, target=f"athlete {a.id}", detail={"created": True})
    return crud.athlete_public(db, a)


@router.get("", response_model=list[schemas.AthletePublic])
def list_athletes(user: CurrentUser, db: DbDep, q: str | None = Query(default=None, description="Part of the name")):
    return [crud.athlete_public(db, a) for a in crud.list_athletes(db, user, q)]


@router.get("/{athlete_id}", response_model=schemas.AthleteDetail)
def get_athlete(athlete_id: Id, user: CurrentUser, db: DbDep, audit: AuditDep):
    detail = crud.athlete_detail(db, crud.get_athlete(db, user, athlete_id))
    audit(db, AuditAction.VIEW, athlete_id=athlete_id, target=f"athlete {athlete_id}")
    return detail


@router.patch("/{athlete_id}", response_model=schemas.AthletePublic)
def update_athlete(athlete_id: Id, body: schemas.AthleteUpdate, user: CurrentUser, db: DbDep, audit: AuditDep):
    """Change the athlete's name, notes or usual leg (the leg new sessions start with)."""
    a, changes = edits.update_athlete(db, user, athlete_id, body)
    if changes:
        audit(db, AuditAction.CHANGE, athlete_id=a.id, target=f"athlete {a.id}", detail={"changed": sorted(changes)})
    return crud.athlete_public(db, a)


@router.delete("/{athlete_id}", status_code=204, response_class=Response)
async def delete_athlete(athlete_id: Id, user: CurrentUser, request: Request, audit: AuditDep):
    """Delete the athlete with every session, recording, stored file and live stream of theirs
    (removed from disk); the audit log keeps that it happened."""
    await deletion.delete_athlete(request.app.state, user, athlete_id, audit)
    return Response(status_code=204)


@router.get("/{athlete_id}/progress", response_model=schemas.ProgressPublic)
def athlete_progress(athlete_id: Id, user: CurrentUser, db: DbDep, store: StoreDep, audit: AuditDep,
                     motion: str | None = None, metric: str = "peak_swing_flexion_deg"):
    out = results.progress_json(db, user, store, athlete_id, motion, metric)
    audit(db, AuditAction.VIEW, athlete_id=athlete_id, target=f"athlete {athlete_id} progress")
    return out
