"""Data rights: deleting an athlete, a session or a recording (rows, files on disk, live streams,
running jobs), exporting an athlete as one zip, and the audit log that records both."""

from __future__ import annotations

import asyncio
import io
import json
import socket
import threading
import time
import zipfile
from contextlib import contextmanager
from pathlib import Path

import httpx
import uvicorn

from kneetrack.service import processing
from kneetrack.service.app import create_app
from kneetrack.service.models import AuditEvent, MethodResult, Recording, Session, StoredFile

from .conftest import PASSWORD, calibrated_session, new_session, token_for, upload, wait_for


def _data_dir(client) -> Path:
    return Path(client.app.state.settings.data_dir)


def _files_under(path: Path) -> list[Path]:
    return [p for p in path.rglob("*") if p.is_file()] if path.exists() else []


def _count(client, model, **where) -> int:
    with client.app.state.sessionmaker() as db:
        q = db.query(model)
        for key, value in where.items():
            q = q.filter(getattr(model, key) == value)
        return q.count()


def _audit(client, **params) -> list[dict]:
    """The audit log as the club's admin reads it (the coach's client may not)."""
    admin = {"Authorization": f"Bearer {token_for(client.app, 'admin-a', 'admin')}"}
    r = client.get("/api/audit", params=params, headers=admin)
    assert r.status_code == 200, r.text
    return r.json()


def _trial_with_reference(client, sample_files) -> tuple[int, int]:
    """(session id, recording id) of a processed trial with a reference and a method comparison."""
    sid = calibrated_session(client, sample_files)
    rid = upload(client, sid, sample_files["walking"], "trial", "walking").json()["id"]
    assert wait_for(client, rid)["status"] == "done"
    with open(sample_files["walking_truth"], "rb") as fh:
        assert client.post(f"/api/recordings/{rid}/reference", files={"file": ("truth.csv", fh)}).status_code == 200
    return sid, rid


def test_delete_athlete_removes_rows_files_and_keeps_an_audit_event(client, sample_files):
    sid, rid = _trial_with_reference(client, sample_files)
    aid = client.get(f"/api/sessions/{sid}").json()["athlete_id"]
    other = new_session(client)  # another athlete: untouched
    other_rid = upload(client, other, sample_files["still"], "still").json()["id"]
    wait_for(client, other_rid)
    rec_ids = [r["id"] for r in client.get(f"/api/sessions/{sid}").json()["recordings"]]
    data = _data_dir(client)
    assert all(_files_under(data / "recordings" / str(r)) for r in rec_ids)

    r = client.delete(f"/api/athletes/{aid}")
    assert r.status_code == 204 and r.content == b""
    assert client.get(f"/api/athletes/{aid}").status_code == 404
    assert client.get(f"/api/sessions/{sid}").status_code == 404
    assert client.get(f"/api/recordings/{rid}").status_code == 404
    for r_id in rec_ids:
        assert not (data / "recordings" / str(r_id)).exists()
        assert _count(client, Recording, id=r_id) == 0
        assert _count(client, StoredFile, recording_id=r_id) == 0
        assert _count(client, MethodResult, recording_id=r_id) == 0
    assert _count(client, Session, athlete_id=aid) == 0
    assert client.get(f"/api/recordings/{other_rid}").json()["status"] == "done"
    assert _files_under(data / "recordings" / str(other_rid))

    deleted = [e for e in _audit(client) if e["action"] == "delete"]
    assert len(deleted) == 1
    e = deleted[0]
    assert e["target"] == f"athlete {aid}" and e["athlete_id"] == aid and e["address"] == "testclient"
    assert e["detail"]["sessions"] == 1 and e["detail"]["recordings"] == len(rec_ids)
    assert "Test Athlete" not in json.dumps(_audit(client))  # names are data: the log keeps ids
    assert client.delete(f"/api/athletes/{aid}").status_code == 404


