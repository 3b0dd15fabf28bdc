from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import text

import kneetrack
from kneetrack.service import schemas
from kneetrack.service.api.deps import DbDep, SettingsDep

router = APIRouter(tags=["health"])


@router.get("/health", response_model=schemas.HealthPublic)
def health(db: DbDep, settings: SettingsDep):
    db.execute(text("SELECT 1"))
    return {"status": "ok", "database": settings.database_kind, "version": kneetrack.__version__}
