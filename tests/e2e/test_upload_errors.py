"""Uploads that go wrong, as a coach would meet them: a thigh + shank pair in
the wrong format fails processing with the server's message next to the
recording (file kept, reprocess offered); a non-CSV reference is refused next
to its file on the review page."""

from __future__ import annotations

import time

import pytest

from .conftest import api_call, screenshot

pytestmark = pytest.mark.browser


def test_pair_upload_failure_is_explained(server, page, sample_dir, tmp_path):
    req = page.request
    athlete = req.post(f"{server.url}/api/athletes", data={"name": "Pat Pair", "side": "left"}).json()
    session = api_call(req, "POST", f"{server.url}/api/sessions",
                       data={"athlete_id": athlete["id"], "date": "2026-12-02", "side": "left"}).json()
    thigh, shank = tmp_path / "run_thigh.csv", tmp_path / "run_shank.csv"
    for p in (thigh, shank):
        p.write_text("time,a,b,c\n0,1,2,3\n0.01,1,2,3\n")

    page.goto(f"{server.url}/#/sessions/{session['id']}")
    page.wait_for_selector("text=No recordings yet")
    page.check("input[value='pair']")
    page.set_input_files("#drop-thigh-input", str(thigh))
    assert "run_thigh.csv" in page.locator("#drop-thigh").inner_text()
    page.set_input_files("#drop-shank-input", str(shank))
    item = page.locator('.upload-item[data-file="run_thigh.csv + run_shank.csv"]')
    item.wait_for()
    assert item.locator('select[id$="-side"]').input_value() == "left"  # the session's leg
    page.click("#upload-all")
    page.wait_for_selector('.upload-item[data-file="run_thigh.csv + run_shank.csv"][data-state="failed"], '
                           '.upload-item[data-file="run_thigh.csv + run_shank.csv"].state-error', timeout=60_000)
    assert len(item.locator(".file-error").inner_text()) > 20  # the reason is next to the files
    assert "✓" not in item.inner_text()  # a failed upload never looks uploaded
    if not item.locator(".badge-failed").count():  # refused at upload
        return
    rid = int(item.locator(".item-recordings a").first.inner_text().lstrip("#"))
    rec = api_call(req, "GET", f"{server.url}/api/recordings/{rid}").json()
    assert sorted(f["name"] for f in rec["files"]) == ["run_shank.csv", "run_thigh.csv"]  # sent as thigh + shank

    deadline = time.monotonic() + 60
    while rec["status"] in ("queued", "processing") and time.monotonic() < deadline:
        time.sleep(0.3)
        rec = api_call(req, "GET", f"{server.url}/api/recordings/{rid}").json()
    assert rec["status"] == "failed", "a CSV without sensor columns must not be processed"
    row = page.locator(f'tr[data-recording-id="{rid}"]')
    page.wait_for_selector(f'tr[data-recording-id="{rid}"][data-status="failed"]', timeout=15_000)
    assert row.locator(".badge").inner_text().endswith("Failed")
    shown = row.locator(".form-error").inner_text()
    assert shown and "/" not in shown.split(":")[0], "storage paths are shortened to the file name"
    row.locator("a:has-text('Details')").click()
    page.wait_for_selector(".error-card")
    assert "run_thigh.csv" in page.locator(".error-card").inner_text()  # the files are kept
    assert page.locator("#reprocess").is_visible()
    screenshot(page, "recording-failed")
    assert not page.js_errors, page.js_errors


def test_bad_reference_file_is_refused_next_to_it(server, page, sample_dir, tmp_path):
    req = page.request
    athlete = req.post(f"{server.url}/api/athletes", data={"name": "Ria Reference"}).json()
    session = api_call(req, "POST", f"{server.url}/api/sessions",
                       data={"athlete_id": athlete["id"], "date": "2026-12-03", "side": "right"}).json()
    path = sample_dir / "walking.csv"
    resp = api_call(req, "POST", f"{server.url}/api/sessions/{session['id']}/recordings",
                    multipart={"file": {"name": "walking.csv", "mimeType": "text/csv", "buffer": path.read_bytes()},
                               "role": "trial", "motion": "walking"})
    rid = resp.json()["id"]
    page.goto(f"{server.url}/#/recordings/{rid}")
    page.wait_for_selector("#angle-plot .main-svg", timeout=60_000)  # the page updates itself when done
    bad = tmp_path / "mocap.csv"
    bad.write_text("frame,angle\n1,2\n")
    page.set_input_files("#reference-file", str(bad))
    err = page.locator(".form-error:has-text('mocap.csv')")
    err.wait_for(timeout=10_000)
    assert len(err.inner_text()) > len("⚠ mocap.csv: ") + 10
    assert not page.js_errors, page.js_errors