def test_delete_session_and_recording(client, sample_files):
    sid, rid = _trial_with_reference(client, sample_files)
    body = client.get(f"/api/sessions/{sid}").json()
    still_id = next(r["id"] for r in body["recordings"] if r["role"] == "still")
    data = _data_dir(client)

    assert client.delete(f"/api/recordings/{rid}").status_code == 204
    assert client.get(f"/api/recordings/{rid}").status_code == 404
    assert not (data / "recordings" / str(rid)).exists()
    assert client.get(f"/api/sessions/{sid}").json()["n_recordings"] == 2
    assert client.delete(f"/api/recordings/{rid}").status_code == 404

    # a recording of the accepted calibration: the session keeps its calibration, names no recording
    assert client.delete(f"/api/recordings/{still_id}").status_code == 204
    cal = client.get(f"/api/sessions/{sid}").json()["calibration"]
    assert cal is not None and cal["still_recording_id"] is None

    aid = body["athlete_id"]
    assert client.delete(f"/api/sessions/{sid}").status_code == 204
    assert client.get(f"/api/sessions/{sid}").status_code == 404
    assert not any((data / "recordings" / str(r["id"])).exists() for r in body["recordings"])
    assert client.get(f"/api/athletes/{aid}").json()["n_sessions"] == 0
    assert client.delete(f"/api/sessions/{sid}").status_code == 404
    targets = [e["target"] for e in _audit(client, athlete_id=aid) if e["action"] == "delete"]
    assert targets == [f"session {sid}", f"recording {still_id}", f"recording {rid}"]  # newest first


def test_deleting_a_recording_while_its_job_runs(client, sample_files, monkeypatch):
    """The job finds its row gone: no crash, no file written again, nothing left on disk."""
    started, release = threading.Event(), threading.Event()
    real = processing.run_job

    def slow(job, progress):
        out = real(job, progress)
        started.set()
        assert release.wait(30)
        return out

    monkeypatch.setattr(processing, "run_job", slow)
    sid = new_session(client)
    rid = upload(client, sid, sample_files["walking"], "trial").json()["id"]
    assert started.wait(60)
    assert client.get(f"/api/recordings/{rid}").json()["status"] == "processing"
    assert client.delete(f"/api/recordings/{rid}").status_code == 204
    release.set()
    assert client.app.state.jobs.wait_idle(30)
    assert not (_data_dir(client) / "recordings" / str(rid)).exists()
    assert client.get(f"/api/recordings/{rid}").status_code == 404
    # a queued job for a deleted recording does nothing either
    client.app.state.jobs.submit(rid)
    assert client.app.state.jobs.wait_idle(30)
    assert not (_data_dir(client) / "recordings" / str(rid)).exists()


def _hello() -> dict:
    return {"type": "hello", "sample_rate_hz": 100, "side": "right", "units": {"acc": "m/s^2", "gyr": "rad/s"}}


def _samples(seq: int, t0: float, n: int = 10) -> dict:
    t = [t0 + i / 100 for i in range(n)]
    acc, gyr = [[0.0, 0.0, 9.81]] * n, [[0.0, 0.0, 0.0]] * n
    return {"type": "samples", "seq": seq, "t": t, "thigh_acc": acc, "thigh_gyr": gyr, "shank_acc": acc,
            "shank_gyr": gyr}


