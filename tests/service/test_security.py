"""What a hostile page or client can do over HTTP and WebSocket: Host allow-list (DNS rebinding),
Origin check on state changes and WebSocket handshakes (cross-site requests), security headers,
/docs served without a CDN."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketDenialResponse
from starlette.websockets import WebSocketDisconnect

from kneetrack.service.app import create_app
from kneetrack.service.security import normalize_origin
from kneetrack.service.settings import Settings

from .conftest import signed_in

OWN = "http://testserver"
EVIL = "https://attacker.example"


def test_default_allowed_hosts_are_loopback(monkeypatch):
    monkeypatch.delenv("KNEETRACK_ALLOWED_HOSTS", raising=False)
    assert Settings().allowed_hosts == ["127.0.0.1", "localhost", "::1"]
    assert Settings().allowed_origins == []


def test_allowed_hosts_and_origins_from_the_environment(monkeypatch):
    monkeypatch.setenv("KNEETRACK_ALLOWED_HOSTS", "kneetrack.example.org, *.club.example")
    monkeypatch.setenv("KNEETRACK_ALLOWED_ORIGINS", '["https://dash.example.org"]')
    s = Settings()
    assert s.allowed_hosts == ["kneetrack.example.org", "*.club.example"]
    assert s.allowed_origins == ["https://dash.example.org"]


@pytest.fixture
def loopback_client(tmp_path):
    settings = Settings(data_dir=tmp_path / "d", frontend_dir=tmp_path / "none",
                        allowed_hosts=["127.0.0.1", "localhost", "::1"])
    with TestClient(create_app(settings), base_url="http://127.0.0.1:8000") as c:
        signed_in(c)
        yield c


def test_foreign_host_header_is_refused_with_400(loopback_client):
    c = loopback_client
    assert c.get("/api/athletes").status_code == 200
    for host in ("localhost:8000", "[::1]:8000"):
        assert c.get("/api/athletes", headers={"Host": host}).status_code == 200, host
    for host in ("attacker.example:8000", "attacker.example", "127.0.0.1.attacker.example"):
        r = c.get("/api/athletes", headers={"Host": host})
        assert r.status_code == 400, (host, r.status_code)
        assert "athlete" not in r.text.lower()
    assert c.get("/health", headers={"Host": "attacker.example"}).status_code == 400


def test_foreign_host_header_is_refused_on_websocket_handshakes(loopback_client):
    for path in ("/ws/sessions/1/live", "/ws/sessions/1/ingest"):
        with pytest.raises(WebSocketDenialResponse) as info, \
                loopback_client.websocket_connect(path, headers={"Host": "attacker.example:8000"}):
            pass
        assert info.value.status_code == 400


def test_cross_origin_state_changes_are_refused(client):
    body = {"name": "Mallory's victim", "side": "left"}
    r = client.post("/api/athletes", json=body, headers={"Origin": EVIL})
    assert r.status_code == 403 and "not allowed" in r.json()["detail"]
    assert client.get("/api/athletes").json() == []  # nothing was created
    r = client.post("/api/athletes", json=body, headers={"Origin": "null"})  # sandboxed iframe, file://
    assert r.status_code == 403
    for method in ("PUT", "PATCH", "DELETE"):
        assert client.request(method, "/api/athletes/1", headers={"Origin": EVIL}).status_code == 403
    # the server's own pages, and clients that send no Origin (curl, scripts), may
    assert client.post("/api/athletes", json=body, headers={"Origin": OWN}).status_code == 201
    assert client.post("/api/athletes", json=body).status_code == 201
    # reading is not a state change: the browser's same-origin policy keeps the answer from the page
    assert client.get("/api/athletes", headers={"Origin": EVIL}).status_code == 200


def test_cross_origin_upload_is_refused(client, sample_files):
    from .conftest import new_session

    sid = new_session(client)
    with open(sample_files["walking"], "rb") as fh:
        r = client.post(f"/api/sessions/{sid}/recordings", files={"file": ("w.csv", fh, "text/csv")},
                        data={"role": "trial"}, headers={"Origin": EVIL})
    assert r.status_code == 403
    assert client.get(f"/api/sessions/{sid}").json()["recordings"] == []


def test_configured_origins_are_allowed(settings_factory):
    with TestClient(create_app(settings_factory(allowed_origins=["https://dash.example.org"]))) as c:
        signed_in(c)
        body = {"name": "A", "side": "left"}
        assert c.post("/api/athletes", json=body, headers={"Origin": "https://dash.example.org"}).status_code == 201
        assert c.post("/api/athletes", json=body, headers={"Origin": "https://dash.example.org:443"}).status_code == 201
        assert c.post("/api/athletes", json=body, headers={"Origin": EVIL}).status_code == 403


@pytest.mark.parametrize("path", ["/ws/sessions/1/live", "/ws/sessions/1/ingest"])
def test_cross_origin_websocket_is_refused_before_accept(client, path):
    from .conftest import new_session

    sid = new_session(client)
    path = path.replace("/1/", f"/{sid}/")
    with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect(path, headers={"Origin": EVIL}):
        pass
    assert info.value.code == 1008
    with client.websocket_connect(path, headers={"Origin": "http://testserver"}) as ws:
        assert ws  # accepted: the server's own page
    assert client.get(f"/api/sessions/{sid}/live").json()["connected_gateway"] is False


def test_security_headers_on_pages_api_and_errors(client):
    for path in ("/health", "/api/athletes", "/api/athletes/999", "/docs", "/openapi.json", "/"):
        h = client.get(path).headers
        csp = h["content-security-policy"]
        for directive in ("default-src 'self'", "script-src 'self'", "object-src 'none'",
                          "frame-ancestors 'none'", "base-uri 'none'"):
            assert directive in csp, (path, csp)
        assert "unsafe-eval" not in csp and "script-src 'self';" in csp
        assert h["x-content-type-options"] == "nosniff", path
        assert h["referrer-policy"] == "no-referrer", path
        assert h["x-frame-options"] == "DENY", path
    assert "content-security-policy" in client.post("/api/athletes", json={}, headers={"Origin": EVIL}).headers


def test_docs_are_served_without_a_cdn(client):
    page = client.get("/docs")
    assert page.status_code == 200 and "swagger-ui" in page.text
    assert "http" not in page.text  # no cdn.jsdelivr.net or any other host
    assert "<script>" not in page.text  # no inline script (the CSP would refuse it)
    for src in ("/docs/assets/swagger-ui-bundle.js", "/docs/assets/swagger-ui.css", "/docs/init.js"):
        assert src in page.text
        r = client.get(src)
        assert r.status_code == 200 and len(r.content) > 50, src
    assert "/docs/openapi.json" in client.get("/docs/init.js").text
    doc = client.get("/docs/openapi.json").json()  # the document as OpenAPI 3.0, which this Swagger UI reads
    assert doc["openapi"].startswith("3.0")
    assert doc["paths"].keys() == client.get("/openapi.json").json()["paths"].keys()
    assert "'type': 'null'" not in str(doc)
    assert client.get("/redoc").status_code in (404, 405)  # ReDoc came from a CDN too: not served


def test_normalize_origin():
    assert normalize_origin("HTTP://LocalHost:80/") == "http://localhost"
    assert normalize_origin("https://a.example:443") == "https://a.example"
    assert normalize_origin("ws://127.0.0.1:8000") == "http://127.0.0.1:8000"
    assert normalize_origin("http://[::1]:8000") == "http://[::1]:8000"
    assert normalize_origin("null") == "null"
