"""A coach's first session, in headless Chromium against a real server:
create an athlete and a session, upload still + AA + walking (and its mocap
reference), watch processing finish, review the plot and metrics, export CSV,
compare the two methods, look at progress. Screenshots go to docs/screenshots/."""

from __future__ import annotations

import csv
import io

import pytest

from .conftest import api_call, screenshot

pytestmark = pytest.mark.browser

PROCESS_TIMEOUT_MS = 90_000


def fmt1(x: float) -> str:
    """The dashboard's one-decimal format, computed here independently."""
    return f"{x:.1f}"


def api_get(page, url: str) -> dict:
    resp = api_call(page.request, "GET", url)
    assert resp.ok, f"GET {url} -> {resp.status}"
    return resp.json()


def row(page, recording_id: int):
    return page.locator(f'tr[data-recording-id="{recording_id}"]')


def wait_rows_done(page, n_rows: int) -> list[int]:
    """Wait until the session table has n_rows rows, none queued/processing; return their ids."""
    page.wait_for_function(
        """n => { const rows = [...document.querySelectorAll('tr[data-recording-id]')];
                  return rows.length >= n && rows.every(r => r.dataset.status === 'done' || r.dataset.status === 'failed'); }""",
        arg=n_rows, timeout=PROCESS_TIMEOUT_MS)
    return [int(x) for x in page.eval_on_selector_all("tr[data-recording-id]", "rs => rs.map(r => r.dataset.recordingId)")]


