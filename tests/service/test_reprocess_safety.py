"""A reprocess request that cannot work is refused before anything changes, and one that fails
while running keeps the last good result (it once left the recording failed: 409 on its angle)."""

from __future__ import annotations

from .conftest import new_session, upload, wait_for


def _done_trial(client, sample_files) -> tuple[int, dict]:
    sid = new_session(client)
    rid = upload(client, sid, sample_files["walking"], "trial", motion="walking").json()["id"]
    rec = wait_for(client, rid)
    assert rec["status"] == "done", rec
    return rid, client.get(f"/api/recordings/{rid}/knee-angle").json()


def test_bad_reader_options_are_refused_and_the_result_kept(client, sample_files):
    rid, before = _done_trial(client, sample_files)
    url = f"/api/recordings/{rid}/reprocess"
    for options, words in (({"rate_hz": "abc"}, "rate_hz must be a number"),
                           ({"rate_hz": -5}, "rate_hz must be a positive number"),
                           ({"max_gap_s": "nan"}, "max_gap_s must be a positive number"),
                           ({"acc_unit": "furlong"}, "acc_unit: 'furlong' is not an accelerometer unit"),
                           ({"gyr_unit": "rpm"}, "gyr_unit: 'rpm' is not a gyroscope unit"),
                           ({"sync": "magic"}, "sync must be one of auto, clock, xcorr, start"),
                           ({"on_long_gap": "ignore"}, "on_long_gap must be one of error, longest"),
                           ({"columns": 5}, "columns must be a column mapping")):
        r = client.post(url, json={"reader_options": options})
        assert r.status_code == 400 and words in r.json()["detail"], (options, r.text)
    assert client.get(f"/api/recordings/{rid}").json()["status"] == "done"
    assert client.app.state.store.load_result_settings(rid)["reader_options"] == {}
    assert client.get(f"/api/recordings/{rid}/knee-angle").json() == before


def test_unknown_params_are_refused_with_the_known_keys(client, sample_files):
    rid, _ = _done_trial(client, sample_files)
    r = client.post(f"/api/recordings/{rid}/reprocess", json={"params": {"cutoff_hz": 6}})
    assert r.status_code == 422
    assert "cutoff_hz" in r.json()["detail"] and "still_range, aa_range" in r.json()["detail"]
    r = client.post(f"/api/recordings/{rid}/reprocess", json={"params": {"still_range": "1:2"}})
    assert r.status_code == 400 and "continuous" in r.json()["detail"]
    assert client.get(f"/api/recordings/{rid}").json()["status"] == "done"


def test_a_method_that_cannot_run_is_refused_and_the_result_kept(client, sample_files):
    rid, before = _done_trial(client, sample_files)  # the session has no calibration
    r = client.post(f"/api/recordings/{rid}/reprocess", json={"method": "paper"})
    assert r.status_code == 400 and "calibration" in r.json()["detail"]
    assert client.get(f"/api/recordings/{rid}").json()["status"] == "done"
    assert client.get(f"/api/recordings/{rid}/knee-angle").json() == before


def test_a_reprocess_that_fails_while_running_keeps_the_last_good_result(client, sample_files):
    rid, before = _done_trial(client, sample_files)
    r = client.post(f"/api/recordings/{rid}/reprocess",
                    json={"format": "generic", "reader_options": {"columns": "t=nope,acc_x=nada"}})
    assert r.status_code == 202, r.text
    rec = wait_for(client, rid)
    assert rec["status"] == "done", rec
    assert rec["warnings"][0].startswith("Reprocessing failed, so the previous result is kept: ")
    assert "recordings/" not in rec["warnings"][0] and "--" not in rec["warnings"][0]
    assert rec["format"] == "auto" and rec["method"] == "fusion"
    from kneetrack.service.models import Recording

    with client.app.state.sessionmaker() as db:
        assert db.get(Recording, rid).reader_options == {}  # the settings of the kept result
    assert client.get(f"/api/recordings/{rid}/knee-angle").json() == before
    # a good reprocess afterwards replaces the warning with its own result
    assert client.post(f"/api/recordings/{rid}/reprocess", json={"method": "fusion"}).status_code == 202
    again = wait_for(client, rid)
    assert again["status"] == "done" and not any(w.startswith("Reprocessing failed") for w in again["warnings"])


def test_upload_refuses_unknown_units_and_bad_options(client, sample_files):
    sid = new_session(client)
    r = upload(client, sid, sample_files["walking"], "trial", acc_unit="furlong")
    assert r.status_code == 400 and "acc_unit: 'furlong' is not an accelerometer unit" in r.json()["detail"]
    assert "g, m/s2" in r.json()["detail"] or "m/s2" in r.json()["detail"]
    r = upload(client, sid, sample_files["walking"], "trial", rate_hz="abc")
    assert r.status_code == 400 and "rate_hz must be a number" in r.json()["detail"]
    assert client.get(f"/api/sessions/{sid}").json()["recordings"] == []
