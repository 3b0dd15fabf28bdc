"""Both knees in Chromium: a session of both legs is created in the dashboard (Leg: Both), a
simulated walk of an athlete whose left knee limps is uploaded as one bilateral CSV (two sessions),
the review page shows two knee traces (Left / Right), the overlaid left and right cycles and the
symmetry table with the limp's row flagged, the threshold control re-flags it, and the Progress
page shows the symmetry over the two sessions."""

from __future__ import annotations

import time

import pytest

from .conftest import api_call, screenshot

pytestmark = pytest.mark.browser

DATES = ("2026-11-07", "2026-11-21")


def _walk(tmp_path):
    from kneetrack.io.bilateral import write_bilateral_csv
    from kneetrack.simulate.bilateral import bilateral_athletes, simulate_bilateral_trial

    athletes = bilateral_athletes(5, limp_side="left", limp_swing_deg=15.0)
    trial = simulate_bilateral_trial("walking", 15.0, 100.0, athletes=athletes, seed=5)
    path = tmp_path / "walking_both.csv"
    write_bilateral_csv(trial.recording, path)
    return path


def test_bilateral_review_and_progress(server, page, tmp_path):
    path = _walk(tmp_path)
    req = page.request
    athlete = req.post(f"{server.url}/api/athletes", data={"name": "Two Knees", "side": "both"}).json()

    # the dashboard offers Leg: Both when creating a session
    page.goto(f"{server.url}/#/athletes/{athlete['id']}")
    page.wait_for_selector("#session-side")
    assert page.locator("#session-side").input_value() == "both"
    page.fill("#session-date", DATES[0])
    page.click("#new-session-title ~ button[type=submit]")
    page.wait_for_url("**/#/sessions/*")
    first_sid = int(page.url.rsplit("/", 1)[1])
    assert api_call(req, "GET", f"{server.url}/api/sessions/{first_sid}").json()["side"] == "both"
    second = api_call(req, "POST", f"{server.url}/api/sessions",
                      data={"athlete_id": athlete["id"], "date": DATES[1], "side": "both"}).json()

    rec_ids = []
    for sid in (first_sid, second["id"]):
        resp = api_call(req, "POST", f"{server.url}/api/sessions/{sid}/recordings",
                        multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()},
                                   "role": "trial", "motion": "walking"})
        assert resp.status == 202, resp.text()
        rec_ids.append(resp.json()["id"])
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        statuses = [api_call(req, "GET", f"{server.url}/api/recordings/{i}").json()["status"] for i in rec_ids]
        if all(s in ("done", "failed") for s in statuses):
            break
        time.sleep(0.5)
    assert statuses == ["done", "done"], statuses
    sym = req.get(f"{server.url}/api/recordings/{rec_ids[0]}/symmetry").json()
    swing = sym["symmetry"]["overall"]["metrics"]["peak_swing_flexion_deg"]
    assert swing["flagged"], swing

    page.goto(f"{server.url}/#/recordings/{rec_ids[0]}")
    page.wait_for_selector("#angle-plot .main-svg")
    traces = page.evaluate("(() => document.getElementById('angle-plot').data.map((d) => ({name: d.name, n: d.y.length, "
                           "color: d.line.color})))()")
    assert [t["name"] for t in traces] == ["Left knee", "Right knee"]
    assert traces[0]["color"] != traces[1]["color"] and min(t["n"] for t in traces) > 100
    legend = page.locator("#angle-plot g.legend").text_content()
    assert "Left knee" in legend and "Right knee" in legend

    page.wait_for_selector("#cycle-plot .main-svg")
    means = page.evaluate("(() => document.getElementById('cycle-plot').data.filter((d) => d.name.endsWith('mean'))"
                          ".map((d) => ({name: d.name, peak: Math.max(...d.y)})))()")
    assert [m["name"] for m in means] == ["Left mean", "Right mean"]
    assert means[1]["peak"] - means[0]["peak"] > 8  # the left knee flexes less in swing

    overall = page.locator('#symmetry-bouts tr[data-bout="all"]')
    assert overall.get_attribute("data-flagged") == "true" and "flagged" in overall.inner_text()
    cell = overall.locator('td[data-metric="peak_swing_flexion_deg"]')
    assert cell.get_attribute("data-flagged") == "true" and f"{swing['si_pct']:.1f} %" in cell.inner_text()
    assert page.locator("#symmetry-pairs tbody tr").count() == len(sym["symmetry"]["pairs"])
    for leg in ("left", "right"):  # each leg's bouts of activity (kneetrack.bouts)
        assert page.locator(f"#bouts-{leg} tbody tr").count() == len(sym["legs"][leg]["bouts"])
        assert page.locator(f'#bouts-{leg} tr[data-activity="walking"]').count() >= 1
    screenshot(page, "bilateral-review", full_page=True)

    # the threshold above the limp's index: nothing flagged any more, without processing again
    page.fill("#symmetry-threshold", str(round(abs(swing["si_pct"]) + 20)))
    page.click("#symmetry-threshold-save")
    page.wait_for_function("() => document.querySelector('#symmetry-bouts tr[data-bout=\"all\"] "
                           "td[data-metric=\"peak_swing_flexion_deg\"]').dataset.flagged === 'false'")
    assert api_call(req, "GET", f"{server.url}/api/recordings/{rec_ids[0]}").json()["status"] == "done"
    assert not page.js_errors, page.js_errors

    page.goto(f"{server.url}/#/athletes/{athlete['id']}/progress")
    page.wait_for_selector("#symmetry-progress-table tbody tr")
    rows = page.locator("#symmetry-progress-table tbody tr")
    assert rows.count() == 2
    assert rows.nth(0).get_attribute("data-flagged") == "false"  # the first session's threshold was raised
    assert rows.nth(1).get_attribute("data-flagged") == "true"
    plotted = page.evaluate("(() => document.getElementById('symmetry-progress-plot').data.map((d) => d.name))()")
    assert plotted[:2] == ["Left", "Right"]
    assert not page.js_errors, page.js_errors


