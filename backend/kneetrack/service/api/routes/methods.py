"""``GET /api/methods``: the knee-angle methods (registered estimators) a recording can be processed with."""

from __future__ import annotations

from fastapi import APIRouter

from kneetrack import estimators
from kneetrack.service import schemas

router = APIRouter(prefix="/methods", tags=["methods"])


@router.get("", response_model=list[schemas.MethodPublic])
def list_methods():
    """Every method, the default first: what the dashboard offers and the ``method`` fields accept."""
    return [{"name": e.name, "label": e.label, "needs_calibration": e.needs_calibration,
             "default": e.name == estimators.default()} for e in estimators.registered()]
