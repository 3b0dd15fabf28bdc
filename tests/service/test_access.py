"""Access control: every route and socket of the app refuses anonymous callers; a coach of
club A gets 404 for every id of club B; roles; log-in limits, token expiry and revocation."""

from __future__ import annotations

import datetime as dt
import re

import pytest
from fastapi.routing import iter_route_contexts
from starlette.routing import WebSocketRoute
from starlette.testclient import WebSocketDenialResponse
from starlette.websockets import WebSocketDisconnect

from .conftest import PASSWORD, add_user, new_session, upload, wait_for

# The only routes that answer without a log-in (anything else must say 401).
OPEN_PATHS = {"/health", "/api/auth/login", "/api/auth/status", "/api/auth/setup", "/api/auth/link",
              "/openapi.json", "/docs", "/docs/oauth2-redirect", "/docs/init.js", "/docs/openapi.json",
              "/redoc", "/vendor/plotly.min.js",
              "/", ""}  # "/": the dashboard's static files (it logs in through the API)


def _routes(app):
    """(path, method) of every HTTP route and (path, 'WS') of every WebSocket, from the app itself."""
    out = []
    for ctx in iter_route_contexts(app.routes):
        path = ctx.path
        if path in OPEN_PATHS:
            continue
        if isinstance(ctx.original_route, WebSocketRoute) or type(ctx.original_route).__name__ == "APIWebSocketRoute":
            out.append((path, "WS"))
            continue
        for method in sorted(ctx.methods or ()):
            if method != "HEAD":
                out.append((path, method))
    return out


def _refused(c, url: str) -> int:
    """The HTTP status with which the WebSocket handshake to ``url`` was refused."""
    with pytest.raises(WebSocketDenialResponse) as refused, c.websocket_connect(url):
        pass
    return refused.value.status_code


def _fill(path: str, ident: int = 1) -> str:
    return re.sub(r"\{[^}]+\}", str(ident), path)


def test_every_route_and_socket_refuses_a_caller_without_credentials(anon_client, client):
    new_session(client)  # ids 1 exist, so a 404 cannot hide a missing check
    routes = _routes(anon_client.app)
    assert len(routes) > 25 and ("/ws/sessions/{session_id}/ingest", "WS") in routes
    for path, method in routes:
        url = _fill(path)
        if method == "WS":
            with pytest.raises(WebSocketDenialResponse) as refused, anon_client.websocket_connect(url):
                pass
            assert refused.value.status_code == 401, path
            continue
        r = anon_client.request(method, url, json={})
        assert r.status_code == 401, (method, path, r.status_code, r.text)
        assert "detail" in r.json()
    # a wrong or expired-looking token is no better
    bad = {"Authorization": "Bearer not-a-token"}
    assert anon_client.get("/api/athletes", headers=bad).status_code == 401
    assert anon_client.get("/api/athletes", cookies={"kneetrack_session": "nope"}).status_code == 401


def test_the_open_routes_say_nothing_private(anon_client):
    assert anon_client.get("/health").status_code == 200
    assert anon_client.get("/api/auth/status").json() == {"setup_required": True}


def _club_b_ids(coach_b_client, sample_files):
    a = coach_b_client.post("/api/athletes", json={"name": "B athlete"}).json()
    s = coach_b_client.post("/api/sessions", json={"athlete_id": a["id"], "date": "2026-03-02"}).json()
    rec = wait_for(coach_b_client, upload(coach_b_client, s["id"], sample_files["still"], "still").json()["id"])
    tok = coach_b_client.post(f"/api/sessions/{s['id']}/gateway-tokens", json={}).json()
    video = coach_b_client.post(f"/api/recordings/{rec['id']}/videos",
                                files={"file": ("b.mp4", b"\x00\x00\x00\x18ftypisom" + bytes(64), "video/mp4")}).json()
    return {"athlete_id": a["id"], "session_id": s["id"], "recording_id": rec["id"], "token_id": tok["id"],
            "video_id": video["id"]}


