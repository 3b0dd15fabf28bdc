"""Service functions behind the routes: database reads/writes and the
conversion of ORM rows to the public schemas. No HTTP here.

Every lookup takes the user and is scoped to what they may see (their club's athletes; an
athlete's account: only their own): an id of another club is NotFound, like a missing id."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session as DbSession

from kneetrack import estimators
from kneetrack.io import registry
from kneetrack.service import schemas
from kneetrack.service.auth.access import athlete_visible
from kneetrack.service.bilateral_inputs import check_bilateral_files
from kneetrack.service.errors import BadRequest, Conflict, NotFound
from kneetrack.service.job_inputs import mark_queued
from kneetrack.service.models import Athlete, Recording, Session, StoredFile, User
from kneetrack.service.reader_options import (
    PARAM_FIELDS,
    READER_OPTION_FIELDS,
    validate_params,
    validate_reader_options,
)
from kneetrack.service.storage import FileStore, ReceivedForm
from kneetrack.symmetry import SymmetryParams
from kneetrack.vocab import BILATERAL_FILE_ROLES, FileRole, JobStatus, Role, Side, UserRole

DEFAULT_SYMMETRY_THRESHOLD_PCT = SymmetryParams().threshold_pct


def _utc(value: dt.datetime) -> dt.datetime:
    """SQLite returns naive datetimes; they are UTC."""
    return value if value.tzinfo else value.replace(tzinfo=dt.timezone.utc)


# ------------------------------------------------------------------ athletes
def athlete_public(db: DbSession, a: Athlete) -> schemas.AthletePublic:
    n = db.scalar(select(func.count(Session.id)).where(Session.athlete_id == a.id)) or 0
    return schemas.AthletePublic(id=a.id, name=a.name, notes=a.notes or "", side=a.side,
                                 created_at=_utc(a.created_at), n_sessions=n)


def _visible_athletes(user: User):
    """The WHERE clause of the athletes ``user`` may see: their club's (an athlete: only themself)."""
    clause = Athlete.club_id == user.club_id
    if user.role == UserRole.ATHLETE:
        clause = clause & (Athlete.id == user.athlete_id)
    return clause


def create_athlete(db: DbSession, user: User, body: schemas.AthleteCreate) -> Athlete:
    a = Athlete(club_id=user.club_id, name=body.name, notes=body.notes, side=body.side)
    db.add(a)
    db.flush()
    return a


def list_athletes(db: DbSession, user: User, q: str | None) -> list[Athlete]:
    stmt = select(Athlete).where(_visible_athletes(user)).order_by(Athlete.name, Athlete.id)
    if q and q.strip():
        stmt = stmt.where(func.lower(Athlete.name).contains(q.strip().lower(), autoescape=True))
    return list(db.scalars(stmt))


def get_athlete(db: DbSession, user: User, athlete_id: int) -> Athlete:
    """The athlete, if ``user`` may see it; another club's id is NotFound exactly like a missing one."""
    a = db.get(Athlete, athlete_id)
    if a is None or not athlete_visible(user, a):
        raise NotFound("Athlete", athlete_id)
    return a


def athlete_detail(db: DbSession, a: Athlete) -> schemas.AthleteDetail:
    base = athlete_public(db, a)
    return schemas.AthleteDetail(**base.model_dump(), sessions=[session_public(db, s) for s in a.sessions])


# ------------------------------------------------------------------ sessions
def session_public(db: DbSession, s: Session) -> schemas.SessionPublic:
    n = db.scalar(select(func.count(Recording.id)).where(Recording.session_id == s.id)) or 0
    cal = None
    if s.calibration is not None:
        cal = schemas.CalibrationPublic(still_recording_id=s.calibration_still_id,
                                        aa_recording_id=s.calibration_aa_id, quality=s.calibration_quality or {})
    return schemas.SessionPublic(id=s.id, athlete_id=s.athlete_id, athlete_name=s.athlete.name, date=s.date,
                                 notes=s.notes or "", side=s.side, created_at=_utc(s.created_at),
                                 calibration=cal, n_recordings=n,
                                 symmetry_threshold_pct=s.symmetry_threshold_pct or DEFAULT_SYMMETRY_THRESHOLD_PCT)


def create_session(db: DbSession, user: User, body: schemas.SessionCreate) -> Session:
    get_athlete(db, user, body.athlete_id)
    s = Session(athlete_id=body.athlete_id, date=body.date, notes=body.notes, side=body.side,
                symmetry_threshold_pct=body.symmetry_threshold_pct)
    db.add(s)
    db.flush()
    return s


