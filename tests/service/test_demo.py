"""`kneetrack demo`: the sample session is loaded, processed and scored against its truth, once."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from kneetrack.service.demo import create_demo_app

SAMPLES = Path(__file__).resolve().parents[2] / "sample_sessions"


@pytest.fixture
def samples_dir() -> Path:
    if not (SAMPLES / "athlete-01" / "still.csv").exists():
        pytest.skip("sample_sessions/athlete-01 has not been generated (scripts/make_sample_sessions.py)")
    return SAMPLES


def test_demo_loads_the_sample_session_processed_and_is_idempotent(tmp_path, samples_dir):
    from kneetrack.service.settings import Settings

    settings = Settings(data_dir=tmp_path / "demo", frontend_dir=tmp_path / "none")
    with TestClient(create_demo_app(settings, samples_dir=samples_dir)) as c:
        c.get(c.app.state.login_link)  # the link `kneetrack demo` prints
        sessions = c.get("/api/sessions").json()
        assert len(sessions) == 1 and sessions[0]["calibration"]["status"] == "accepted"
        recs = c.get(f"/api/sessions/{sessions[0]['id']}").json()["recordings"]
        by_motion = {r["motion"]: r for r in recs}
        stems = {p.stem for p in (samples_dir / "athlete-01").glob("*.csv") if not p.stem.endswith("_truth")}
        assert set(by_motion) == stems
        assert all(r["status"] == "done" for r in recs), [(r["motion"], r["status"], r["error"]) for r in recs]
        events = json.loads((samples_dir / "athlete-01" / "events.json").read_text())
        for motion in ("walking", "running"):
            r = by_motion[motion]
            assert r["reference"]["rmse_offset_aligned_deg"] < 5 and r["reference"]["pearson_r"] > 0.98
            n_true = len(events[motion]["initial_contact_s"])
            assert n_true - 4 <= r["summary"]["strides"]["count"] <= n_true
        for motion in ("squats", "jumps"):
            r = by_motion[motion]
            assert r["summary"]["repetitions"]["count"] == len(events[motion]["repetitions"])
        # the same angles as the command line
        from kneetrack.cli import main
        from kneetrack.io.native_csv import read_angle_csv

        folder = samples_dir / "athlete-01"
        out = tmp_path / "cli_walking.csv"
        assert main(["process", str(folder / "walking.csv"), "--still", str(folder / "still.csv"),
                     "--aa", str(folder / "aa.csv"), "-o", str(out)]) == 0
        t_cli, a_cli = read_angle_csv(out)
        csv = c.get(f"/api/recordings/{by_motion['walking']['id']}/knee-angle", params={"format": "csv"}).text
        served = np.loadtxt(io.StringIO(csv), delimiter=",", skiprows=1)
        np.testing.assert_allclose(served[:, 0], t_cli, atol=1e-6)
        np.testing.assert_allclose(served[:, 1], a_cli, atol=5.1e-5)  # the CLI writes 4 decimals
    with TestClient(create_demo_app(Settings(data_dir=tmp_path / "demo", frontend_dir=tmp_path / "none"),
                                    samples_dir=samples_dir)) as c:
        c.get(c.app.state.login_link)  # the link `kneetrack demo` prints
        assert len(c.get("/api/sessions").json()) == 1
        assert len(c.get("/api/athletes").json()) == 1
        assert len(c.get("/api/sessions/1").json()["recordings"]) == len(recs)


def test_demo_without_samples_starts_empty(tmp_path):
    from kneetrack.service.settings import Settings

    with TestClient(create_demo_app(Settings(data_dir=tmp_path / "d", frontend_dir=tmp_path / "none"),
                                    samples_dir=tmp_path / "missing")) as c:
        c.get(c.app.state.login_link)  # the link `kneetrack demo` prints
        assert c.get("/api/sessions").json() == []
        assert c.get("/health").json()["status"] == "ok"


def test_cli_registers_serve_and_demo():
    from kneetrack.cli import build_parser

    parser = build_parser()
    args = parser.parse_args(["serve", "--port", "8123", "--data-dir", "/tmp/x", "--host", "0.0.0.0"])
    assert (args.port, str(args.data_dir), args.host) == (8123, "/tmp/x", "0.0.0.0")
    args = parser.parse_args(["demo"])
    assert args.port == 8000 and args.func.__name__ == "_demo"
