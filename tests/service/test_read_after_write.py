"""A row created by a POST is readable as soon as the 201 arrives (over a real socket;
the in-process TestClient hides the ordering of commit and response)."""

import httpx
from tests.live.conftest import running

from kneetrack.service.app import create_app

from .conftest import token_for


def test_created_rows_are_committed_before_the_response(settings_factory):
    app = create_app(settings_factory())
    with running(app) as srv, httpx.Client(base_url=srv.http, timeout=10,
                                           headers={"Authorization": f"Bearer {token_for(app, 'coach-a')}"}) as c:
        for i in range(15):
            a = c.post("/api/athletes", json={"name": f"Runner {i}"})
            assert a.status_code == 201
            assert c.get(f"/api/athletes/{a.json()['id']}").status_code == 200
            s = c.post("/api/sessions", json={"athlete_id": a.json()["id"], "date": "2026-12-01", "side": "left"})
            assert s.status_code == 201, s.text
            assert c.get(f"/api/sessions/{s.json()['id']}").status_code == 200