def test_a_coach_of_club_a_gets_404_for_every_id_of_club_b(client, coach_b_client, sample_files):
    ids = _club_b_ids(coach_b_client, sample_files)
    assert client.get("/api/athletes").json() == []
    assert client.get("/api/sessions").json() == []
    assert client.get("/api/sessions", params={"athlete_id": ids["athlete_id"]}).status_code == 404
    assert client.post("/api/sessions", json={"athlete_id": ids["athlete_id"], "date": "2026-03-02"}
                       ).status_code == 404
    checked = 0
    for path, method in _routes(client.app):
        names = re.findall(r"\{([^}]+)\}", path)
        if not names or method == "WS" or path.startswith("/api/users"):
            continue
        url = path
        for name in names:
            url = url.replace("{" + name + "}", str(ids.get(name, 0)))
        body = {"phase": "still"} if path.endswith("/live/phase") else {}
        r = client.request(method, url, json=body)
        assert r.status_code == 404, (method, path, r.status_code, r.text)
        checked += 1
    assert checked >= 14
    for kind in ("live", "ingest"):  # the sockets answer as for a session that does not exist
        with client.websocket_connect(f"/ws/sessions/{ids['session_id']}/{kind}") as ws:
            assert ws.receive_json()["code"] == "unknown_session"
            with pytest.raises(WebSocketDisconnect) as closed:
                ws.receive_json()
            assert closed.value.code == 4404


def test_an_admin_manages_only_their_club_s_users(admin_client, coach_b_client):
    b_id = add_user(admin_client.app, "coach-b", club="Club B")
    assert admin_client.patch(f"/api/users/{b_id}", json={"role": "admin"}).status_code == 404
    assert admin_client.delete(f"/api/users/{b_id}").status_code == 404
    assert "coach-b" not in [u["username"] for u in admin_client.get("/api/users").json()]
    r = admin_client.post("/api/users", json={"username": "coach-new", "password": PASSWORD, "role": "coach"})
    assert r.status_code == 201 and r.json()["role"] == "coach"
    uid = r.json()["id"]
    assert admin_client.patch(f"/api/users/{uid}", json={"role": "admin"}).json()["role"] == "admin"
    assert admin_client.delete(f"/api/users/{uid}").status_code == 204


def test_roles_an_athlete_reads_only_their_own_and_a_coach_cannot_manage_users(client, athlete_client):
    other = client.post("/api/athletes", json={"name": "Someone else"}).json()
    own = athlete_client.athlete_id
    assert [a["id"] for a in athlete_client.get("/api/athletes").json()] == [own]
    assert athlete_client.get(f"/api/athletes/{own}").status_code == 200
    assert athlete_client.get(f"/api/athletes/{other['id']}").status_code == 404
    s = client.post("/api/sessions", json={"athlete_id": own, "date": "2026-03-03"}).json()
    assert athlete_client.get(f"/api/sessions/{s['id']}").status_code == 200
    for method, url, body in (("POST", "/api/athletes", {"name": "x"}),
                              ("POST", "/api/sessions", {"athlete_id": own, "date": "2026-03-03"}),
                              ("POST", f"/api/sessions/{s['id']}/live/phase", {"phase": "still"}),
                              ("POST", f"/api/sessions/{s['id']}/gateway-tokens", {})):
        assert athlete_client.request(method, url, json=body).status_code == 403, url
    assert _refused(athlete_client, f"/ws/sessions/{s['id']}/ingest") == 403
    assert athlete_client.get("/api/auth/me").json()["athlete_id"] == own
    for method, url in (("GET", "/api/users"), ("POST", "/api/users")):
        assert client.request(method, url, json={"username": "x", "password": PASSWORD, "role": "coach"}
                              ).status_code == 403
        assert athlete_client.request(method, url, json={}).status_code == 403


def test_login_sets_an_http_only_cookie_and_me_logout_work(anon_client):
    add_user(anon_client.app, "coach-x", club="Club X")
    r = anon_client.post("/api/auth/login", json={"username": "coach-x", "password": PASSWORD})
    assert r.status_code == 200 and r.json()["token_type"] == "bearer"
    cookie = r.headers["set-cookie"]
    assert "kneetrack_session=" in cookie and "HttpOnly" in cookie and "SameSite=strict" in cookie
    me = anon_client.get("/api/auth/me").json()  # the cookie
    assert me["username"] == "coach-x" and me["role"] == "coach" and me["club"]["name"] == "Club X"
    token = r.json()["access_token"]
    assert anon_client.get("/api/auth/me", headers={"Authorization": f"Bearer {token}"},
                           cookies={}).status_code == 200
    assert anon_client.post("/api/auth/logout").status_code == 204
    anon_client.cookies.clear()
    assert anon_client.get("/api/auth/me", headers={"Authorization": f"Bearer {token}"}).status_code == 401
    assert anon_client.post("/api/auth/login", json={"username": "coach-x", "password": "wrong"}).status_code == 401


