"""API tests over SQLite (and PostgreSQL when reachable): every route and its error paths."""

from __future__ import annotations

import hashlib

import pytest

from .conftest import new_session, signed_in, upload


def test_health(client, settings_factory):
    body = client.get("/health").json()
    assert body["status"] == "ok"
    assert body["database"] in ("sqlite", "postgresql")
    assert body["version"]


def test_athletes_create_list_search_get(client):
    r = client.post("/api/athletes", json={"name": "Maria Lopez", "notes": "800 m", "side": "left"})
    assert r.status_code == 201
    a = r.json()
    assert a["name"] == "Maria Lopez" and a["side"] == "left" and a["n_sessions"] == 0
    client.post("/api/athletes", json={"name": "John Smith"})
    names = [x["name"] for x in client.get("/api/athletes").json()]
    assert names == ["John Smith", "Maria Lopez"]
    assert [x["name"] for x in client.get("/api/athletes", params={"q": "lop"}).json()] == ["Maria Lopez"]
    assert client.get("/api/athletes", params={"q": "nobody"}).json() == []
    detail = client.get(f"/api/athletes/{a['id']}").json()
    assert detail["sessions"] == [] and detail["name"] == "Maria Lopez"


@pytest.mark.parametrize("body", [{}, {"name": ""}, {"name": "   "}, {"name": "A", "side": "middle"},
                                  {"name": "A", "unexpected": 1}])
def test_athlete_bad_body_is_422_with_readable_message(client, body):
    r = client.post("/api/athletes", json=body)
    assert r.status_code == 422
    assert isinstance(r.json()["detail"], str) and len(r.json()["detail"]) > 5


def test_unknown_ids_are_404(client):
    for url in ("/api/athletes/999", "/api/sessions/999", "/api/recordings/999",
                "/api/recordings/999/knee-angle", "/api/recordings/999/strides",
                "/api/recordings/999/reference", "/api/athletes/999/progress"):
        r = client.get(url)
        assert r.status_code == 404, url
        assert "999" in r.json()["detail"]
    assert client.post("/api/recordings/999/reprocess", json={"method": "fusion"}).status_code == 404
    r = client.post("/api/sessions", json={"athlete_id": 999, "date": "2026-01-01"})
    assert r.status_code == 404 and "Athlete 999" in r.json()["detail"]
    r = client.post("/api/sessions/999/recordings", files={"file": ("a.csv", b"x")}, data={"role": "trial"})
    assert r.status_code == 404
    assert client.get("/api/sessions", params={"athlete_id": 999}).status_code == 404


def test_sessions_create_list_get(client):
    sid = new_session(client, side="left")
    s = client.get(f"/api/sessions/{sid}").json()
    assert s["side"] == "left" and s["calibration"] is None and s["recordings"] == []
    assert s["athlete_name"] == "Test Athlete" and s["date"] == "2026-03-01"
    listed = client.get("/api/sessions", params={"athlete_id": s["athlete_id"]}).json()
    assert [x["id"] for x in listed] == [sid]
    assert client.get(f"/api/athletes/{s['athlete_id']}").json()["n_sessions"] == 1
    r = client.post("/api/sessions", json={"athlete_id": s["athlete_id"], "date": "not-a-date"})
    assert r.status_code == 422 and "date" in r.json()["detail"]


def test_upload_validation_errors(client, sample_files, tmp_path):
    sid = new_session(client)
    url = f"/api/sessions/{sid}/recordings"
    content = sample_files["walking"].read_bytes()
    cases = [
        ({"file": ("w.csv", content)}, {"role": "warmup"}, "Unknown role"),
        ({"file": ("w.csv", content)}, {}, "role"),
        ({"file": ("w.csv", content)}, {"role": "trial", "method": "magic"}, "Unknown method"),
        ({"thigh": ("t.csv", content)}, {"role": "trial"}, "shank"),
        ({"file": ("w.csv", content), "thigh": ("t.csv", content), "shank": ("s.csv", content)},
         {"role": "trial"}, "not both"),
        ({"file": ("empty.csv", b"")}, {"role": "trial"}, "empty"),
        ({"other": ("w.csv", content)}, {"role": "trial"}, "Unexpected file field"),
    ]
    for files, data, needle in cases:
        r = client.post(url, files=files, data=data)
        assert r.status_code in (400, 422), (needle, r.status_code, r.text)
        assert needle.lower() in r.json()["detail"].lower(), (needle, r.json())
    boundary = "b0undary"
    only_role = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"role\"\r\n\r\ntrial\r\n"
                 f"--{boundary}--\r\n").encode()
    r = client.post(url, content=only_role, headers={"content-type": f"multipart/form-data; boundary={boundary}"})
    assert r.status_code == 400 and "No file" in r.json()["detail"]
    r = client.post(url, json={"role": "trial"})
    assert r.status_code == 400 and "multipart" in r.json()["detail"]
    # nothing was stored for rejected requests
    assert client.get(f"/api/sessions/{sid}").json()["recordings"] == []
    incoming = client.app.state.settings.data_dir / "incoming"
    assert not incoming.exists() or list(incoming.iterdir()) == []