@contextmanager
def _serving(app):
    """The app on a real server (a loopback port, in a thread): live viewers need one."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        assert time.monotonic() < deadline and thread.is_alive(), "the test server did not start"
        time.sleep(0.02)
    try:
        yield f"127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(20)


async def _until(ws, pred) -> dict:
    while True:
        msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
        if pred(msg):
            return msg


def test_deleting_a_session_with_a_live_stream(settings_factory):
    from websockets.asyncio.client import connect

    settings = settings_factory()
    app = create_app(settings)
    with _serving(app) as host:
        base = f"http://{host}"
        token = token_for(app, "coach-a")
        auth = {"Authorization": f"Bearer {token}"}
        a = httpx.post(f"{base}/api/athletes", json={"name": "Live Athlete"}, headers=auth).json()
        sid = httpx.post(f"{base}/api/sessions", json={"athlete_id": a["id"], "date": "2026-03-01"},
                         headers=auth).json()["id"]
        live_dir = Path(settings.data_dir) / "live" / f"session-{sid}"

        async def main():
            async with connect(f"ws://{host}/ws/sessions/{sid}/live?token={token}") as viewer, \
                    connect(f"ws://{host}/ws/sessions/{sid}/ingest?token={token}") as gw:
                await gw.send(json.dumps(_hello()))
                await _until(gw, lambda m: m["type"] == "welcome")
                for seq in range(1, 4):
                    await gw.send(json.dumps(_samples(seq, seq * 0.1)))
                await _until(gw, lambda m: m["type"] == "ack" and m["n_samples"] == 30)
                assert (live_dir / "stream.bin").stat().st_size > 0
                async with httpx.AsyncClient(headers=auth) as http:
                    assert (await http.delete(f"{base}/api/sessions/{sid}")).status_code == 204
                told = await _until(gw, lambda m: m["type"] == "error")
                await gw.wait_closed()
                seen = await _until(viewer, lambda m: m["type"] == "error")
                return told, seen

        told, seen = asyncio.run(main())
        assert told["fatal"] is True
        assert seen["code"] == "session_deleted" and seen["fatal"] is True
        assert not live_dir.exists()
        assert httpx.get(f"{base}/api/sessions/{sid}/live", headers=auth).status_code == 404

        async def reconnect():
            async with connect(f"ws://{host}/ws/sessions/{sid}/ingest?token={token}") as gw:
                return json.loads(await gw.recv())

        assert asyncio.run(reconnect())["code"] == "unknown_session"
        assert not live_dir.exists()


def test_export_holds_the_uploads_byte_for_byte_results_and_metadata(client, sample_files):
    sid, rid = _trial_with_reference(client, sample_files)
    aid = client.get(f"/api/sessions/{sid}").json()["athlete_id"]
    r = client.get(f"/api/athletes/{aid}/export")
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    assert f"athlete-{aid}-export.zip" in r.headers["content-disposition"]
    z = zipfile.ZipFile(io.BytesIO(r.content))
    assert z.testzip() is None
    meta = json.loads(z.read("metadata.json"))
    assert meta["athlete"]["id"] == aid and meta["athlete"]["name"] == "Test Athlete"
    (session,) = meta["sessions"]
    assert session["id"] == sid and session["calibration"]["quality"] == session["calibration_quality"]
    recs = {x["id"]: x for x in session["recordings"]}
    assert set(recs) == {x["id"] for x in client.get(f"/api/sessions/{sid}").json()["recordings"]}
    uploaded = {"still": sample_files["still"], "aa": sample_files["aa"], "trial": sample_files["walking"]}
    for rec in recs.values():
        (inp,) = rec["inputs"]
        assert inp["zip_path"] == f"session-{sid}/recording-{rec['id']}/{uploaded[rec['role']].name}"
        assert z.read(inp["zip_path"]) == uploaded[rec["role"]].read_bytes()
        assert rec["summary"] == client.get(f"/api/recordings/{rec['id']}").json()["summary"]
    trial = recs[rid]
    assert trial["reference"]["rmse_deg"] == client.get(f"/api/recordings/{rid}").json()["reference"]["rmse_deg"]
    (ref,) = trial["reference_files"]
    assert z.read(ref["zip_path"]) == sample_files["walking_truth"].read_bytes()
    csv = client.get(f"/api/recordings/{rid}/knee-angle", params={"format": "csv"}).content
    assert z.read(trial["knee_angle_csv"]) == csv and csv.startswith(b"t,knee_flexion_deg\n")
    assert json.loads(z.read(trial["strides_json"]))["kind"] == "gait"

    (event,) = [e for e in _audit(client, athlete_id=aid) if e["action"] == "export"]
    assert event["target"] == f"athlete {aid}" and event["detail"]["files"] == len(z.namelist())
    assert client.get("/api/athletes/999/export").status_code == 404


def test_a_pair_uploaded_under_one_name_keeps_both_files(client, sample_files):
    sid = new_session(client)
    content = sample_files["walking"].read_bytes()
    r = client.post(f"/api/sessions/{sid}/recordings", data={"role": "trial"},
                    files={"thigh": ("imu.csv", content), "shank": ("imu.csv", content + b"\n")})
    assert r.status_code == 202
    wait_for(client, r.json()["id"])
    aid = client.get(f"/api/sessions/{sid}").json()["athlete_id"]
    z = zipfile.ZipFile(io.BytesIO(client.get(f"/api/athletes/{aid}/export").content))
    inputs = json.loads(z.read("metadata.json"))["sessions"][0]["recordings"][0]["inputs"]
    assert [Path(i["zip_path"]).name for i in inputs] == ["imu.csv", "shank-imu.csv"]
    assert z.read(inputs[0]["zip_path"]) == content and z.read(inputs[1]["zip_path"]) == content + b"\n"


def test_audit_log_records_views_uploads_changes_newest_first_and_pages(client, sample_files):
    sid = new_session(client)
    aid = client.get(f"/api/sessions/{sid}").json()["athlete_id"]
    rid = upload(client, sid, sample_files["still"], "still").json()["id"]
    wait_for(client, rid)
    for _ in range(3):  # repeated views within a minute are one event
        client.get(f"/api/athletes/{aid}")
    assert client.post(f"/api/recordings/{rid}/reprocess", json={"method": "fusion"}).status_code == 202
    events = _audit(client, athlete_id=aid)
    assert [e["id"] for e in events] == sorted((e["id"] for e in events), reverse=True)
    kinds = [(e["action"], e["target"]) for e in reversed(events)]
    assert kinds[:3] == [("change", f"athlete {aid}"), ("change", f"session {sid}"), ("view", f"session {sid}")]
    assert ("upload", f"recording {rid}") in kinds and ("change", f"recording {rid}") in kinds
    assert kinds.count(("view", f"athlete {aid}")) == 1
    assert all(e["athlete_id"] == aid and e["username"] == "coach-a" and e["address"] == "testclient" for e in events)
    assert set(events[0]) == {"id", "at", "username", "action", "athlete_id", "target", "address", "detail"}

    page1 = _audit(client, athlete_id=aid, limit=2)
    page2 = _audit(client, athlete_id=aid, limit=2, before_id=page1[-1]["id"])
    assert [e["id"] for e in page1 + page2] == [e["id"] for e in events[:4]]
    assert _audit(client, athlete_id=999) == []
    assert client.get("/api/audit", params={"limit": 0},
                      headers={"Authorization": f"Bearer {token_for(client.app, 'admin-a', 'admin')}"}).status_code == 422


def test_audit_events_outlive_the_athlete(client):
    """An event keeps ids, not foreign keys: deleting the athlete leaves its events."""
    sid = new_session(client)
    aid = client.get(f"/api/sessions/{sid}").json()["athlete_id"]
    assert client.delete(f"/api/athletes/{aid}").status_code == 204
    assert _count(client, AuditEvent, athlete_id=aid) == 4  # athlete and session created, viewed, deleted
    assert [e["action"] for e in _audit(client, athlete_id=aid)] == ["delete", "view", "change", "change"]


def test_audit_events_belong_to_the_users_club_and_deleting_removes_the_athlete_s_account(client):
    """record() takes username and club from the user; list_events reads one club's events."""
    from kneetrack.service import audit
    from kneetrack.service.models import Club, Token, User
    from kneetrack.vocab import AuditAction, TokenKind, UserRole

    sid = new_session(client)
    aid = client.get(f"/api/sessions/{sid}").json()["athlete_id"]
    with client.app.state.sessionmaker() as db:
        other = Club(name="Other club")
        db.add(other)
        db.flush()
        home = db.get(Session, sid).athlete.club_id
        coach = User(club_id=other.id, username="coach-b", password_hash="x", role=UserRole.COACH)
        linked = User(club_id=home, username="athlete-a", password_hash="x", role=UserRole.ATHLETE, athlete_id=aid)
        db.add_all([coach, linked, Token(kind=TokenKind.GATEWAY, token_sha256="0" * 64, session_id=sid)])
        db.flush()
        e = audit.record(db, coach, AuditAction.VIEW, target="athlete 77", address="192.0.2.1")
        assert (e.club_id, e.user_id, e.username) == (other.id, coach.id, "coach-b")
        assert [x.id for x in audit.list_events(db, other.id)] == [e.id]
        assert e.id not in [x.id for x in audit.list_events(db, home)]
        assert audit.record(db, coach, AuditAction.VIEW, target="athlete 77") is None  # the same view again
        db.commit()
        linked_id = linked.id
        db.expunge(coach)
    assert client.delete(f"/api/athletes/{aid}").status_code == 204
    with client.app.state.sessionmaker() as db:
        assert db.get(User, linked_id) is None  # the athlete's own account goes with them
        assert db.get(User, coach.id) is not None
        assert db.query(Token).filter(Token.session_id == sid).count() == 0  # the session's gateway tokens go


