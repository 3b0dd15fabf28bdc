"""The review page's bouts in Chromium: a simulated continuous treadmill session (still, AA,
walking, running, squats, with pauses) uploaded with the label "live"; its bouts are bands on the
time plot and rows of the bout table, each with its strides and its own cycle; the coach relabels,
splits, merges and trims, and the table follows; its running shows on Progress as running."""

from __future__ import annotations

import time

import pytest

from .conftest import SCREENSHOTS, api_call, screenshot

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def treadmill_csv(tmp_path_factory):
    from kneetrack.io.native_csv import write_native_csv
    from kneetrack.simulate.treadmill import simulate_treadmill_session

    trial, truth = simulate_treadmill_session(seed=2, parts=(("walking", 14.0), ("running", 14.0), ("squats", 12.0)),
                                              pauses_s=(3.0, 3.0, 3.0))
    path = tmp_path_factory.mktemp("treadmill") / "treadmill-live.csv"
    write_native_csv(trial.recording, path)
    return path, truth


def _upload(server, req, path):
    athlete = req.post(f"{server.url}/api/athletes", data={"name": "Bea Bouts", "side": "right"}).json()
    session = api_call(req, "POST", f"{server.url}/api/sessions",
                       data={"athlete_id": athlete["id"], "date": "2026-12-01", "side": "right"}).json()
    resp = api_call(req, "POST", f"{server.url}/api/sessions/{session['id']}/recordings",
                    multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()},
                               "role": "continuous", "motion": "live"})
    assert resp.status == 202, resp.text()
    rid = resp.json()["id"]
    deadline = time.monotonic() + 120
    while api_call(req, "GET", f"{server.url}/api/recordings/{rid}").json()["status"] not in ("done", "failed"):
        assert time.monotonic() < deadline
        time.sleep(0.3)
    return athlete["id"], rid


def _rows(page):
    return page.locator("#bout-table tbody tr")


def test_bouts_on_the_review_page_and_their_corrections(server, page, treadmill_csv):
    path, truth = treadmill_csv
    req = page.request
    athlete_id, rid = _upload(server, req, path)
    bouts = api_call(req, "GET", f"{server.url}/api/recordings/{rid}/bouts").json()["bouts"]
    assert [b["activity"] for b in bouts] == [b.activity for b in truth]

    page.set_viewport_size({"width": 1280, "height": 800})
    page.goto(f"{server.url}/#/recordings/{rid}")
    page.wait_for_selector("#bout-table tbody tr")
    assert _rows(page).count() == len(bouts)
    assert [_rows(page).nth(i).get_attribute("data-activity") for i in range(len(bouts))] == [b["activity"] for b in bouts]
    # one band per bout on the time plot, where the bout is
    page.wait_for_function("n => (document.getElementById('angle-plot').layout.shapes || []).length === n", arg=len(bouts))
    shapes = page.evaluate("document.getElementById('angle-plot').layout.shapes.map(s => [s.x0, s.x1])")
    assert shapes == [[b["t_start_s"], b["t_end_s"]] for b in bouts]

    run = next(b for b in bouts if b["activity"] == "running")
    _rows(page).nth(run["index"]).click()
    page.wait_for_function("t => document.getElementById('bout-detail-title')?.textContent.startsWith(t)",
                           arg=f"Bout {run['index'] + 1}: Running")
    assert page.locator("#bout-strides tbody tr").count() == run["n_cycles"]
    row = _rows(page).nth(run["index"]).inner_text()
    assert f"{run['n_cycles']} strides" in row and f"{run['cadence_steps_per_min']:.0f}" in row
    page.wait_for_selector("#bout-cycle-plot .main-svg")
    mean = page.evaluate("document.getElementById('bout-cycle-plot').data.find(d => d.name.endsWith('mean')).y")
    assert mean == pytest.approx(run["cycle"]["mean_deg"])
    screenshot(page, "recording-bouts")
    page.locator("#bouts-card").screenshot(path=str(SCREENSHOTS / "recording-bouts-table.png"))

    # relabel the walking bout as running (jogging)
    walk = next(b for b in bouts if b["activity"] == "walking")
    _rows(page).nth(walk["index"]).click()
    page.select_option("#bout-activity", "running:jogging")
    page.click("#bout-relabel")
    page.wait_for_function("k => document.querySelector(`#bout-table tr[data-bout='${k}']`)?.dataset.activity === 'running'",
                           arg=walk["index"])
    assert "Running (jogging)" in _rows(page).nth(walk["index"]).inner_text()
    assert "coach" in _rows(page).nth(walk["index"]).inner_text()
    # split it in the middle, then merge the halves again
    mid = round(0.5 * (walk["t_start_s"] + walk["t_end_s"]), 1)
    page.fill("#bout-split-at", str(mid))
    page.click("#bout-split")
    page.wait_for_function("n => document.querySelectorAll('#bout-table tbody tr').length === n", arg=len(bouts) + 1)
    page.click("#bout-merge")
    page.wait_for_function("n => document.querySelectorAll('#bout-table tbody tr').length === n", arg=len(bouts))
    # trim the first 5 s
    page.fill("#trim-start", "5")
    page.click("#bout-trim")
    page.wait_for_function("() => document.querySelector('#bout-table tbody tr td:nth-child(3)').textContent.startsWith('5')")
    after = api_call(req, "GET", f"{server.url}/api/recordings/{rid}/bouts").json()
    assert after["bouts"][0]["t_start_s"] == 5.0 and after["corrections"]["trim"]["t_start_s"] == 5.0
    bad = page.locator("#bout-split-at")
    bad.fill(str(after["bouts"][0]["t_start_s"] + 0.1))
    page.click("#bout-split")
    page.wait_for_selector("#bouts .form-error:not([hidden])")
    assert "0.5 s" in page.locator("#bouts .form-error").inner_text()
    page.click("#bout-reset")
    page.wait_for_function("k => document.querySelector(`#bout-table tr[data-bout='${k}']`)?.dataset.activity === 'walking'",
                           arg=walk["index"])

    # its running is running on Progress, though the recording is labelled "live"
    page.goto(f"{server.url}/#/athletes/{athlete_id}/progress?motion=running")
    page.wait_for_selector("#progress-table tbody tr")
    assert page.locator("#progress-motion").input_value() == "running"
    assert f"#{rid}" in page.locator("#progress-table tbody tr").first.inner_text()
    assert not page.js_errors, page.js_errors
