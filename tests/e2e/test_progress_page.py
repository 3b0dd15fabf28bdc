"""Athlete progress in Chromium: one athlete, three weekly sessions with a
running trial each (simulated, a different day each week); the progress page
plots peak swing flexion per session with mean ± SD, as the API reports it."""

from __future__ import annotations

import time

import pytest

from .conftest import api_call, screenshot

pytestmark = pytest.mark.browser

DATES = ("2026-11-07", "2026-11-14", "2026-11-21")


def running_files(tmp_path, sample_dir):
    """One running-like trial per session: simulated (different seed each week) or the sample walking file."""
    try:
        from kneetrack.simulate import random_athlete, simulate_trial
    except ImportError:
        return [sample_dir / "walking.csv"] * len(DATES), "walking"
    from kneetrack.io.native_csv import write_native_csv

    paths = []
    for week in range(len(DATES)):
        trial = simulate_trial("running", 10.0, sampling_rate_hz=200.0, athlete=random_athlete(11), seed=100 + week)
        path = tmp_path / f"running_week{week + 1}.csv"
        write_native_csv(trial.recording, path)
        paths.append(path)
    return paths, "running"


def test_progress_across_sessions(server, page, sample_dir, tmp_path):
    files, motion = running_files(tmp_path, sample_dir)
    req = page.request
    athlete = req.post(f"{server.url}/api/athletes", data={"name": "Sam Progress", "side": "right"}).json()
    rec_ids = []
    for day, path in zip(DATES, files):
        session = api_call(req, "POST", f"{server.url}/api/sessions",
                           data={"athlete_id": athlete["id"], "date": day, "side": "right"}).json()
        resp = api_call(req, "POST", f"{server.url}/api/sessions/{session['id']}/recordings",
                        multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()},
                                   "role": "trial", "motion": motion})
        assert resp.status == 202, resp.text()
        rec_ids.append(resp.json()["id"])
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        statuses = [api_call(req, "GET", f"{server.url}/api/recordings/{i}").json()["status"] for i in rec_ids]
        if all(s in ("done", "failed") for s in statuses):
            break
        time.sleep(0.5)
    assert statuses == ["done"] * len(DATES), statuses

    page.goto(f"{server.url}/#/athletes/{athlete['id']}/progress")
    page.wait_for_selector("#progress-motion")
    assert page.locator("#progress-motion").input_value() == motion
    prog = req.get(f"{server.url}/api/athletes/{athlete['id']}/progress",
                   params={"motion": motion, "metric": "peak_swing_flexion_deg"}).json()
    if not prog["points"]:
        page.wait_for_selector(".empty")
        pytest.skip("no strides were detected in the simulated trials, so there is no per-stride metric to plot")
    page.wait_for_selector("#progress-plot .main-svg")
    rows = page.locator("#progress-table tbody tr")
    assert rows.count() == len(prog["points"])
    plotted = page.evaluate("(() => { const d = document.getElementById('progress-plot').data[0]; return {x: d.x, y: d.y, sd: d.error_y.array}; })()")
    by_date = sorted(prog["points"], key=lambda p: p["date"])
    assert plotted["x"] == [p["date"] for p in by_date]
    assert plotted["y"] == pytest.approx([p["mean"] for p in by_date])
    assert plotted["sd"] == pytest.approx([p["sd"] or 0 for p in by_date])
    for i, p in enumerate(by_date):
        assert f"{p['mean']:.2f}" in rows.nth(i).inner_text()
    # another metric re-queries the server
    page.select_option("#progress-metric", "range_of_motion_deg")
    page.wait_for_function("() => document.getElementById('progress-plot').layout.yaxis.title.text.startsWith('Range')")
    page.select_option("#progress-metric", "peak_swing_flexion_deg")
    page.wait_for_function("() => document.getElementById('progress-plot').layout.yaxis.title.text.startsWith('Peak swing')")
    screenshot(page, "progress")

    # week 1 against week 3 on one plot, labelled by date
    page.goto(f"{server.url}/#/compare?a={rec_ids[0]}&b={rec_ids[-1]}")
    page.wait_for_selector("#compare-plot .main-svg")
    names = page.evaluate("document.getElementById('compare-plot').data.map(d => d.name)")
    assert "Nov 7, 2026" in names[0] and "Nov 21, 2026" in names[1]
    starts = page.evaluate("document.getElementById('compare-plot').data.slice(0, 2).map(d => d.x[0])")
    assert starts == [0, 0]  # "start both at 0 s" is on by default
    angle_a = api_call(req, "GET", f"{server.url}/api/recordings/{rec_ids[0]}/knee-angle?max_points=6000").json()
    page.uncheck("#align-start")
    page.wait_for_function("t0 => document.getElementById('compare-plot').data[0].x[0] === t0", arg=angle_a["t"][0])
    assert page.evaluate("document.getElementById('compare-plot').data[0].x.length") == len(angle_a["t"])
    assert not page.js_errors, page.js_errors