def test_upload_over_the_limit_is_413_and_leaves_nothing(settings_factory, sample_files):
    from fastapi.testclient import TestClient

    from kneetrack.service.app import create_app

    settings = settings_factory(max_upload_mb=0.02)  # 20 KiB; the walking file is ~100 KB
    with TestClient(create_app(settings)) as c:
        signed_in(c)
        sid = new_session(c)
        r = upload(c, sid, sample_files["walking"], "trial")
        assert r.status_code == 413, r.text
        assert "limit" in r.json()["detail"] and "MB" in r.json()["detail"]
        assert c.get(f"/api/sessions/{sid}").json()["recordings"] == []
        incoming = settings.data_dir / "incoming"
        assert not incoming.exists() or list(incoming.iterdir()) == []
        # the same limit without a Content-Length header (chunked stream): caught while streaming
        body, ctype = _multipart(sample_files["walking"].read_bytes())

        def chunks():
            for i in range(0, len(body), 4096):
                yield body[i:i + 4096]

        r = c.post(f"/api/sessions/{sid}/recordings", content=chunks(), headers={"content-type": ctype})
        assert r.status_code == 413
        assert not incoming.exists() or list(incoming.iterdir()) == []
        assert c.get(f"/api/sessions/{sid}").json()["recordings"] == []


def _multipart(file_bytes: bytes) -> tuple[bytes, str]:
    boundary = "kneetrackboundary42"
    parts = [
        f"--{boundary}\r\nContent-Disposition: form-data; name=\"role\"\r\n\r\ntrial\r\n".encode(),
        f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"w.csv\"\r\n"
        "Content-Type: text/csv\r\n\r\n".encode() + file_bytes + b"\r\n",
        f"--{boundary}--\r\n".encode(),
    ]
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


def test_streamed_upload_without_content_length_is_stored_intact(client, sample_files):
    sid = new_session(client)
    content = sample_files["walking"].read_bytes()
    body, ctype = _multipart(content)
    r = client.post(f"/api/sessions/{sid}/recordings", content=iter([body[i:i + 777] for i in range(0, len(body), 777)]),
                    headers={"content-type": ctype})
    assert r.status_code == 202
    rec = client.get(f"/api/recordings/{r.json()['id']}").json()
    assert rec["files"][0]["sha256"] == hashlib.sha256(content).hexdigest()
    assert rec["files"][0]["size_bytes"] == len(content)


def test_openapi_documents_the_routes(client):
    spec = client.get("/openapi.json").json()
    for path in ("/api/athletes", "/api/sessions/{session_id}/recordings", "/api/recordings/{recording_id}/knee-angle",
                 "/api/recordings/{recording_id}/reprocess", "/api/athletes/{athlete_id}/progress", "/health"):
        assert path in spec["paths"], path
    upload_body = spec["paths"]["/api/sessions/{session_id}/recordings"]["post"]["requestBody"]
    assert "multipart/form-data" in upload_body["content"]


def test_plotly_is_served_locally(client):
    r = client.get("/vendor/plotly.min.js")
    assert r.status_code == 200 and "javascript" in r.headers["content-type"]
    assert len(r.content) > 1_000_000


def test_segment_ranges_only_for_continuous_and_well_formed(client, sample_files):
    sid = new_session(client)
    r = upload(client, sid, sample_files["walking"], "trial", still_range="0:10")
    assert r.status_code == 400 and "continuous" in r.json()["detail"]
    r = upload(client, sid, sample_files["walking"], "continuous", still_range="ten:20")
    assert r.status_code == 400 and "12.5:22.5" in r.json()["detail"]
    r = upload(client, sid, sample_files["walking"], "continuous", aa_range="20:10")
    assert r.status_code == 400 and "after the start" in r.json()["detail"]
    r = upload(client, sid, sample_files["walking"], "trial", max_gap_s="soon")
    assert r.status_code == 400 and "max_gap_s" in r.json()["detail"]


def test_malformed_requests_get_readable_messages(client):
    r = client.post("/api/athletes", content=b'{"name": ', headers={"content-type": "application/json"})
    assert r.status_code == 422 and "not valid JSON" in r.json()["detail"]
    r = client.post("/api/athletes")
    assert r.status_code == 422 and "needs a JSON body" in r.json()["detail"]
    r = client.get("/api/recordings/abc")
    assert r.status_code == 422 and "recording_id" in r.json()["detail"] and "integer" in r.json()["detail"]
    assert client.put("/api/athletes/1").status_code == 405  # DELETE exists since issue 23 (data rights)
