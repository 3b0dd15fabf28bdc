"""Real sensor files through the API: an Xsens MT Manager thigh + shank pair (gaittoolbox S02,
GPL data used for validation only, read from ../shared and never copied) gives the same angle as
the core run directly, and is scored against the optical reference."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from kneetrack.service.app import create_app
from kneetrack.service.settings import Settings

from .conftest import new_session, signed_in, wait_for

pytestmark = pytest.mark.realdata


@pytest.fixture
def gaittoolbox(shared_data):
    folder = shared_data / "real" / "gaittoolbox-S02-walk"
    if not folder.is_dir():
        pytest.skip(f"{folder} is not present")
    pytest.importorskip("kneetrack.io.loaders", reason="the readers are not installed")
    return folder


def test_thigh_shank_pair_upload_matches_the_core_and_the_reference(tmp_path, gaittoolbox):
    from kneetrack.io.loaders import read_recording
    from kneetrack.pipeline import process

    thigh = gaittoolbox / "S02-Trial-Walk-1-000_00B40C3C.txt"
    shank = gaittoolbox / "S02-Trial-Walk-1-000_00B40C35.txt"
    with TestClient(create_app(Settings(data_dir=tmp_path / "d", frontend_dir=tmp_path / "none"))) as c:
        signed_in(c)
        sid = new_session(c)
        with open(thigh, "rb") as ft, open(shank, "rb") as fs:
            r = c.post(f"/api/sessions/{sid}/recordings", data={"role": "trial", "motion": "walking"},
                       files={"thigh": (thigh.name, ft), "shank": (shank.name, fs)})
        assert r.status_code == 202, r.text
        rec = wait_for(c, r.json()["id"], timeout_s=120)
        assert rec["status"] == "done", rec
        assert [f["name"] for f in rec["files"]] == [thigh.name, shank.name]
        assert rec["conversion"]  # the reader's report of what it did to the two clocks
        direct_rec, _ = read_recording(thigh=thigh, shank=shank, side="right")
        direct = process(direct_rec)
        series = c.get(f"/api/recordings/{rec['id']}/knee-angle").json()
        np.testing.assert_allclose(series["knee_flexion_deg"], direct.knee_flexion_deg, atol=1e-6)
        # the optical reference (right knee), as a t,knee_flexion_deg CSV in the tmp dir
        ref = np.genfromtxt(gaittoolbox / "reference.csv", delimiter=",", names=True)
        ref_csv = tmp_path / "reference.csv"
        np.savetxt(ref_csv, np.column_stack([ref["t_s"], ref["knee_flexion_right_deg"]]), delimiter=",",
                   header="t,knee_flexion_deg", comments="", fmt="%.4f")
        with open(ref_csv, "rb") as fh:
            m = c.post(f"/api/recordings/{rec['id']}/reference", files={"file": ("reference.csv", fh)})
        assert m.status_code == 200, m.text
        metrics = m.json()
        assert metrics["n"] > 900 and metrics["pearson_r"] > 0.9
        strides = c.get(f"/api/recordings/{rec['id']}/strides").json()
        assert strides["kind"] == "gait" and len(strides["items"]) >= 3
        print("gaittoolbox S02 right knee via the API:", {k: metrics[k] for k in ("rmse_deg", "rmse_offset_aligned_deg",
                                                                              "pearson_r", "time_offset_s")})