def test_four_sensor_upload_form_and_symmetry_table_units(server, browser):
    """The pure functions: an item of four sensor files is sent as the four fields; the symmetry
    table marks the rows over the threshold."""
    from .conftest import log_in, module_runner

    context = log_in(browser.new_context(), server)
    page = context.new_page()
    errors = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(f"{server.url}/#/athletes")
    page.wait_for_selector("h1")

    js = module_runner(page)

    roles = ["left_thigh", "left_shank", "right_thigh", "right_shank"]
    fields = js("components/upload.js", """
        const files = Object.fromEntries(arg.map((r) => [r, new File(['t,x'], r + '.csv')]));
        const item = m.makeItem(files, {side: 'both', method: 'fusion'});
        const form = m.itemFormData(item);
        return {keys: [...form.keys()], names: arg.map((r) => form.get(r).name), side: form.get('side'),
                listed: m.itemFiles(item).names};""", roles)
    assert fields["keys"][:4] == roles and "thigh" not in fields["keys"] and "file" not in fields["keys"]
    assert fields["names"] == [f"{r}.csv" for r in roles] and fields["side"] == "both"
    assert fields["listed"] == " + ".join(f"{r}.csv" for r in roles)

    def metrics(si_swing):
        out = {k: {"left": 10.0, "right": 10.0, "si_pct": 0.0, "flagged": False}
               for k in ("peak_stance_flexion_deg", "range_of_motion_deg", "stride_time_s")}
        out["peak_swing_flexion_deg"] = {"left": 45.0, "right": 45.0 * (1 + si_swing / 100), "si_pct": si_swing,
                                         "flagged": abs(si_swing) > 10}
        return out
    sym = {"overall": {"n_pairs": 2, "metrics": metrics(25.0)},
           "bouts": [{"index": 0, "n_pairs": 2, "t_start_s": 1, "t_end_s": 3, "metrics": metrics(25.0)}],
           "pairs": [{"left_index": 0, "right_index": 0, "t_start_s": 1, "metrics": metrics(25.0)},
                     {"left_index": 1, "right_index": 1, "t_start_s": 2, "metrics": metrics(3.0)}],
           "strides": {"paired": 2, "unpaired_left": 0, "unpaired_right": 0}}
    got = js("components/symmetry.js", """
        const el = m.symmetryTables(arg);
        return {rows: [...el.querySelectorAll('#symmetry-pairs tbody tr')].map((r) => r.dataset.flagged),
                overall: el.querySelector('tr[data-bout="all"]').dataset.flagged,
                text: el.querySelector('tr[data-pair="0"] td[data-metric="peak_swing_flexion_deg"]').textContent,
                si: [m.siText(-3.25), m.siText(null)]};""", sym)
    assert got["rows"] == ["true", "false"] and got["overall"] == "true"
    assert got["text"].startswith("+25.0 %") and got["si"] == ["-3.3 %", "–"]
    cell = js("views/session.js", "return m.keyMetrics({id: 1, summary: arg});",
              {"side": "both", "left": {"strides": {"count": 8, "peak_swing_flexion_deg_mean": 44.54}},
               "right": {"strides": {"count": 8, "peak_swing_flexion_deg_mean": 60.36}}})
    assert cell == "swing peak left 44.5° · right 60.4°"
    context.close()
    assert not errors, errors


