from __future__ import annotations

from fastapi import APIRouter, Query

from kneetrack.service import crud, results, schemas
from kneetrack.service.api.deps import CurrentUser, DbDep, StoreDep

router = APIRouter(prefix="/athletes", tags=["athletes"])


@router.post("", status_code=201, response_model=schemas.AthletePublic)
def create_athlete(body: schemas.AthleteCreate, user: CurrentUser, db: DbDep):
    return crud.athlete_public(db, crud.create_athlete(db, user, body))


@router.get("", response_model=list[schemas.AthletePublic])
def list_athletes(user: CurrentUser, db: DbDep, q: str | None = Query(default=None, description="Part of the name")):
    return [crud.athlete_public(db, a) for a in crud.list_athletes(db, user, q)]


@router.get("/{athlete_id}", response_model=schemas.AthleteDetail)
def get_athlete(athlete_id: int, user: CurrentUser, db: DbDep):
    return crud.athlete_detail(db, crud.get_athlete(db, user, athlete_id))


@router.get("/{athlete_id}/progress", response_model=schemas.ProgressPublic)
def athlete_progress(athlete_id: int, user: CurrentUser, db: DbDep, store: StoreDep, motion: str | None = None,
                     metric: str = "peak_swing_flexion_deg"):
    return results.progress_json(db, user, store, athlete_id, motion, metric)
