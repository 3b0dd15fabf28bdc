"""The report as a job of either runner (threads here, Dramatiq), its failure told in words, the
progress over earlier sessions, and bouts plugging into the parts of a report."""

from __future__ import annotations

import shutil
import subprocess
import time

import pytest

from kneetrack.service.db import session_scope
from kneetrack.service.models import Session
from kneetrack.service.report import content, jobs, pdf, tables

from .conftest import upload, wait_for
from .test_job_queue import NO_REDIS, QueueApp, _stub_broker


def get_report(c, sid: int, timeout_s: float = 60.0):
    deadline = time.monotonic() + timeout_s
    while (r := c.get(f"/api/sessions/{sid}/report.pdf")).status_code == 202:
        assert time.monotonic() < deadline, r.json()
        time.sleep(0.1)
    return r


def pdf_words(data: bytes) -> list[str]:
    return subprocess.run(["pdftotext", "-", "-"], input=data, check=True, capture_output=True).stdout.decode().split()


def session_with_walking(c, sample_files, athlete_id: int, date: str) -> int:
    sid = c.post("/api/sessions", json={"athlete_id": athlete_id, "date": date, "side": "right"}).json()["id"]
    for role in ("still", "aa"):
        assert wait_for(c, upload(c, sid, sample_files[role], role).json()["id"])["status"] == "done"
    assert wait_for(c, upload(c, sid, sample_files["walking"], "trial", "walking").json()["id"])["status"] == "done"
    return sid


def test_the_report_job_runs_on_a_dramatiq_worker(settings_factory, sample_files, monkeypatch):
    calls, real = [], jobs.build

    def build(*args):
        calls.append(args[2:])
        return real(*args)

    monkeypatch.setattr(jobs, "build", build)
    settings = settings_factory(broker_url=NO_REDIS, rate_limit_storage="memory://")
    with QueueApp(settings, _stub_broker(settings)) as c:
        athlete = c.post("/api/athletes", json={"name": "Queue Athlete", "side": "right"}).json()
        sid = session_with_walking(c, sample_files, athlete["id"], "2026-03-01")
        first = c.get(f"/api/sessions/{sid}/report.pdf")
        assert first.status_code == 202 and first.json() == {
            "session_id": sid, "status": "queued", "detail": "The report is being made; ask again in a moment."}
        r = get_report(c, sid)
        assert r.status_code == 200 and r.content.startswith(b"%PDF-")
        assert len(calls) == 1 and calls[0][0] == sid  # one job, run by the worker, not the request


def test_a_failed_report_says_why_and_a_change_tries_again(client, sample_files, monkeypatch):
    athlete = client.post("/api/athletes", json={"name": "Failing Report"}).json()
    sid = session_with_walking(client, sample_files, athlete["id"], "2026-03-01")
    real = pdf.render
    monkeypatch.setattr(pdf, "render", lambda *a: (_ for _ in ()).throw(ValueError("no room on the page")))
    r = get_report(client, sid)
    assert r.status_code == 422 and "could not be made (ValueError: no room on the page)" in r.json()["detail"]
    assert client.get(f"/api/sessions/{sid}/report.pdf").status_code == 422  # not tried again as it is
    monkeypatch.setattr(pdf, "render", real)
    rid = client.get(f"/api/sessions/{sid}").json()["recordings"][-1]["id"]
    assert client.post(f"/api/recordings/{rid}/reprocess", json={}).status_code == 202
    wait_for(client, rid)
    assert get_report(client, sid).status_code == 200


def test_progress_over_earlier_sessions_as_the_api_answers(client, sim_files):
    athlete = client.post("/api/athletes", json={"name": "Two Sessions", "side": "right"}).json()
    early = session_with_walking(client, sim_files, athlete["id"], "2026-03-01")
    late = session_with_walking(client, sim_files, athlete["id"], "2026-03-08")
    api = client.get(f"/api/athletes/{athlete['id']}/progress",  # as the progress page asks
                     params={"motion": "walking", "metric": "peak_swing_flexion_deg"}).json()
    assert [p["session_id"] for p in api["points"]] == [early, late]
    app = client.app.state
    with session_scope(app.sessionmaker) as db:
        late_c = content.gather(db, app.store, db.get(Session, late), with_angle=False)
        early_c = content.gather(db, app.store, db.get(Session, early), with_angle=False)
    assert late_c.progress["walking"] == api  # the later session's report: both sessions
    assert early_c.progress["walking"]["points"] == api["points"][:1]  # the earlier one: only itself
    assert early_c.session["side"] == "right"
    if shutil.which("pdftotext"):
        for c, first in ((late_c, False), (early_c, True)):
            text = " ".join(pdf_words(pdf.render(c, "2026-03-09")))
            assert "peak flexion in swing over this athlete's sessions up to this one" in text
            assert ("(the first session: a trend shows once there are more)" in text) is first