def test_four_sensor_files_uploaded_in_the_dashboard(server, page, tmp_path):
    """A session of both legs: the upload panel's 'Four sensor files' mode sends the four files of a
    walk; the recording is processed and its review shows both knees."""
    import numpy as np
    import pandas as pd

    from kneetrack.simulate.bilateral import simulate_bilateral_trial

    trial = simulate_bilateral_trial("walking", 12.0, 100.0, seed=8)
    paths = {}
    for leg in ("left", "right"):
        for seg in ("thigh", "shank"):
            r = trial.recording.leg(leg)
            paths[f"{leg}_{seg}"] = tmp_path / f"walk_{leg}_{seg}.csv"
            pd.DataFrame(np.column_stack([r.t_s, r.acc(seg), r.gyr(seg)]),
                         columns=["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"]).to_csv(paths[f"{leg}_{seg}"], index=False)
    req = page.request
    athlete = req.post(f"{server.url}/api/athletes", data={"name": "Four Sensors", "side": "both"}).json()
    session = api_call(req, "POST", f"{server.url}/api/sessions",
                       data={"athlete_id": athlete["id"], "date": "2026-11-28", "side": "both"}).json()
    page.goto(f"{server.url}/#/sessions/{session['id']}")
    page.wait_for_selector("text=Both legs")
    assert page.locator("text=Thigh + shank pair").count() == 0  # one leg's pair is not offered
    page.click("text=Four sensor files (both legs)")
    for role, path in paths.items():
        page.set_input_files(f"#drop-{role}-input", [str(path)])
    names = " + ".join(p.name for p in paths.values())
    item = page.locator(f'.upload-item[data-file="{names}"]')
    item.wait_for()
    assert item.locator('select[id$="-side"]').input_value() == "both"
    item.locator('input[id$="-motion"]').fill("walking")
    page.click("#upload-all")
    page.wait_for_selector(f'.upload-item[data-file="{names}"][data-state="done"]', timeout=120_000)
    rec_id = int(item.locator('a[href*="/recordings/"]').first.inner_text().lstrip("#"))
    deadline = time.monotonic() + 120
    while (status := api_call(req, "GET", f"{server.url}/api/recordings/{rec_id}").json()["status"]) not in ("done", "failed"):
        assert time.monotonic() < deadline
        time.sleep(0.5)
    rec = api_call(req, "GET", f"{server.url}/api/recordings/{rec_id}").json()
    assert status == "done", rec
    assert sorted(f["name"] for f in rec["files"]) == sorted(p.name for p in paths.values())
    page.goto(f"{server.url}/#/recordings/{rec_id}")
    page.wait_for_selector("#angle-plot .main-svg")
    names = page.evaluate("(() => document.getElementById('angle-plot').data.map((d) => d.name))()")
    assert names == ["Left knee", "Right knee"]
    assert not page.js_errors, page.js_errors


def test_squat_symmetry_row_in_the_review(server, page, tmp_path):
    """A bilateral squat recording whose right knee squats 15 deg shallower: the review's squat
    table shows left, right and the flagged depth index."""
    from kneetrack.io.bilateral import write_bilateral_csv
    from kneetrack.simulate.bilateral import bilateral_athletes, simulate_bilateral_trial

    athletes = bilateral_athletes(4, limp_side="right", limp_depth_deg=15.0)
    path = tmp_path / "squats_both.csv"
    write_bilateral_csv(simulate_bilateral_trial("squats", 15.0, 100.0, athletes=athletes, seed=4).recording, path)
    req = page.request
    athlete = req.post(f"{server.url}/api/athletes", data={"name": "Squat Knees", "side": "both"}).json()
    sid = api_call(req, "POST", f"{server.url}/api/sessions",
                   data={"athlete_id": athlete["id"], "date": DATES[0], "side": "both"}).json()["id"]
    resp = api_call(req, "POST", f"{server.url}/api/sessions/{sid}/recordings",
                    multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()},
                               "role": "trial", "motion": "squats"})
    assert resp.status == 202, resp.text()
    rid = resp.json()["id"]
    deadline = time.monotonic() + 120
    while (status := api_call(req, "GET", f"{server.url}/api/recordings/{rid}").json()["status"]) not in ("done", "failed"):
        assert time.monotonic() < deadline
        time.sleep(0.5)
    assert status == "done"
    depth = req.get(f"{server.url}/api/recordings/{rid}/symmetry").json()[
        "repetition_symmetry"]["activities"]["squats"]["metrics"]["peak_flexion_deg"]
    assert depth["flagged"], depth

    page.goto(f"{server.url}/#/recordings/{rid}")
    overall = page.locator('#symmetry-reps-squats tr[data-bout="all"]')
    overall.wait_for(state="visible")
    assert overall.get_attribute("data-flagged") == "true" and "All squats" in overall.inner_text()
    cell = overall.locator('td[data-metric="peak_flexion_deg"]')
    assert cell.get_attribute("data-flagged") == "true" and f"{depth['si_pct']:.1f} %" in cell.inner_text()
    assert page.locator("#symmetry-none").count() == 0
    assert not page.js_errors, page.js_errors