def list_sessions(db: DbSession, user: User, athlete_id: int | None) -> list[Session]:
    stmt = (select(Session).join(Athlete, Session.athlete_id == Athlete.id).where(_visible_athletes(user))
            .order_by(Session.date, Session.id))
    if athlete_id is not None:
        get_athlete(db, user, athlete_id)
        stmt = stmt.where(Session.athlete_id == athlete_id)
    return list(db.scalars(stmt))


def get_session(db: DbSession, user: User, session_id: int) -> Session:
    s = db.get(Session, session_id)
    if s is None or not athlete_visible(user, s.athlete):
        raise NotFound("Session", session_id)
    return s


def session_detail(db: DbSession, s: Session) -> schemas.SessionDetail:
    base = session_public(db, s)
    return schemas.SessionDetail(**base.model_dump(), recordings=[recording_public(r) for r in s.recordings])


# ---------------------------------------------------------------- recordings
def recording_public(r: Recording) -> schemas.RecordingPublic:
    return schemas.RecordingPublic(
        id=r.id, session_id=r.session_id, role=r.role, motion=r.motion or "", notes=r.notes or "",
        format=r.format,
        method=r.method, status=r.status, progress_pct=float(r.progress_pct or 0.0), error=r.error,
        created_at=_utc(r.created_at), updated_at=_utc(r.updated_at),
        files=[schemas.FilePublic(name=f.name, size_bytes=f.size_bytes, sha256=f.sha256)
               for f in r.input_files],
        calibration_quality=r.calibration_quality, conversion=r.conversion, summary=r.summary,
        health=r.health, warnings=[str(w) for w in (r.warnings or [])], reference=r.reference_metrics,
        **_sensor_choice(r),
    )


def _sensor_choice(r: Recording) -> dict[str, Any]:
    """A recording that failed because its file holds several sensors: the labels to choose from."""
    found = r.conversion or {}
    if r.status != JobStatus.FAILED or not found.get("sensor_labels"):
        return {}
    return {"sensor_labels": [str(x) for x in found["sensor_labels"]], "sensor_format": str(found.get("format") or "")}


def get_recording(db: DbSession, user: User, recording_id: int) -> Recording:
    r = db.get(Recording, recording_id)
    if r is None or not athlete_visible(user, r.session.athlete):
        raise NotFound("Recording", recording_id)
    return r


def check_format(fmt: str) -> str:
    """'auto' or a format the readers know (aliases allowed); a BadRequest listing them otherwise."""
    fmt = (fmt or "auto").strip().lower() or "auto"
    if fmt != "auto" and not registry.is_format_name(fmt):
        raise BadRequest(f"Unknown format '{fmt}'. Use auto (detect from the content) or one of "
                         f"{', '.join(registry.format_names())}.")
    return fmt[:40]


def validate_upload_form(form: ReceivedForm, side: Side = Side.RIGHT) -> dict[str, Any]:
    """Check the form fields and files of an upload to a session on ``side``; returns the
    recording's settings."""
    f = form.fields
    role = f.get("role", "").strip().lower()
    if not role:
        raise BadRequest("Say what the recording is: form field 'role' = still, aa, trial or continuous.")
    if role not in Role.values():
        raise BadRequest(f"Unknown role '{role}'. Use still (standing still), aa (the AA rotation), trial "
                         "(a movement) or continuous (everything in one recording).")
    method = f.get("method", "").strip().lower() or estimators.default()
    if method not in estimators.names():
        raise BadRequest(f"Unknown method '{method}'. Use {estimators.choices_text()}.")
    fields = {x.field for x in form.files}
    pair = {FileRole.THIGH, FileRole.SHANK}
    if Side(side).is_bilateral:
        check_bilateral_files(fields)
    elif fields & set(BILATERAL_FILE_ROLES):
        raise BadRequest("This session is of one leg: send its thigh + shank pair as 'thigh' and 'shank' (or one "
                         "file as 'file'). Four sensor files are for a session of both legs.")
    elif not form.files:
        raise BadRequest("No file received. Send one file as 'file', or the two sensors as 'thigh' and 'shank'.")
    elif FileRole.FILE in fields and fields & pair:
        raise BadRequest("Send either one file ('file') or a thigh + shank pair, not both.")
    elif FileRole.FILE not in fields and fields != pair:
        missing = str((pair - fields).pop())
        raise BadRequest(f"The {missing} file is missing: a sensor pair needs both 'thigh' and 'shank'.")
    empty = [x.filename for x in form.files if x.size_bytes == 0]
    if empty:
        raise BadRequest(f"The file {empty[0]} is empty (0 bytes). Choose the exported recording, not a placeholder.")
    reader_options = validate_reader_options({k: f[k] for k in READER_OPTION_FIELDS if f.get(k)})
    params = validate_params({k: f[k] for k in PARAM_FIELDS if f.get(k)}, Role(role))
    return {"role": Role(role), "method": method, "motion": f.get("motion", "")[:100],
            "format": check_format(f.get("format", "auto")), "reader_options": reader_options, "params": params}