def test_coach_uploads_reviews_and_compares(server, page, sample_dir, tmp_path):
    page.goto(f"{server.url}/")
    page.wait_for_selector("h1:has-text('Athletes')")
    assert page.locator("#server-status").inner_text().startswith("● Server online") or "online" in page.locator("#server-status").inner_text()

    # --- create an athlete (keyboard-friendly form; an empty name is refused in place)
    page.click("button:has-text('Add athlete')")
    assert "enter the athlete" in page.locator("#athlete-error").inner_text()
    page.fill("#athlete-name", "Alex Runner")
    page.select_option("#athlete-side", "right")
    page.fill("#athlete-notes", "Half-marathon build-up")
    page.press("#athlete-name", "Enter")
    page.wait_for_url("**#/athletes/*")
    athlete_id = int(page.url.rsplit("/", 1)[1])
    page.wait_for_selector("h1:has-text('Alex Runner')")

    # --- create a session
    page.fill("#session-date", "2026-11-28")
    page.click("button:has-text('Create session')")
    page.wait_for_url("**#/sessions/*")
    session_id = int(page.url.rsplit("/", 1)[1])
    page.wait_for_selector("text=No recordings yet")

    # --- an empty file is refused by the server; the message appears next to that file
    empty = tmp_path / "empty_walk.csv"
    empty.write_bytes(b"")
    page.set_input_files("#drop-single-input", [str(empty)])
    page.click("#upload-all")
    err = page.locator('.upload-item[data-file="empty_walk.csv"] .file-error')
    err.wait_for()
    assert "empty" in err.inner_text().lower()
    page.click('button[aria-label="Remove empty_walk.csv"]')

    # --- still + AA first: the role is guessed from the file name
    page.set_input_files("#drop-single-input", [str(sample_dir / "still.csv"), str(sample_dir / "aa.csv")])
    assert page.locator('.upload-item[data-file="still.csv"] select[id$="-role"]').input_value() == "still"
    assert page.locator('.upload-item[data-file="aa.csv"] select[id$="-role"]').input_value() == "aa"
    page.click("#upload-all")
    page.wait_for_selector('.upload-item[data-file="aa.csv"] .badge-done')
    ids = wait_rows_done(page, 2)
    page.wait_for_selector("#cal-title ~ .badge-done, .card-head:has(#cal-title) .badge-done", timeout=PROCESS_TIMEOUT_MS)
    session = api_get(page, f"{server.url}/api/sessions/{session_id}")
    assert session["calibration"] and session["calibration"]["status"] == "accepted"

    # --- walking with both methods, and its mocap reference dropped alongside (drag and drop)
    files = [sample_dir / "walking.csv"] + ([sample_dir / "walking_truth.csv"] if (sample_dir / "walking_truth.csv").exists() else [])
    handle = page.evaluate_handle(
        """async (files) => { const dt = new DataTransfer();
             for (const [name, text] of files) dt.items.add(new File([text], name, {type: 'text/csv'}));
             return dt; }""",
        [[f.name, f.read_text()] for f in files])
    page.dispatch_event("#drop-single", "drop", {"dataTransfer": handle})
    walk_item = page.locator('.upload-item[data-file="walking.csv"]')
    walk_item.wait_for()
    assert walk_item.locator('input[id$="-motion"]').input_value() == "walking"
    if len(files) == 2:
        assert "walking_truth.csv" in walk_item.locator(".chip").inner_text()
    walk_item.locator('select[id$="-method"]').select_option("both")
    page.click("#upload-all")
    walk_item.locator(".badge-done").wait_for()
    ids = wait_rows_done(page, 4)
    walking_ids = [i for i in ids if i not in ids[:2]]
    recs = {i: api_get(page, f"{server.url}/api/recordings/{i}") for i in walking_ids}
    assert sorted(r["method"] for r in recs.values()) == ["fusion", "paper"]
    for i, r in recs.items():
        assert r["status"] == "done", f"recording {i} ({r['method']}) failed: {r['error']}"
        assert row(page, i).locator(".badge").inner_text().endswith("Done")
    if len(files) == 2:
        page.wait_for_function("ids => ids.every(i => { const r = document.querySelector(`tr[data-recording-id='${i}']`); return r && r.textContent.includes('Reference: attached'); })",
                               arg=walking_ids, timeout=PROCESS_TIMEOUT_MS)
    screenshot(page, "session")

    # --- review the fusion recording
    fusion_id = next(i for i, r in recs.items() if r["method"] == "fusion")
    paper_id = next(i for i, r in recs.items() if r["method"] == "paper")
    row(page, fusion_id).locator("a:has-text('Review')").click()
    page.wait_for_url(f"**#/recordings/{fusion_id}")
    page.wait_for_selector("#angle-plot .main-svg", timeout=20_000)
    rec = api_get(page, f"{server.url}/api/recordings/{fusion_id}")
    summary = rec["summary"]
    assert page.locator('[data-metric="range"] .metric-value').inner_text().startswith(fmt1(summary["max_deg"] - summary["min_deg"]))
    range_detail = page.locator('[data-metric="range"] .metric-detail').inner_text()
    assert fmt1(summary["min_deg"]) in range_detail and fmt1(summary["max_deg"]) in range_detail
    assert "Fusion" in page.locator("#method-used").inner_text()
    # the session's still + AA axes, refined with this trial's motion: how far, in the calibration card
    assert rec["calibration_quality"]["flexion_axes_refined"]["turned_deg"]["thigh"] < 25.0
    cal_card = page.locator("section:has(#cal-q-title)").inner_text()
    assert "Thigh axis refined by the trial's motion" in cal_card and "Shank axis refined" in cal_card
    if summary.get("strides") and summary["strides"].get("count"):
        st = summary["strides"]
        assert fmt1(st["peak_swing_flexion_deg_mean"]) in page.locator('[data-metric="peak_swing"] .metric-value').inner_text()
        assert fmt1(st["peak_stance_flexion_deg_mean"]) in page.locator('[data-metric="peak_stance"] .metric-value').inner_text()
        page.wait_for_selector("#cycle-plot .main-svg")
        # mean + SD band + strides drawn: at least mean and band traces
        assert page.evaluate("document.getElementById('cycle-plot').data.length") >= 3
    # the angle trace holds what the API returns
    n_points = page.evaluate("document.getElementById('angle-plot').data[0].x.length")
    assert n_points == len(api_get(page, f"{server.url}/api/recordings/{fusion_id}/knee-angle?max_points=8000")["t"])
    if rec.get("reference"):
        stats = page.locator("#reference-stats").inner_text()
        assert f"{rec['reference']['rmse_deg']:.2f}" in stats and f"{rec['reference']['pearson_r']:.3f}" in stats
        names = page.evaluate("document.getElementById('angle-plot').data.map(d => d.name)")
        assert any("Reference" in n for n in names) and any("Error" in n for n in names)
    screenshot(page, "recording")

    # --- export CSV: full resolution t,knee_flexion_deg
    with page.expect_download() as dl:
        page.click("#export-csv")
    rows = list(csv.reader(io.StringIO(open(dl.value.path()).read())))
    assert rows[0] == ["t", "knee_flexion_deg"]
    assert len(rows) - 1 == summary["n_samples"]

    # --- compare the two methods on one plot
    page.click("#compare-methods")
    page.wait_for_url("**#/compare?*")
    page.wait_for_selector("#compare-plot .main-svg", timeout=20_000)
    names = page.evaluate("document.getElementById('compare-plot').data.map(d => d.name)")
    assert any("Fusion" in n for n in names) and any("Paper" in n for n in names)
    table = page.locator("#compare-table").inner_text()
    paper = api_get(page, f"{server.url}/api/recordings/{paper_id}")["summary"]
    assert fmt1(summary["max_deg"]) in table and fmt1(paper["max_deg"]) in table
    screenshot(page, "compare")

    # --- athlete page and progress across sessions
    page.goto(f"{server.url}/#/athletes/{athlete_id}")
    page.wait_for_selector("table[aria-label='Sessions']")
    screenshot(page, "athlete")
    page.click("a:has-text('Progress across sessions')")
    page.wait_for_url(f"**#/athletes/{athlete_id}/progress")
    page.wait_for_selector("#progress-table, .empty")
    prog = api_get(page, f"{server.url}/api/athletes/{athlete_id}/progress?motion=walking&metric=peak_swing_flexion_deg")
    assert page.locator("#progress-table tbody tr").count() == len(prog["points"])

    # --- the athletes list with search
    page.goto(f"{server.url}/#/athletes")
    page.fill("#athlete-search", "alex")
    page.wait_for_selector("table[aria-label='Athletes'] >> text=Alex Runner")
    page.fill("#athlete-search", "nobody-by-this-name")
    page.wait_for_selector("text=No athletes match")
    page.fill("#athlete-search", "")
    page.wait_for_selector("table[aria-label='Athletes'] >> text=Alex Runner")
    screenshot(page, "athletes")

    assert not page.js_errors, page.js_errors
