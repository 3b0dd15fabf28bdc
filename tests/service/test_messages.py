"""Messages a coach reads in the dashboard show neither the server's storage paths nor
command-line flags: failed recordings, refused references, error answers, live errors."""

from __future__ import annotations

import re

from kneetrack.service.messages import coach_message

from .conftest import new_session, upload, wait_for

_FLAG = re.compile(r"(?<![\w-])--[a-z]")


def _clean(text: str) -> bool:
    return "recordings/" not in text and "incoming/" not in text and not _FLAG.search(text) \
        and "kneetrack evaluate" not in text


def test_coach_message_removes_paths_and_flags():
    msg = coach_message("/srv/kt/recordings/83/reference/001__g.bin: not a reference. Swap --thigh and --shank, "
                        "or pass --on-long-gap longest / raise --max-gap; column? kneetrack evaluate --column NAME, "
                        "or --side. Use --method fusion. If the names are misleading, pass --no-name-check.")
    assert _clean(msg), msg
    assert msg.startswith("g.bin: not a reference.") and "on_long_gap longest" in msg and "max_gap_s" in msg
    assert "method fusion" in msg and "rename the files" in msg
    # units, URLs and API paths are not paths of the store
    assert coach_message("m/s^2 and deg/s; see https://example.org/a/b/c or /api/methods") == \
        "m/s^2 and deg/s; see https://example.org/a/b/c or /api/methods"


def test_a_refused_reference_and_an_unreadable_stored_one_say_no_path(client, sample_files, tmp_path):
    sid = new_session(client)
    rid = upload(client, sid, sample_files["walking"], "trial").json()["id"]
    assert wait_for(client, rid)["status"] == "done"
    bad = tmp_path / "mocap.csv"
    bad.write_text("time,hip,ankle\n0,1,2\n0.01,1,2\n0.02,1,2\n")
    with open(bad, "rb") as fh:
        r = client.post(f"/api/recordings/{rid}/reference", files={"file": ("mocap.csv", fh)})
    assert r.status_code == 422 and "mocap.csv" in r.json()["detail"], r.text
    assert _clean(r.json()["detail"]), r.json()["detail"]
    with open(sample_files["walking_truth"], "rb") as fh:
        assert client.post(f"/api/recordings/{rid}/reference", files={"file": ("truth.csv", fh)}).status_code == 200
    stored = sorted((client.app.state.settings.data_dir / "recordings" / str(rid) / "reference").iterdir())[-1]
    stored.write_text("garbage\n")  # the stored file went bad (disk, hand edit): read again on GET
    r = client.get(f"/api/recordings/{rid}/reference")
    assert r.status_code == 422, r.text
    assert _clean(r.json()["detail"]) and str(client.app.state.settings.data_dir) not in r.text, r.text


def test_a_failed_recording_says_no_path_and_no_flag(client, sample_files):
    sid = new_session(client)
    rid = upload(client, sid, sample_files["walking"], "trial", acc_unit="g").json()["id"]  # a native CSV
    rec = wait_for(client, rid)
    assert rec["status"] == "failed" and "native kneetrack CSV" in rec["error"]
    assert "acc_unit" in rec["error"] and _clean(rec["error"]), rec["error"]
    rid = upload(client, sid, sample_files["walking"], "trial", method="paper").json()["id"]  # no calibration
    rec = wait_for(client, rid)
    assert rec["status"] == "failed" and _clean(rec["error"]), rec["error"]


def test_live_errors_say_no_flag(tmp_path):
    from kneetrack.service.live import session as live_session

    published: list[str] = []

    class _Probe:
        publish = published.append
        error = live_session.LiveSession.error

    _Probe().error("calibration_failed", "thigh and shank look swapped: swap the --thigh/--shank options.")
    assert "--" not in published[0] and "'thigh'/'shank'" in published[0]
