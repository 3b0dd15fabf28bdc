"""GET .../knee-angle answers a bounded number of points by default (a 10 M-row recording once gave
288 MB of JSON); the full resolution is the CSV, streamed in chunks."""

from __future__ import annotations

import io

import numpy as np
from fastapi.testclient import TestClient

from kneetrack.service import results
from kneetrack.service.app import create_app

from .conftest import calibrated_session, signed_in, upload, wait_for


def test_knee_angle_json_is_capped_and_csv_is_full_and_streamed(settings_factory, sample_files, monkeypatch):
    assert settings_factory().max_angle_points == 50_000
    with TestClient(create_app(settings_factory(max_angle_points=500))) as c:
        signed_in(c)
        sid = calibrated_session(c, sample_files)
        rid = upload(c, sid, sample_files["walking"], "trial", motion="walking").json()["id"]
        assert wait_for(c, rid)["status"] == "done"
        url = f"/api/recordings/{rid}/knee-angle"
        for params in ({}, {"max_points": 100_000}):
            body = c.get(url, params=params).json()
            assert body["n_total"] == 1200 and body["decimated"] and len(body["t"]) <= 500, params
        small = c.get(url, params={"max_points": 100}).json()
        assert len(small["t"]) <= 100 and small["decimated"]
        assert max(small["knee_flexion_deg"]) == max(body["knee_flexion_deg"])  # peaks survive

        monkeypatch.setattr(results, "_CSV_CHUNK_ROWS", 70)  # many chunks
        csv = c.get(url, params={"format": "csv"})
        assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
        assert "content-length" not in csv.headers  # streamed
        rows = np.loadtxt(io.StringIO(csv.text), delimiter=",", skiprows=1)
        assert rows.shape == (1200, 2) and np.all(np.diff(rows[:, 0]) > 0)
        assert csv.text.splitlines()[0] == "t,knee_flexion_deg"
        assert c.get(f"/api/recordings/{rid + 1}/knee-angle", params={"format": "csv"}).status_code == 404