def test_login_attempts_are_rate_limited_per_user_name(anon_client):
    add_user(anon_client.app, "coach-y")
    codes = [anon_client.post("/api/auth/login", json={"username": "coach-y", "password": "wrong"}).status_code
             for _ in range(11)]
    assert codes[:10] == [401] * 10 and codes[10] == 429
    r = anon_client.post("/api/auth/login", json={"username": "coach-y", "password": PASSWORD})
    assert r.status_code == 429 and "detail" in r.json()  # even the right password waits


def test_tokens_expire_and_can_be_revoked(client):
    from kneetrack.service.db import session_scope
    from kneetrack.service.models import Token

    assert client.get("/api/auth/me").status_code == 200
    with session_scope(client.app.state.sessionmaker) as db:
        for row in db.query(Token).all():
            row.expires_at = dt.datetime.now(dt.timezone.utc) - dt.timedelta(seconds=1)
    assert client.get("/api/auth/me").status_code == 401


def test_a_password_change_ends_the_other_sessions(anon_client):
    from starlette.testclient import TestClient

    add_user(anon_client.app, "coach-z")
    one, two = TestClient(anon_client.app), TestClient(anon_client.app)
    for c in (one, two):
        tok = c.post("/api/auth/login", json={"username": "coach-z", "password": PASSWORD}).json()["access_token"]
        c.headers["Authorization"] = f"Bearer {tok}"
    assert one.post("/api/auth/password", json={"current_password": "wrong", "new_password": "x" * 12}
                    ).status_code == 401
    assert one.post("/api/auth/password", json={"current_password": PASSWORD, "new_password": "new pass 123"}
                    ).status_code == 204
    assert one.get("/api/auth/me").status_code == 200
    assert two.get("/api/auth/me").status_code == 401
    assert anon_client.post("/api/auth/login", json={"username": "coach-z", "password": "new pass 123"}
                            ).status_code == 200


def test_a_gateway_token_opens_only_its_session_s_ingest(client, anon_client):
    s1, s2 = new_session(client), new_session(client)
    made = client.post(f"/api/sessions/{s1}/gateway-tokens", json={"label": "treadmill"})
    assert made.status_code == 201
    body = made.json()
    assert body["ingest_url"].endswith(f"/ws/sessions/{s1}/ingest") and body["qr_svg"].lstrip().startswith("<svg")
    tok = body["token"]
    with anon_client.websocket_connect(f"/ws/sessions/{s1}/ingest?token={tok}") as ws:
        ws.send_json({"type": "ping"})
    for url in (f"/ws/sessions/{s2}/ingest?token={tok}", f"/ws/sessions/{s1}/live?token={tok}"):
        with pytest.raises(WebSocketDenialResponse) as refused, anon_client.websocket_connect(url):
            pass
        assert refused.value.status_code == 401
    assert anon_client.get("/api/athletes", headers={"Authorization": f"Bearer {tok}"}).status_code == 401
    listed = client.get(f"/api/sessions/{s1}/gateway-tokens").json()
    assert [(t["label"], t["revoked"]) for t in listed] == [("treadmill", False)]
    assert "token" not in listed[0]
    assert client.delete(f"/api/gateway-tokens/{body['id']}").status_code == 204
    assert _refused(anon_client, f"/ws/sessions/{s1}/ingest?token={tok}") == 401


def test_first_run_setup_link_creates_the_first_admin_once(anon_client):
    from kneetrack.service.auth.links import setup_link

    link = setup_link(anon_client.app, "http://127.0.0.1:8000")
    assert link.startswith("http://127.0.0.1:8000/#/setup?token=")
    token = link.split("token=", 1)[1]
    body = {"token": token, "username": "boss", "password": PASSWORD, "club": "Harriers"}
    r = anon_client.post("/api/auth/setup", json=body)
    assert r.status_code == 200 and r.json()["access_token"]
    me = anon_client.get("/api/auth/me").json()
    assert me["role"] == "admin" and me["club"]["name"] == "Harriers"
    assert anon_client.get("/api/auth/status").json() == {"setup_required": False}
    assert anon_client.post("/api/auth/setup", json={**body, "username": "boss2"}).status_code == 404
    assert setup_link(anon_client.app, "http://x") is None
