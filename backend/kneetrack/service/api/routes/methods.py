"""``GET /api/methods``: the knee-angle methods the dashboard and the API offer.

A minimal version reading ``kneetrack.pipeline.METHODS`` (the estimators' registry replaces it)."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel

from kneetrack.pipeline import METHODS

router = APIRouter(prefix="/methods", tags=["methods"])

_LABELS = {"fusion": "Fusion (default)", "paper": "Paper EKF (Jakob 2013)"}
_NEEDS_CALIBRATION = {"paper"}
_DEFAULT = "fusion"


class MethodPublic(BaseModel):
    name: str
    label: str
    needs_calibration: bool
    default: bool


@router.get("", response_model=list[MethodPublic])
def list_methods():
    return [MethodPublic(name=m, label=_LABELS.get(m, m), needs_calibration=m in _NEEDS_CALIBRATION,
                         default=m == _DEFAULT) for m in METHODS]
