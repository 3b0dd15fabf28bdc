"""Fixtures for the service tests: an app over SQLite in a tmp dir, and the
same over PostgreSQL at 127.0.0.1:5432 (database ``test``) in a private schema,
skipped with a reason when that server is not reachable.

``client`` is logged in as a coach of club A (``Authorization: Bearer``); ``anon_client``,
``coach_b_client`` (club B), ``admin_client`` (club A) and ``athlete_client`` (an athlete of
club A, their own athlete row made for them) talk to the same app."""

from __future__ import annotations

import time
import uuid
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from kneetrack.service.app import create_app
from kneetrack.service.settings import Settings

from . import synth

PG_URL = "postgresql+psycopg2://postgres@127.0.0.1:5432/test"


def _postgres_reason() -> str | None:
    try:
        import psycopg2
    except ImportError:
        return "psycopg2 is not installed (pip install psycopg2-binary)"
    try:
        conn = psycopg2.connect(host="127.0.0.1", port=5432, user="postgres", dbname="test", connect_timeout=2)
        conn.close()
    except Exception as exc:
        return f"PostgreSQL at 127.0.0.1:5432 (database 'test', user postgres) is not reachable: {exc}".strip()
    return None


@pytest.fixture(scope="session")
def pg_schema():
    """A private schema in the test database, dropped afterwards."""
    reason = _postgres_reason()
    if reason:
        pytest.skip(reason)
    import psycopg2

    name = f"kt_test_{uuid.uuid4().hex[:10]}"
    conn = psycopg2.connect(host="127.0.0.1", port=5432, user="postgres", dbname="test")
    conn.autocommit = True
    conn.cursor().execute(f'CREATE SCHEMA "{name}"')
    yield name
    conn.cursor().execute(f'DROP SCHEMA "{name}" CASCADE')
    conn.close()


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def settings_factory(request, tmp_path):
    """Builds Settings on a tmp data dir, over SQLite or (param) PostgreSQL."""
    if request.param == "postgresql":
        schema = request.getfixturevalue("pg_schema")
        # each test gets its own schema so that ids start at 1 and tests are independent
        import psycopg2

        sub = f"{schema}_{uuid.uuid4().hex[:6]}"
        conn = psycopg2.connect(host="127.0.0.1", port=5432, user="postgres", dbname="test")
        conn.autocommit = True
        conn.cursor().execute(f'CREATE SCHEMA "{sub}"')

        def make(**kw):
            return Settings(data_dir=tmp_path / "data", database_url=PG_URL, database_schema=sub,
                            frontend_dir=tmp_path / "no-frontend", **kw)

        yield make
        conn.cursor().execute(f'DROP SCHEMA "{sub}" CASCADE')
        conn.close()
        return

    def make(**kw):
        return Settings(data_dir=tmp_path / "data", frontend_dir=tmp_path / "no-frontend", **kw)

    yield make


PASSWORD = "correct horse battery"
CLUB_A, CLUB_B = "Club A", "Club B"


def add_user(app, username: str, role: str = "coach", club: str = CLUB_A, athlete_id: int | None = None,
             password: str = PASSWORD) -> int:
    """The id of user ``username`` (made, with the club, unless it exists)."""
    from kneetrack.service.auth import accounts
    from kneetrack.service.db import session_scope

    with session_scope(app.state.sessionmaker) as db:
        user = accounts.find_user(db, username)
        if user is None:
            user = accounts.create_user(db, accounts.club_named(db, club), username, password, role, athlete_id)
        return user.id


def token_for(app, username: str, role: str = "coach", club: str = CLUB_A, athlete_id: int | None = None) -> str:
    """A log-in session token of the user (made if new), as POST /api/auth/login would give."""
    from kneetrack.service.auth import tokens
    from kneetrack.service.db import session_scope
    from kneetrack.service.models import User
    from kneetrack.vocab import TokenKind

    user_id = add_user(app, username, role, club, athlete_id)
    with session_scope(app.state.sessionmaker) as db:
        secret, _ = tokens.issue(db, app.state.settings, TokenKind.SESSION, user=db.get(User, user_id))
    return secret


def signed_in(c: TestClient, username: str = "coach-a", role: str = "coach", club: str = CLUB_A,
              athlete_id: int | None = None) -> TestClient:
    """Log ``c`` in (a bearer token of the user, made if new); returns ``c``."""
    c.headers["Authorization"] = f"Bearer {token_for(c.app, username, role, club, athlete_id)}"
    return c


