"""``kneetrack demo``: the normal app with the sample session loaded through the
service layer (stored, processed in the background, truth files attached as
references) before the server starts answering, in a demo club with a demo coach. Idempotent:
a second start finds the session and loads nothing again. Each start makes a one-time log-in link
for the demo coach (``app.state.login_link``, printed by ``kneetrack demo``)."""

from __future__ import annotations

import logging
import secrets
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI
from sqlalchemy import select
from starlette.concurrency import run_in_threadpool

from kneetrack.service import crud, schemas
from kneetrack.service.app import create_app
from kneetrack.service.auth import accounts
from kneetrack.service.auth.links import login_link_path
from kneetrack.service.db import session_scope
from kneetrack.service.models import Athlete, Session, User
from kneetrack.service.settings import Settings, default_samples_dir
from kneetrack.vocab import CALIBRATION_ROLES, FileRole, Role, Side, UserRole

log = logging.getLogger("kneetrack.service.demo")
TRIAL_ORDER = ("walking", "jogging", "running", "squats", "jumps")
DEMO_ATHLETE = "Demo athlete (simulated)"
DEMO_DATE = "2026-01-15"
DEMO_CLUB = "Demo club"
DEMO_COACH = "demo-coach"


def _marker(folder: Path) -> str:
    """The demo session's notes, in the coach's words (the dashboard shows them)."""
    return f"Simulated sample session ({folder.name}) loaded by the demo: not a real athlete."


def _old_marker(folder: Path) -> str:
    """The notes the demo wrote before (data folders made then are still found, not loaded twice)."""
    return f"Simulated sample session loaded from sample_sessions/{folder.name} by `kneetrack demo`."


def demo_coach(db) -> User:
    """The demo club's coach (made on first use; a random password: the log-in link lets them in)."""
    user = accounts.find_user(db, DEMO_COACH)
    if user is None:
        user = accounts.create_user(db, accounts.club_named(db, DEMO_CLUB), DEMO_COACH, secrets.token_urlsafe(24),
                                    UserRole.COACH)
    return user


def _add_file(factory, store, session_id: int, path: Path, role: Role, motion: str, truth: Path | None) -> int:
    with session_scope(factory) as db:
        form = store.stage_local_file(path, FileRole.FILE)
        rec = crud.create_recording(db, demo_coach(db), store, session_id, form, {
            "role": role, "method": "fusion", "motion": motion, "format": "native", "reader_options": {}})
        if truth is not None and truth.exists():
            crud.add_reference(db, store, rec, store.stage_local_file(truth, FileRole.FILE))
        return rec.id


def load_sample_session(app: FastAPI, folder: Path, timeout_s: float = 300.0) -> int | None:
    """Create the demo athlete + session from ``folder`` unless it exists; returns the session id."""
    state = app.state
    factory, store, jobs = state.sessionmaker, state.store, state.jobs
    if not (folder / "still.csv").exists() or not (folder / "aa.csv").exists():
        log.warning("no sample session at %s (still.csv/aa.csv missing); the demo starts empty", folder)
        return None
    marker = _marker(folder)
    with session_scope(factory) as db:
        coach = demo_coach(db)
        existing = db.scalars(select(Session).join(Athlete).where(Session.notes.in_((marker, _old_marker(folder))),
                                                                  Athlete.club_id == coach.club_id)).first()
        if existing is not None:
            return existing.id
        athlete = db.scalars(select(Athlete).where(Athlete.name == DEMO_ATHLETE,
                                                   Athlete.club_id == coach.club_id)).first()
        if athlete is None:
            athlete = crud.create_athlete(db, coach, schemas.AthleteCreate(
                name=DEMO_ATHLETE, notes="Simulated by kneetrack.simulate; not a real person.", side=Side.RIGHT))
        session = crud.create_session(db, coach, schemas.SessionCreate(
            athlete_id=athlete.id, date=DEMO_DATE, notes=marker, side=Side.RIGHT))
        session_id = session.id
    for role in CALIBRATION_ROLES:  # calibrate first, so the trials are processed once, with it
        jobs.submit(_add_file(factory, store, session_id, folder / f"{role}.csv", role, str(role),
                              folder / f"{role}_truth.csv"))
    jobs.wait_idle(timeout_s)
    names = [n for n in TRIAL_ORDER if (folder / f"{n}.csv").exists()]
    names += sorted(p.stem for p in folder.glob("*.csv") if not p.stem.endswith("_truth")
                    and p.stem not in names and p.stem not in CALIBRATION_ROLES)
    for name in names:
        jobs.submit(_add_file(factory, store, session_id, folder / f"{name}.csv", Role.TRIAL, name,
                              folder / f"{name}_truth.csv"))
    jobs.wait_idle(timeout_s)
    return session_id


def _demo_login_link(app: FastAPI) -> str:
    with session_scope(app.state.sessionmaker) as db:
        coach_id = demo_coach(db).id
    return login_link_path(app, coach_id)


def create_demo_app(settings: Settings | None = None, samples_dir: Path | None = None) -> FastAPI:
    """The app of :func:`create_app`, with every folder of ``samples_dir`` loaded at startup."""
    app = create_app(settings)
    base = Path(samples_dir) if samples_dir else default_samples_dir()
    inner = app.router.lifespan_context

    @asynccontextmanager
    async def lifespan(a: FastAPI):
        async with inner(a) as state:
            folders = sorted(p for p in base.iterdir() if p.is_dir()) if base.is_dir() else []
            if not folders:
                log.warning("no sample sessions in %s; the demo starts empty", base)
            for folder in folders:
                sid = await run_in_threadpool(load_sample_session, a, folder)
                if sid is not None:
                    print(f"kneetrack demo: {folder.name} loaded as session {sid} "
                          f"(open /#/sessions/{sid})", flush=True)
            a.state.login_link = await run_in_threadpool(_demo_login_link, a)
            yield state

    app.router.lifespan_context = lifespan
    return app
