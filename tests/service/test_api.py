"""API tests over SQLite (and PostgreSQL when reachable): every route and its error paths."""

from __future__ import annotations

import hashlib
import io

import numpy as np
import pytest

from .conftest import new_session, upload, wait_for


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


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


def test_calibration_then_trial_end_to_end(client, sample_files, settings_factory):
    sid = new_session(client)
    still_id = upload(client, sid, sample_files["still"], "still").json()["id"]
    aa = upload(client, sid, sample_files["aa"], "aa")
    assert aa.status_code == 202 and aa.json()["status"] == "queued"
    assert wait_for(client, still_id)["status"] == "done"
    aa_body = wait_for(client, aa.json()["id"])
    assert aa_body["status"] == "done", aa_body
    session = client.get(f"/api/sessions/{sid}").json()
    cal = session["calibration"]
    assert cal is not None and cal["status"] == "accepted"
    assert (cal["still_recording_id"], cal["aa_recording_id"]) == (still_id, aa.json()["id"])
    assert cal["quality"]

    r = upload(client, sid, sample_files["walking"], "trial", motion="walking")
    rec = wait_for(client, r.json()["id"])
    assert rec["status"] == "done", rec
    assert rec["progress_pct"] == 100 and rec["error"] is None
    assert rec["files"] == [{"name": "walking.csv", "size_bytes": sample_files["walking"].stat().st_size,
                             "sha256": _sha(sample_files["walking"])}]
    assert rec["summary"]["n_samples"] == 1200
    assert rec["summary"]["sampling_rate_hz"] == pytest.approx(100.0)
    assert rec["calibration_quality"]

    # the stored angle equals the core pipeline run directly (what the CLI does)
    from kneetrack.calibration import calibrate
    from kneetrack.io.native_csv import read_native_csv
    from kneetrack.pipeline import process

    cal_direct = calibrate(read_native_csv(sample_files["still"]), read_native_csv(sample_files["aa"]), side="right")
    direct = process(read_native_csv(sample_files["walking"]), calibration=cal_direct)
    series = client.get(f"/api/recordings/{rec['id']}/knee-angle").json()
    assert series["n_total"] == 1200 and not series["decimated"]
    np.testing.assert_allclose(series["knee_flexion_deg"], direct.knee_flexion_deg, atol=1e-6)
    assert rec["summary"]["max_deg"] == pytest.approx(float(np.max(direct.knee_flexion_deg)))

    # decimation keeps the extremes
    dec = client.get(f"/api/recordings/{rec['id']}/knee-angle", params={"max_points": 100}).json()
    assert dec["decimated"] and len(dec["t"]) <= 100 and dec["n_total"] == 1200
    assert max(dec["knee_flexion_deg"]) == pytest.approx(max(series["knee_flexion_deg"]))
    assert min(dec["knee_flexion_deg"]) == pytest.approx(min(series["knee_flexion_deg"]))
    assert np.all(np.diff(dec["t"]) > 0)

    csv = client.get(f"/api/recordings/{rec['id']}/knee-angle", params={"format": "csv"})
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    rows = np.loadtxt(io.StringIO(csv.text), delimiter=",", skiprows=1)
    assert csv.text.splitlines()[0] == "t,knee_flexion_deg" and rows.shape == (1200, 2)
    np.testing.assert_allclose(rows[:, 1], direct.knee_flexion_deg, atol=1e-5)

    strides = client.get(f"/api/recordings/{rec['id']}/strides").json()
    assert strides["kind"] in ("gait", "none")

    # the session lists its recordings
    listed = client.get(f"/api/sessions/{sid}").json()["recordings"]
    assert [x["role"] for x in listed] == ["still", "aa", "trial"]


def test_trial_before_calibration_is_reprocessed_when_calibration_arrives(client, sample_files):
    sid = new_session(client)
    trial_id = upload(client, sid, sample_files["walking"], "trial", motion="walking").json()["id"]
    first = wait_for(client, trial_id)
    # processed calibration-free at once (or failed if the core cannot do that), never left waiting
    assert first["status"] in ("done", "failed")
    still_id = upload(client, sid, sample_files["still"], "still").json()["id"]
    aa_id = upload(client, sid, sample_files["aa"], "aa").json()["id"]
    wait_for(client, still_id), wait_for(client, aa_id)
    assert client.get(f"/api/sessions/{sid}").json()["calibration"] is not None
    client.app.state.jobs.wait_idle(60)
    final = wait_for(client, trial_id)
    assert final["status"] == "done", final
    assert not any("No accepted calibration" in w for w in final["warnings"])
    assert final["calibration_quality"]["aa"]


