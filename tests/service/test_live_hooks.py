"""The hooks the live package calls: session lookup and a finished stream stored as a recording."""

from __future__ import annotations

import shutil

from kneetrack.service.live_hooks import ServiceLiveHooks

from .conftest import calibrated_session, wait_for


def test_live_stream_becomes_a_reviewable_recording(client, sample_files, tmp_path):
    state = client.app.state
    hooks = ServiceLiveHooks(state.sessionmaker, state.store, state.jobs)
    assert hooks.session_info(999) is None
    sid = calibrated_session(client, sample_files)
    info = hooks.session_info(sid)
    assert info["side"] == "right" and info["calibration"]["R_jcs_shank"]
    stream = tmp_path / "live-stream.csv"
    shutil.copyfile(sample_files["walking"], stream)
    rid = hooks.store_recording(sid, stream, role="trial", motion="live", meta={"gaps": []})
    assert hooks.store_recording(999, stream) is None
    rec = wait_for(client, rid)
    assert rec["status"] == "done" and rec["motion"] == "live" and rec["role"] == "trial"
    assert rec["files"][0]["size_bytes"] == stream.stat().st_size
    stream.unlink()  # the recording owns its own copy
    assert client.get(f"/api/recordings/{rid}/knee-angle").json()["n_total"] == 1200
    assert client.app.state.live_hub is None or hasattr(client.app.state.live_hub, "hooks")


def test_athlete_progress_across_sessions(client, sim_files):
    sample_files = sim_files
    a = client.post("/api/athletes", json={"name": "Progress"}).json()
    ids = []
    for date in ("2026-04-08", "2026-04-01"):
        s = client.post("/api/sessions", json={"athlete_id": a["id"], "date": date}).json()
        for role in ("still", "aa"):
            wait_for(client, _upload(client, s["id"], sample_files[role], role))
        ids.append((date, _upload(client, s["id"], sample_files["walking"], "trial", "walking")))
    for _, rid in ids:
        assert wait_for(client, rid)["status"] == "done"
    out = client.get(f"/api/athletes/{a['id']}/progress", params={"motion": "walking",
                                                                   "metric": "peak_swing_flexion_deg"}).json()
    assert [p["date"] for p in out["points"]] == ["2026-04-01", "2026-04-08"]  # ordered by session date
    strides = client.get(f"/api/recordings/{ids[0][1]}/strides").json()
    assert strides["kind"] == "gait" and len(strides["items"]) >= 5
    vals = [it["peak_swing_flexion_deg"] for it in strides["items"]]
    assert out["points"][1]["n"] == len(vals) and out["points"][1]["recording_id"] == ids[0][1]
    assert abs(out["points"][1]["mean"] - sum(vals) / len(vals)) < 1e-9
    assert client.get(f"/api/athletes/{a['id']}/progress", params={"motion": "running"}).json()["points"] == []
    r = client.get(f"/api/athletes/{a['id']}/progress", params={"metric": "speed"})
    assert r.status_code == 400 and "Unknown metric" in r.json()["detail"]


def _upload(client, sid, path, role, motion=""):
    with open(path, "rb") as fh:
        return client.post(f"/api/sessions/{sid}/recordings", files={"file": (path.name, fh)},
                           data={"role": role, "motion": motion}).json()["id"]
