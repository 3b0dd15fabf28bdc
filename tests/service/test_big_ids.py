"""Ids past a signed 64-bit integer (>= 2^63) answer 422 on every route and close a WebSocket with a
close code: they once gave 500 (OverflowError) and dropped the socket. The routes are listed from the
app itself, so a new route with an unbounded id fails here."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from kneetrack.service.app import create_app

from .conftest import signed_in

BIG = 2**63
_PARAM = re.compile(r"\{(\w+)\}")


def _fill(path: str, value: int) -> str:
    return _PARAM.sub(lambda m: str(value) if m.group(1).endswith("_id") else "0", path)


@pytest.fixture
def lenient(settings_factory):
    with TestClient(create_app(settings_factory()), raise_server_exceptions=False) as c:
        signed_in(c, "admin-a", "admin")  # an admin may call every route, so each reaches its id check
        yield c


def test_every_route_with_an_id_refuses_ids_past_int64(lenient):
    paths = lenient.get("/openapi.json").json()["paths"]
    routes = [(method.upper(), path) for path, ops in paths.items() if "_id}" in path for method in ops]
    assert len(routes) >= 10
    for method, path in routes:
        for value in (BIG, 10**30, 0, -1):
            r = lenient.request(method, _fill(path, value))
            assert r.status_code == 422, (method, path, value, r.status_code, r.text[:200])
            assert "_id" in r.json()["detail"]


def test_id_filters_and_body_ids_refuse_ids_past_int64(lenient):
    assert lenient.get("/api/sessions", params={"athlete_id": BIG}).status_code == 422
    r = lenient.post("/api/sessions", json={"athlete_id": BIG, "date": "2026-01-01"})
    assert r.status_code == 422 and "athlete_id" in r.json()["detail"]
    assert lenient.get(f"/api/sessions/{2**63 - 1}").status_code == 404  # the largest id is an id


def test_websockets_close_with_a_code_for_ids_past_int64(lenient):
    for path in ("/ws/sessions/{session_id}/live", "/ws/sessions/{session_id}/ingest"):
        with pytest.raises(WebSocketDisconnect) as info, lenient.websocket_connect(_fill(path, BIG)):
            pass
        assert info.value.code == 1008, path