def create_recording(db: DbSession, user: User, store: FileStore, session_id: int, form: ReceivedForm,
                     settings_: dict[str, Any]) -> Recording:
    """A recording row owning the staged files (moved into the data dir)."""
    get_session(db, user, session_id)
    r = Recording(session_id=session_id, warnings=[], status=JobStatus.QUEUED, job_generation=1,
                  **{"params": {}, **settings_})
    db.add(r)
    db.flush()
    for staged in form.files:
        path = store.adopt(staged, store.input_path(r.id, staged.field, staged.filename))
        r.files.append(StoredFile(role=staged.field, name=staged.filename, rel_path=store.relpath(path),
                                  size_bytes=staged.size_bytes, sha256=staged.sha256))
    db.flush()
    form.discard()
    return r


def request_reprocess(db: DbSession, r: Recording, body: schemas.ReprocessRequest) -> Recording:
    """Queue the recording again with the request's settings, every one checked first: a request
    that cannot work is refused and the recording (and its result) stays as it is."""
    role = Role(r.role)
    needs_calibration = estimators.get(body.method).needs_calibration
    if role.is_calibration and needs_calibration:
        raise BadRequest("A calibration recording has no method to choose; "
                         f"reprocess it with method '{estimators.default()}'.")
    if role == Role.TRIAL and needs_calibration and r.session.calibration is None:
        raise BadRequest(f"The {body.method} method needs the session's calibration (a still and an AA "
                         "recording), and this session has none yet: upload them first, or reprocess with "
                         f"method '{estimators.default()}'.")
    reader_options = None if body.reader_options is None else validate_reader_options(body.reader_options)
    params = None if body.params is None else validate_params(body.params, role)
    fmt = None if body.format is None else check_format(body.format)
    unchanged = (body.method == r.method and body.params is None and body.format is None
                 and body.reader_options is None)
    if r.status == JobStatus.QUEUED and unchanged:
        return r  # already waiting for exactly this
    r.method = body.method
    if params is not None:
        r.params = params
    if fmt is not None:
        r.format = fmt
    if reader_options is not None:
        r.reader_options = reader_options
    mark_queued(r)
    if Role(r.role).is_calibration:
        s = r.session
        if r.id in (s.calibration_still_id, s.calibration_aa_id):
            s.calibration_still_id = s.calibration_aa_id = None  # force a fresh calibration
    db.flush()
    return r


def add_reference(db: DbSession, store: FileStore, r: Recording, form: ReceivedForm) -> StoredFile:
    staged = [x for x in form.files if x.field == FileRole.FILE]
    if not staged:
        raise BadRequest("Send the reference angle in the form field 'file': a CSV with columns t,knee_flexion_deg, "
                         "or an OpenSim .mot/.sto.")
    if staged[0].size_bytes == 0:
        raise BadRequest(f"The reference file {staged[0].filename} is empty.")
    n = sum(1 for f in r.files if f.role in (StoredFile.REFERENCE, StoredFile.REFERENCE_REJECTED))
    path = store.adopt(staged[0], store.reference_path(r.id, n + 1, staged[0].filename))
    sf = StoredFile(role=StoredFile.REFERENCE, name=staged[0].filename, rel_path=store.relpath(path),
                    size_bytes=staged[0].size_bytes, sha256=staged[0].sha256)
    r.files.append(sf)
    db.flush()
    form.discard()
    return sf


def require_done(r: Recording) -> None:
    if r.status == JobStatus.DONE:
        return
    if r.status == JobStatus.FAILED:
        raise Conflict(f"Recording {r.id} failed to process, so it has no results: {r.error}")
    raise Conflict(f"Recording {r.id} is still {r.status} ({r.progress_pct:.0f} %); try again when it is done.")


def input_file(db: DbSession, user: User, store: FileStore, recording_id: int, file_index: int):
    """(path, original name) of one uploaded file of a recording."""
    r = get_recording(db, user, recording_id)
    files = r.input_files
    if not 0 <= file_index < len(files):
        raise NotFound(f"File {file_index} of recording", f"{recording_id} (it has {len(files)})")
    return store.abspath(files[file_index].rel_path), files[file_index].name
