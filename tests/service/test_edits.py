"""PATCH of an athlete, a session and a recording: only what is sent changes, what depends on it is
recomputed (a session's leg: the calibration and every recording; a motion label: the analysis),
the raw files never change, and the club and role rules hold as for every other route."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from .conftest import calibrated_session, new_session, signed_in, upload, wait_for


def _athlete(client) -> dict:
    return client.post("/api/athletes", json={"name": "Ann", "notes": "ACL 2026", "side": "left"}).json()


def test_patch_athlete_changes_only_what_is_sent(client):
    a = _athlete(client)
    r = client.patch(f"/api/athletes/{a['id']}", json={"notes": "ACL left, week 12"})
    assert r.status_code == 200, r.text
    assert (r.json()["name"], r.json()["notes"], r.json()["side"]) == ("Ann", "ACL left, week 12", "left")
    r = client.patch(f"/api/athletes/{a['id']}", json={"name": "  Ann B.  ", "notes": None})
    assert (r.json()["name"], r.json()["notes"]) == ("Ann B.", "ACL left, week 12")
    assert client.get(f"/api/athletes/{a['id']}").json()["name"] == "Ann B."


@pytest.mark.parametrize("body", [{"name": "   "}, {"side": "middle"}, {"height_cm": 180}, {"notes": "x" * 10_001}])
def test_patch_athlete_refuses_bad_values_and_changes_nothing(client, body):
    a = _athlete(client)
    r = client.patch(f"/api/athletes/{a['id']}", json=body)
    assert r.status_code == 422, r.text
    after = client.get(f"/api/athletes/{a['id']}").json()
    assert (after["name"], after["notes"], after["side"]) == ("Ann", "ACL 2026", "left")


def test_patch_is_scoped_by_club_and_role(client, coach_b_client, anon_client):
    a = _athlete(client)
    sid = client.post("/api/sessions", json={"athlete_id": a["id"], "date": "2026-03-01"}).json()["id"]
    for path in (f"/api/athletes/{a['id']}", f"/api/sessions/{sid}"):
        assert coach_b_client.patch(path, json={"notes": "not mine"}).status_code == 404
        assert anon_client.patch(path, json={"notes": "anon"}).status_code == 401
    athlete = signed_in(anon_client, "ann", "athlete", athlete_id=a["id"])
    assert athlete.patch(f"/api/athletes/{a['id']}", json={"notes": "mine"}).status_code == 403
    assert client.get(f"/api/athletes/{a['id']}").json()["notes"] == "ACL 2026"


def test_patch_session_date_and_notes(client):
    sid = new_session(client)
    r = client.patch(f"/api/sessions/{sid}", json={"date": "2026-04-02", "notes": "treadmill 8 km/h"})
    assert r.status_code == 200, r.text
    body = client.get(f"/api/sessions/{sid}").json()
    assert (body["date"], body["notes"], body["side"]) == ("2026-04-02", "treadmill 8 km/h", "right")
    assert client.patch(f"/api/sessions/{sid}", json={"date": "2026-02-30"}).status_code == 422


def test_a_new_leg_calibrates_again_and_reprocesses_every_recording(client, sample_files):
    from kneetrack.calibration import calibrate
    from kneetrack.io.native_csv import read_native_csv
    from kneetrack.pipeline import process

    sid = calibrated_session(client, sample_files)
    trial = wait_for(client, upload(client, sid, sample_files["walking"], "trial", motion="walking").json()["id"])
    before = client.get(f"/api/recordings/{trial['id']}/knee-angle").json()["knee_flexion_deg"]
    sha = hashlib.sha256(sample_files["walking"].read_bytes()).hexdigest()

    r = client.patch(f"/api/sessions/{sid}", json={"side": "left"})
    assert r.status_code == 200 and r.json()["side"] == "left"
    for rec in client.get(f"/api/sessions/{sid}").json()["recordings"]:
        assert wait_for(client, rec["id"])["status"] == "done", rec
    session = client.get(f"/api/sessions/{sid}").json()
    assert session["calibration"] is not None

    # the stored result is what the pipeline gives for the left leg, not the right leg's any more
    cal_left = calibrate(read_native_csv(sample_files["still"]), read_native_csv(sample_files["aa"]), side="left")
    direct = process(read_native_csv(sample_files["walking"]), calibration=cal_left)
    after = client.get(f"/api/recordings/{trial['id']}/knee-angle").json()["knee_flexion_deg"]
    np.testing.assert_allclose(after, direct.knee_flexion_deg, atol=1e-6)
    assert not np.allclose(after, before, atol=1e-3)
    assert client.get(f"/api/recordings/{trial['id']}").json()["files"][0]["sha256"] == sha

    # the same leg again changes nothing and queues nothing
    client.patch(f"/api/sessions/{sid}", json={"side": "left"})
    assert client.get(f"/api/recordings/{trial['id']}").json()["status"] == "done"


def test_a_new_motion_label_analyses_the_recording_again(client, sample_files):
    sid = calibrated_session(client, sample_files)
    rec = wait_for(client, upload(client, sid, sample_files["walking"], "trial", motion="squats").json()["id"])
    assert client.get(f"/api/recordings/{rec['id']}/strides").json()["kind"] == "repetitions"

    r = client.patch(f"/api/recordings/{rec['id']}", json={"motion": " walking ", "notes": "first 2 min"})
    assert r.status_code == 200, r.text
    assert (r.json()["motion"], r.json()["notes"]) == ("walking", "first 2 min")
    assert wait_for(client, rec["id"])["status"] == "done"
    assert client.get(f"/api/recordings/{rec['id']}/strides").json()["kind"] == "gait"

    # notes alone do not process it again
    r = client.patch(f"/api/recordings/{rec['id']}", json={"notes": "2 min, 8 km/h"})
    assert r.json()["status"] == "done" and r.json()["notes"] == "2 min, 8 km/h"
    assert client.patch(f"/api/recordings/{rec['id']}", json={"role": "aa"}).status_code == 422