def _rec(summary: dict) -> dict:
    return {"id": 5, "motion": "running", "method": "fusion", "summary": summary, "reference": {"rmse_deg": 1.0}}


def _strides() -> dict:
    items = [{"index": i, "t_start_s": t, "t_end_s": t + 0.7, "peak_swing_flexion_deg": 90.0 + i}
             for i, t in enumerate((1.0, 1.7, 2.4, 10.0, 10.7))]
    return {"kind": "gait", "items": items, "cycle": None}


def test_a_recording_without_bouts_is_one_part():
    parts = content.split_bouts(_rec({"duration_s": 12.0}), _strides(), {})
    assert len(parts) == 1 and parts[0].bout is None and len(parts[0].strides["items"]) == 5
    assert parts[0].label == "running" and parts[0].summary == {"duration_s": 12.0}


def test_bouts_split_a_recording_into_parts_and_table_rows():
    bouts = [{"t_start_s": 0.5, "t_end_s": 5.0, "label": "warm-up", "summary": {"duration_s": 4.5}},
             {"t_start_s": 9.5, "t_end_s": 12.0, "summary": {"duration_s": 2.5}}]
    parts = content.split_bouts(_rec({"duration_s": 12.0, "bouts": bouts}), _strides(), {})
    assert [p.label for p in parts] == ["warm-up (bout 1)", "running (bout 2)"]
    assert [[it["index"] for it in p.strides["items"]] for p in parts] == [[0, 1, 2], [3, 4]]
    c = content.Content(session={}, athlete={}, parts=parts, calibration_recordings=[], other_recordings=[])
    summary, strides = tables.summary_table(c), tables.stride_table(c)
    assert list(summary["Bout"]) == [1, 2] and list(summary["Duration (s)"]) == [4.5, 2.5]
    assert list(summary["Bout start (s)"]) == [0.5, 9.5]
    assert summary["Reference RMSE (deg)"].isna().all()  # the reference scores the whole recording, not a bout
    assert list(strides["Bout"]) == [1, 1, 1, 2, 2] and list(strides["Number"]) == [1, 2, 3, 4, 5]
    assert list(strides["Peak swing flexion (deg)"]) == [90.0, 91.0, 92.0, 93.0, 94.0]


@pytest.mark.parametrize("value, unit, text", [(61.166, "deg", "61.2"), (0.99997, "r", "1.000"), (None, "deg", "–"),
                                               (13, None, "13"), (101.049, "cadence", "101.0"), (1.18754, "s", "1.19")])
def test_report_number_format(value, unit, text):
    assert pdf.fmt(value, unit) == text


def test_one_report_job_at_a_time_per_session(client, sample_files, monkeypatch):
    """Polled while the job runs and the session changes: no second job until the first is done,
    then one for the new state."""
    athlete = client.post("/api/athletes", json={"name": "Busy Session"}).json()
    sid = session_with_walking(client, sample_files, athlete["id"], "2026-03-01")
    submitted = []
    monkeypatch.setattr(client.app.state.jobs, "submit_report", lambda *args: submitted.append(args))
    assert client.get(f"/api/sessions/{sid}/report.pdf").status_code == 202
    assert wait_for(client, upload(client, sid, sample_files["walking"], "trial", "walking2").json()["id"])
    assert client.get(f"/api/sessions/{sid}/report.pdf").status_code == 202
    assert len(submitted) == 1  # the first job is still queued: no second one
    monkeypatch.undo()
    jobs.build(client.app.state.sessionmaker, client.app.state.store, *submitted[0])  # the job runs
    r = get_report(client, sid)
    assert r.status_code == 200
    assert "walking2" in " ".join(pdf_words(r.content)) if shutil.which("pdftotext") else True
