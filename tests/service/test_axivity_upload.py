"""Two Axivity AX6 .cwa files (simulated sensors, separate clocks) uploaded as a thigh + shank pair:
stored as sent, aligned by their motion, and the angle is the core's on the same files."""

from __future__ import annotations

import numpy as np
from fastapi.testclient import TestClient

from cwa_writer import write_cwa
from kneetrack.io.loaders import read_recording
from kneetrack.pipeline import process
from kneetrack.service.app import create_app
from kneetrack.service.settings import Settings
from kneetrack.simulate import random_athlete, simulate_trial

from .conftest import new_session, signed_in, wait_for


def test_ax6_pair_upload_is_stored_synchronised_and_matches_the_core(tmp_path) -> None:
    rec = simulate_trial("walking", 25.0, 100.0, random_athlete(21, side="right"), seed=21).recording
    thigh, shank = tmp_path / "thigh.cwa", tmp_path / "shank.cwa"
    write_cwa(thigh, 1.7e9, 100.0, rec.acc("thigh"), rec.gyr("thigh"))
    write_cwa(shank, 1.7e9 + 1.93, 100.0, rec.acc("shank"), rec.gyr("shank"), session_id=9)
    with TestClient(create_app(Settings(data_dir=tmp_path / "d", frontend_dir=tmp_path / "none"))) as c:
        signed_in(c)
        sid = new_session(c)
        with open(thigh, "rb") as ft, open(shank, "rb") as fs:
            r = c.post(f"/api/sessions/{sid}/recordings", data={"role": "trial", "motion": "walking"},
                       files={"thigh": ("thigh.cwa", ft), "shank": ("shank.cwa", fs)})
        assert r.status_code == 202, r.text
        body = wait_for(c, r.json()["id"], timeout_s=120)
        assert body["status"] == "done", body
        assert [f["name"] for f in body["files"]] == ["thigh.cwa", "shank.cwa"]
        stored = sorted((tmp_path / "d").rglob("*.cwa"))
        assert {p.read_bytes() for p in stored} == {thigh.read_bytes(), shank.read_bytes()}
        sync = body["conversion"]["sync"]
        assert sync["method"] == "xcorr+hinge_scan" and abs(sync["offset_s"] + 1.93) < 0.01
        direct_rec, _ = read_recording(thigh=thigh, shank=shank, side="right")
        series = c.get(f"/api/recordings/{body['id']}/knee-angle").json()
        np.testing.assert_allclose(series["knee_flexion_deg"], process(direct_rec).knee_flexion_deg, atol=1e-6)