def data_dir_token(data_dir: Path, username: str = "coach-a") -> str:
    """For a server run in a subprocess on ``data_dir``: a coach of club A (the database migrated
    and the user made now, before the server starts) and their log-in token."""
    from kneetrack.service.auth import accounts, tokens
    from kneetrack.service.db import make_engine, make_sessionmaker, run_migrations, session_scope
    from kneetrack.vocab import TokenKind

    settings = Settings(data_dir=data_dir)
    engine = make_engine(settings)
    try:
        run_migrations(engine)
        with session_scope(make_sessionmaker(engine)) as db:
            user = accounts.find_user(db, username) or accounts.create_user(
                db, accounts.club_named(db, CLUB_A), username, PASSWORD, "coach")
            return tokens.issue(db, settings, TokenKind.SESSION, user=user)[0]
    finally:
        engine.dispose()


@pytest.fixture
def anon_client(settings_factory):
    """The app, started (its lifespan runs), with no credentials."""
    with TestClient(create_app(settings_factory())) as c:
        yield c


def _other_client(anon: TestClient) -> TestClient:
    return TestClient(anon.app)  # the same running app (no second lifespan)


@pytest.fixture
def client(anon_client):
    """Logged in as a coach of club A."""
    return signed_in(_other_client(anon_client))


@pytest.fixture
def coach_b_client(anon_client):
    return signed_in(_other_client(anon_client), "coach-b", "coach", CLUB_B)


@pytest.fixture
def admin_client(anon_client):
    return signed_in(_other_client(anon_client), "admin-a", "admin", CLUB_A)


@pytest.fixture
def athlete_client(client, anon_client):
    """An athlete of club A, logged in; their athlete row (``.athlete_id``) made by club A's coach."""
    athlete = client.post("/api/athletes", json={"name": "Athlete A (own account)"}).json()
    c = signed_in(_other_client(anon_client), "athlete-a", "athlete", CLUB_A, athlete["id"])
    c.athlete_id = athlete["id"]
    return c


@pytest.fixture(scope="session")
def sample_files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("samples")
    walk, knee = synth.walking()
    files = {
        "still": synth.write(synth.still(), d / "still.csv"),
        "aa": synth.write(synth.aa(), d / "aa.csv"),
        "walking": synth.write(walk, d / "walking.csv"),
    }
    truth = d / "walking_truth.csv"
    from kneetrack.io.native_csv import write_angle_csv

    write_angle_csv(walk.t_s, knee, truth)
    files["walking_truth"] = truth
    return files


def wait_for(client: TestClient, recording_id: int, timeout_s: float = 60.0, statuses=("done", "failed")) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        body = client.get(f"/api/recordings/{recording_id}").json()
        if body["status"] in statuses:
            return body
        if time.monotonic() > deadline:
            raise AssertionError(f"recording {recording_id} still {body['status']} after {timeout_s} s: {body}")
        time.sleep(0.05)


def wait_for_method(client: TestClient, recording_id: int, method: str, timeout_s: float = 60.0):
    """GET the recording's angle by ``method`` until it is no longer 202 (being computed)."""
    deadline = time.monotonic() + timeout_s
    while True:
        r = client.get(f"/api/recordings/{recording_id}/knee-angle", params={"method": method})
        if r.status_code != 202:
            return r
        assert r.json()["status"] in ("queued", "processing"), r.json()
        if time.monotonic() > deadline:
            raise AssertionError(f"the {method} angle of recording {recording_id} still {r.json()} after {timeout_s} s")
        time.sleep(0.05)


def new_session(client: TestClient, side: str = "right") -> int:
    a = client.post("/api/athletes", json={"name": "Test Athlete", "side": side}).json()
    s = client.post("/api/sessions", json={"athlete_id": a["id"], "date": "2026-03-01", "side": side}).json()
    return s["id"]


def upload(client: TestClient, session_id: int, path: Path, role: str, motion: str = "", **data):
    with open(path, "rb") as fh:
        return client.post(f"/api/sessions/{session_id}/recordings",
                           files={"file": (path.name, fh, "text/csv")},
                           data={"role": role, "motion": motion, **data})


def calibrated_session(client: TestClient, sample_files: dict[str, Path]) -> int:
    """A session whose still + AA calibration is accepted (trials then process in milliseconds)."""
    sid = new_session(client)
    for role in ("still", "aa"):
        body = wait_for(client, upload(client, sid, sample_files[role], role).json()["id"])
        assert body["status"] == "done", body
    assert client.get(f"/api/sessions/{sid}").json()["calibration"] is not None
    return sid


@pytest.fixture(scope="session")
def sim_files(tmp_path_factory) -> dict[str, Path]:
    """still, aa, walking and running of one simulated athlete at 100 Hz (kneetrack.simulate)."""
    simulate = pytest.importorskip("kneetrack.simulate", reason="the simulator is not installed")
    d = tmp_path_factory.mktemp("sim")
    athlete = simulate.random_athlete(7)
    out = {}
    for motion, dur in (("still", 10.0), ("aa", 20.0), ("walking", 15.0), ("running", 15.0)):
        tr = simulate.simulate_trial(motion, dur, sampling_rate_hz=100.0, athlete=athlete, seed=7)
        out[motion] = synth.write(tr.recording, d / f"{motion}.csv")
    return out
