"""Progress of both legs over an athlete's sessions: per recording of a session of both legs,
the left and right means of one stride metric over its paired strides, their limb symmetry
index (Robinson et al. 1987, kneetrack.symmetry) and whether it passes the session's threshold, so
a physiotherapist sees the operated knee catch up. No HTTP here."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session as DbSession

from kneetrack.errors import KneetrackError
from kneetrack.service import bilateral_results
from kneetrack.service.crud import get_athlete
from kneetrack.service.errors import BadRequest
from kneetrack.service.models import Recording, Session, User
from kneetrack.service.storage import FileStore
from kneetrack.symmetry import METRICS
from kneetrack.vocab import JobStatus, Role, Side


def _counts(rec: Recording, data: dict[str, Any], wanted: str) -> bool:
    """Whether the recording counts for ``wanted``: no word, its label, or an activity of its bouts."""
    if not wanted or (rec.motion or "").strip().lower() == wanted:
        return True
    return any(b.get("activity") == wanted for leg in ("left", "right") for b in (data.get("bouts") or {}).get(leg) or [])


def symmetry_progress(db: DbSession, user: User, store: FileStore, athlete_id: int, motion: str | None,
                      metric: str) -> dict[str, Any]:
    """GET /athletes/{id}/symmetry-progress (docs/api.md, "Both legs")."""
    get_athlete(db, user, athlete_id)
    if metric not in METRICS:
        raise BadRequest(f"Unknown symmetry metric '{metric}'. Use one of {', '.join(METRICS)}.")
    stmt = (select(Recording, Session).join(Session, Recording.session_id == Session.id)
            .where(Session.athlete_id == athlete_id, Session.side == Side.BOTH, Recording.status == JobStatus.DONE,
                   Recording.role.in_((Role.TRIAL, Role.CONTINUOUS)))
            .order_by(Session.date, Recording.id))
    wanted = (motion or "").strip().lower()
    points = []
    for rec, ses in db.execute(stmt).all():
        try:
            data = bilateral_results.load(store, rec)
        except KneetrackError:
            continue
        if not _counts(rec, data, wanted):
            continue
        threshold = bilateral_results.threshold_pct(ses)
        sym = bilateral_results.symmetry_of(data, threshold)
        if not sym or not sym.get("overall"):
            continue
        m = sym["overall"]["metrics"][metric]
        points.append({"session_id": ses.id, "date": ses.date.isoformat(), "recording_id": rec.id,
                       "motion": rec.motion or "", "left": m["left"], "right": m["right"], "si_pct": m["si_pct"],
                       "flagged": m["flagged"], "threshold_pct": threshold, "n_pairs": sym["overall"]["n_pairs"]})
    return {"athlete_id": athlete_id, "motion": motion, "metric": metric, "definition": "robinson_1987",
            "points": points}