def test_paper_method_without_calibration_fails_clearly_then_reprocess_works(client, sample_files):
    sid = new_session(client)
    rid = upload(client, sid, sample_files["walking"], "trial", method="paper").json()["id"]
    failed = wait_for(client, rid)
    assert failed["status"] == "failed"
    assert "still" in failed["error"] and "AA" in failed["error"]
    # the fix: reprocess with the default method
    r = client.post(f"/api/recordings/{rid}/reprocess", json={"method": "fusion"})
    assert r.status_code == 202 and r.json() == {"id": rid, "status": "queued"}
    after = wait_for(client, rid)
    assert after["method"] == "fusion"
    # ...or upload the calibration: the failed paper trial... was switched to fusion above; run paper again
    for role in ("still", "aa"):
        wait_for(client, upload(client, sid, sample_files[role], role).json()["id"])
    client.app.state.jobs.wait_idle(60)
    r = client.post(f"/api/recordings/{rid}/reprocess", json={"method": "paper"})
    assert r.status_code == 202
    done = wait_for(client, rid)
    assert done["status"] == "done" and done["method"] == "paper", done
    assert client.get(f"/api/recordings/{rid}/knee-angle").json()["method"] == "paper"


def test_bad_file_fails_readably_and_keeps_the_file(client, tmp_path, settings_factory):
    sid = new_session(client)
    bad = tmp_path / "broken.csv"
    bad.write_bytes(b"this is,not,an imu file\n1,2,3\n")
    rid = upload(client, sid, bad, "trial").json()["id"]
    rec = wait_for(client, rid)
    assert rec["status"] == "failed"
    assert "column" in rec["error"].lower() or "format" in rec["error"].lower()
    assert "Traceback" not in rec["error"]
    assert rec["files"][0]["sha256"] == _sha(bad)
    stored = list((client.app.state.settings.data_dir / "recordings" / str(rid) / "input").iterdir())
    assert len(stored) == 1 and stored[0].read_bytes() == bad.read_bytes()
    # results of a failed recording: 409 with the reason, not a crash
    r = client.get(f"/api/recordings/{rid}/knee-angle")
    assert r.status_code == 409 and "failed" in r.json()["detail"]
    # reprocessing answers and finishes (fails again: the file is still broken), never hangs
    assert client.post(f"/api/recordings/{rid}/reprocess").status_code == 202
    assert wait_for(client, rid)["status"] == "failed"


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


def test_reference_upload_and_series(client, sample_files, tmp_path):
    sid = new_session(client)
    for role in ("still", "aa"):
        wait_for(client, upload(client, sid, sample_files[role], role).json()["id"])
    rid = upload(client, sid, sample_files["walking"], "trial", motion="walking").json()["id"]
    assert client.get(f"/api/recordings/{rid}/reference").status_code in (404, 409)
    wait_for(client, rid)
    assert client.get(f"/api/recordings/{rid}/reference").status_code == 404
    with open(sample_files["walking_truth"], "rb") as fh:
        r = client.post(f"/api/recordings/{rid}/reference", files={"file": ("truth.csv", fh)})
    assert r.status_code == 200, r.text
    m = r.json()
    assert m["rmse_deg"] < 5 and m["pearson_r"] > 0.98 and m["n"] > 1000
    assert client.get(f"/api/recordings/{rid}").json()["reference"]["rmse_deg"] == pytest.approx(m["rmse_deg"])
    series = client.get(f"/api/recordings/{rid}/reference").json()
    err = np.array(series["estimate_deg"]) - np.array(series["reference_deg"])
    np.testing.assert_allclose(series["error_deg"], err, atol=1e-9)
    assert len(series["t"]) > 1000 and np.sqrt(np.mean(err ** 2)) < 5
    # a broken reference: 422 with the reason, the previous reference stays
    bad = tmp_path / "bad_ref.csv"
    bad.write_text("time,angle\n0,1\n")
    with open(bad, "rb") as fh:
        r = client.post(f"/api/recordings/{rid}/reference", files={"file": ("bad.csv", fh)})
    assert r.status_code == 422 and "knee_flexion_deg" in r.json()["detail"]
    assert client.get(f"/api/recordings/{rid}").json()["reference"]["rmse_deg"] == pytest.approx(m["rmse_deg"])
    # reprocessing keeps the comparison (recomputed against the stored reference)
    client.post(f"/api/recordings/{rid}/reprocess", json={"method": "paper"})
    again = wait_for(client, rid)
    assert again["status"] == "done" and again["reference"]["n"] > 1000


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