def test_deleting_an_athlete_deletes_their_own_account_and_its_log_ins(client, athlete_client, anon_client):
    """The athlete's log-in exists only to read their data: it goes with them, its tokens too
    (the athlete is logged out at once), and the audit log says so; other accounts stay."""
    from kneetrack.service.models import Token, User

    aid = athlete_client.athlete_id
    other = client.post("/api/athletes", json={"name": "Someone else"}).json()["id"]
    token_for(client.app, "athlete-b", "athlete", athlete_id=other)  # another athlete's account: stays
    assert athlete_client.get("/api/auth/me").json()["athlete_id"] == aid
    with client.app.state.sessionmaker() as db:
        uid = db.query(User).filter(User.username == "athlete-a").one().id
        assert db.query(Token).filter(Token.user_id == uid).count() == 1

    assert client.delete(f"/api/athletes/{aid}").status_code == 204
    assert athlete_client.get("/api/auth/me").status_code == 401  # logged out: the token went too
    login = anon_client.post("/api/auth/login", json={"username": "athlete-a", "password": PASSWORD})
    assert login.status_code == 401
    with client.app.state.sessionmaker() as db:
        assert db.get(User, uid) is None and db.query(Token).filter(Token.user_id == uid).count() == 0
        assert db.query(User).filter(User.username.in_(["athlete-b", "coach-a"])).count() == 2
    events = _audit(client, athlete_id=aid)
    removed = [e for e in events if e["action"] == "user"]
    assert [(e["target"], e["detail"]) for e in removed] == [(f"user {uid}", {"removed": True,
                                                                              "with": f"athlete {aid}"})]
    (deleted,) = [e for e in events if e["action"] == "delete"]
    assert deleted["detail"]["accounts"] == 1


def test_live_phase_requests_are_audited_and_refused_ones_are_not(client):
    """Driving a live session changes the athlete's data (a calibration, a recording): who did it is
    in the audit log; a request the phase machine refuses (409) changed nothing and is not."""
    sid = new_session(client)
    aid = client.get(f"/api/sessions/{sid}").json()["athlete_id"]
    assert client.post(f"/api/sessions/{sid}/live/phase", json={"phase": "accept"}).status_code == 409
    assert client.post(f"/api/sessions/{sid}/live/phase", json={"phase": "redo"}).status_code == 200
    assert client.post(f"/api/sessions/{sid}/live/phase", json={"phase": "live"}).status_code == 409
    assert client.post(f"/api/sessions/{sid}/live/phase", json={"phase": "redo"}).status_code == 200  # again
    phases = [e for e in _audit(client, athlete_id=aid) if "live_phase" in e["detail"]]
    assert [(e["action"], e["username"], e["target"], e["detail"]["live_phase"]) for e in phases] == [
        ("change", "coach-a", f"session {sid}", "redo")] * 2
