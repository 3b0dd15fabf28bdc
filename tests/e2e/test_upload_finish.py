"""Uploads a coach can finish alone (issue 25), in Chromium: a file of several sensors offers them
in two pickers and the retry with the choice succeeds, the choice preselected on the next upload;
an upload that fails processing looks failed and one that works says done only when it is; a file
cut mid-line is kept with a warning; filled-in samples are said and shaded on the plot; a method
that needs the calibration is offered only once the session has it."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from .conftest import SCREENSHOTS, api_call, module_runner

pytestmark = pytest.mark.browser

DATA = Path(__file__).resolve().parents[1] / "data"


def _session(req, server, name: str, side: str = "right") -> dict:
    athlete = api_call(req, "POST", f"{server.url}/api/athletes", data={"name": name, "side": side}).json()
    return api_call(req, "POST", f"{server.url}/api/sessions",
                    data={"athlete_id": athlete["id"], "date": "2026-12-22", "side": side}).json()


def _three_sensors(sample_dir: Path, path: Path) -> Path:
    """walking.csv as a generic CSV of three sensors S1 (a made-up pelvis), S2 (the thigh), S3 (the shank):
    labels that say nothing, so only the coach (or the remembered choice) can tell them apart."""
    from kneetrack.io.native_csv import read_native_csv

    rec = read_native_csv(sample_dir / "walking.csv")
    cols = {"Time": rec.t_s}
    for label, acc, gyr in (("S1", rec.thigh_acc_m_s2 * 0.5 + 4.0, rec.thigh_gyr_rad_s * 0.1),
                            ("S2", rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s),
                            ("S3", rec.shank_acc_m_s2, rec.shank_gyr_rad_s)):
        for q, arr in (("Acc", acc), ("Gyr", gyr)):
            for j, a in enumerate("XYZ"):
                cols[f"{label}_{q}{a}"] = arr[:, j]
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols), comments="",
               fmt="%.9g")
    return path


def _drop(page, path: Path):
    page.set_input_files("#drop-single-input", str(path))
    item = page.locator(f'.upload-item[data-file="{path.name}"]').last
    item.wait_for()
    page.click("#upload-all")
    return item


def test_several_sensors_are_offered_and_the_choice_is_remembered(server, page, sample_dir, tmp_path):
    session = _session(page.request, server, "Sam Sensors")
    path = _three_sensors(sample_dir, tmp_path / "three_sensors.csv")
    page.goto(f"{server.url}/#/sessions/{session['id']}")
    page.wait_for_selector("text=No recordings yet")
    item = _drop(page, path)
    page.wait_for_selector('.upload-item[data-state="failed"] select[id$="-thigh-sensor"]', timeout=60_000)
    assert "✓" not in item.inner_text()
    error = item.locator(".file-error").inner_text()
    assert "3 sensors (S1, S2, S3)" in error and "columns" not in error and "--" not in error
    thigh, shank = item.locator('select[id$="-thigh-sensor"]'), item.locator('select[id$="-shank-sensor"]')
    assert thigh.locator("option").all_inner_texts() == ["S1", "S2", "S3"]
    shank.select_option("S2")
    thigh.select_option("S2")
    assert item.locator('button[id$="-retry"]').is_disabled()  # one sensor cannot be both
    assert item.locator("text=Choose two different sensors.").is_visible()
    shank.select_option("S3")
    item.scroll_into_view_if_needed()
    item.screenshot(path=str(SCREENSHOTS / "upload-sensor-choice.png"))
    item.locator('button[id$="-retry"]').click()
    page.wait_for_selector('.upload-item[data-state="done"]', timeout=90_000)
    done = page.locator('.upload-item[data-state="done"]')
    assert done.locator(".badge-done").inner_text() == "✓ Done"
    rid = int(done.locator(".item-recordings a").first.inner_text().lstrip("#"))
    rec = api_call(page.request, "GET", f"{server.url}/api/recordings/{rid}").json()
    assert rec["status"] == "done" and rec["summary"]["range_deg"] > 20  # the knee of S2 + S3, moving
    stored = page.evaluate("() => Object.entries(localStorage).filter(([k]) => k.startsWith('kneetrack.sensor-choice:'))")
    assert stored == [["kneetrack.sensor-choice:generic CSV:S1|S2|S3", '{"thigh":"S2","shank":"S3"}']]

    # the next upload of that device's file: the remembered choice is preselected (not the first two labels)
    page.click("#clear-finished")
    again = _drop(page, path)
    page.wait_for_selector('.upload-item[data-state="failed"] select[id$="-thigh-sensor"]', timeout=60_000)
    assert again.locator('select[id$="-thigh-sensor"]').input_value() == "S2"
    assert again.locator('select[id$="-shank-sensor"]').input_value() == "S3"
    # the recording's own page asks the same, with the same choice preselected, and its retry reads it
    again.locator(".item-recordings a").first.click()
    page.wait_for_selector(".error-card select[id$='-thigh-sensor']")
    assert page.locator(".error-card select[id$='-thigh-sensor']").input_value() == "S2"
    page.locator(".error-card button[id$='-retry']").click()
    page.wait_for_selector("#angle-plot .main-svg", timeout=90_000)
    assert not page.js_errors, page.js_errors


def test_failed_upload_looks_failed_and_done_waits_for_processing(server, page, sample_dir, tmp_path):
    session = _session(page.request, server, "Fay Failed")
    bad = tmp_path / "broken.csv"
    bad.write_text("time,a,b,c\n0,1,2,3\n0.01,1,2,3\n")
    page.goto(f"{server.url}/#/sessions/{session['id']}")
    page.wait_for_selector("text=No recordings yet")
    item = _drop(page, bad)
    page.wait_for_selector('.upload-item[data-state="failed"]', timeout=60_000)
    text = item.inner_text()
    assert item.locator(".badge-failed").inner_text() == "✕ Processing failed"
    assert "✓" not in text and "Uploaded" not in text
    assert len(item.locator(".file-error").inner_text()) > 20  # the reason, in words
    item.scroll_into_view_if_needed()
    item.screenshot(path=str(SCREENSHOTS / "upload-failed.png"))

    good = _drop(page, sample_dir / "walking.csv")
    page.wait_for_selector('.upload-item[data-file="walking.csv"][data-state="processing"], '
                           '.upload-item[data-file="walking.csv"][data-state="done"]', timeout=30_000)
    page.wait_for_selector('.upload-item[data-file="walking.csv"][data-state="done"]', timeout=90_000)
    rid = int(good.locator(".item-recordings a").first.inner_text().lstrip("#"))
    assert api_call(page.request, "GET", f"{server.url}/api/recordings/{rid}").json()["status"] == "done"
    assert not page.js_errors, page.js_errors


def test_cut_file_is_kept_with_a_warning(server, page, sample_dir, tmp_path):
    session = _session(page.request, server, "Cody Cut")
    lines = (sample_dir / "walking.csv").read_text().rstrip("\n").split("\n")
    t_cut = float(lines[-1].split(",")[0])
    cut = tmp_path / "walking_cut.csv"
    cut.write_text("\n".join(lines[:-1]) + "\n" + ",".join(lines[-1].split(",")[:4]))
    page.goto(f"{server.url}/#/sessions/{session['id']}")
    page.wait_for_selector("text=No recordings yet")
    item = _drop(page, cut)
    page.wait_for_selector('.upload-item[data-state="done"]', timeout=90_000)
    item.locator(".item-recordings a").first.click()
    card = page.locator(".warn-card")
    card.wait_for(timeout=30_000)
    assert f"The file ends mid-line at {t_cut:.2f} s (the logger may have stopped)" in card.inner_text()
    assert not page.js_errors, page.js_errors


def test_filled_in_samples_are_said_and_shaded(server, page):
    session = _session(page.request, server, "Dot Lost", side="left")
    page.goto(f"{server.url}/#/sessions/{session['id']}")
    page.wait_for_selector("text=No recordings yet")
    page.check("input[value='pair']")
    page.set_input_files("#drop-thigh-input", str(DATA / "xsens_dot_csv" / "LFemur_20210820_202113_831.csv"))
    page.set_input_files("#drop-shank-input", str(DATA / "xsens_dot_csv" / "LTibia_20210820_202113_811.csv"))
    page.locator(".upload-item").first.wait_for()
    page.click("#upload-all")
    page.wait_for_selector('.upload-item[data-state="done"]', timeout=90_000)
    page.locator('.upload-item[data-state="done"] .item-recordings a').first.click()
    page.wait_for_selector("#angle-plot .main-svg", timeout=60_000)
    assert "157 of 352 samples (45 %) were not measured" in page.locator(".warn-card").inner_text()
    assert "dark strip along the top: 157 samples filled in" in page.locator("#filled-note").inner_text()
    count = "() => (document.getElementById('angle-plot').layout.shapes || []).filter((s) => String(s.name).startsWith('filled-')).length"
    page.wait_for_function(f"({count})() > 0")
    page.wait_for_selector("#bouts table, #bouts .muted, #bouts p", timeout=60_000)  # the bout bands keep them
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and page.evaluate(count) == 0:
        page.wait_for_timeout(200)
    assert page.evaluate(count) >= 1
    card = page.locator("section:has(#angle-title)")
    card.scroll_into_view_if_needed()
    card.screenshot(path=str(SCREENSHOTS / "recording-filled-in.png"))
    assert not page.js_errors, page.js_errors


def test_method_needing_calibration_is_offered_only_with_one(server, page, sample_dir):
    req = page.request
    session = _session(req, server, "Cal Later")
    page.goto(f"{server.url}/#/sessions/{session['id']}")
    page.wait_for_selector("text=No recordings yet")
    page.set_input_files("#drop-single-input", str(sample_dir / "walking.csv"))
    method = page.locator('.upload-item select[id$="-method"]')
    method.wait_for()
    values = method.locator("option").evaluate_all("els => els.map((e) => e.value)")
    methods = api_call(req, "GET", f"{server.url}/api/methods").json()
    assert values == [m["name"] for m in methods if not m["needs_calibration"]]  # no paper, no "both"
    note = page.locator("#upload-method-note")
    assert note.is_visible() and "needs the still-standing and AA recordings of this session: upload them first" in note.inner_text()

    for role in ("still", "aa"):
        path = sample_dir / f"{role}.csv"
        api_call(req, "POST", f"{server.url}/api/sessions/{session['id']}/recordings",
                 multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()},
                            "role": role, "motion": role})
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        s = api_call(req, "GET", f"{server.url}/api/sessions/{session['id']}").json()
        if s["calibration"] and s["calibration"]["status"] == "accepted":
            break
        time.sleep(0.5)
    assert s["calibration"], "the still + AA pair calibrates the session"
    page.reload()
    page.set_input_files("#drop-single-input", str(sample_dir / "walking.csv"))
    method = page.locator('.upload-item select[id$="-method"]')
    method.wait_for()
    values = method.locator("option").evaluate_all("els => els.map((e) => e.value)")
    assert values == [m["name"] for m in methods] + (["both"] if len(methods) > 1 else [])
    assert page.locator("#upload-method-note").is_hidden()
    assert not page.js_errors, page.js_errors


def test_reference_of_the_other_leg_is_asked_about(server, page, sample_dir, tmp_path):
    req = page.request
    session = _session(req, server, "Rita Other Leg")
    path = sample_dir / "walking.csv"
    rid = api_call(req, "POST", f"{server.url}/api/sessions/{session['id']}/recordings",
                   multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()},
                              "role": "trial", "motion": "walking"}).json()["id"]
    page.goto(f"{server.url}/#/recordings/{rid}")
    page.wait_for_selector("#angle-plot .main-svg", timeout=90_000)
    page.set_input_files("#reference-file", str(sample_dir / "walking_truth.csv"))
    page.wait_for_selector(".reference-head", timeout=30_000)
    first = api_call(req, "GET", f"{server.url}/api/recordings/{rid}").json()
    stride_s = first["summary"]["strides"]["stride_time_s_mean"]
    truth = np.genfromtxt(sample_dir / "walking_truth.csv", delimiter=",", names=True)
    other = tmp_path / "other_knee.csv"  # the same curve half a stride later: how the other knee walks
    np.savetxt(other, np.column_stack([truth["t"], np.interp(truth["t"] - stride_s / 2, truth["t"], truth["knee_flexion_deg"])]),
               delimiter=",", header="t,knee_flexion_deg", comments="", fmt="%.6f")

    page.set_input_files("#reference-file", str(other))
    question = page.locator(".reference-question")
    question.wait_for(timeout=30_000)
    text = question.inner_text()
    assert "other_knee.csv looks like the left knee's angle" in text and "half a stride later" in text
    assert "previous reference is kept" in text
    assert api_call(req, "GET", f"{server.url}/api/recordings/{rid}").json()["reference"] == first["reference"]
    page.click("#reference-keep")
    question.wait_for(state="detached")

    page.set_input_files("#reference-file", str(other))
    page.click("#reference-use-anyway")
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        now = api_call(req, "GET", f"{server.url}/api/recordings/{rid}").json()["reference"]
        if now != first["reference"]:
            break
        page.wait_for_timeout(200)
    assert now != first["reference"], "confirmed, the reference is used"
    page.wait_for_selector(".reference-head")
    assert not page.js_errors, page.js_errors


def test_upload_pure_functions(server, page):
    page.goto(f"{server.url}/#/athletes")
    page.wait_for_selector("h1")

    js = module_runner(page)

    served = js("api.js", "return m.request('GET', '/api/methods');")
    free = [x["name"] for x in served if not x["needs_calibration"]]
    assert list(js("components/upload.js", "return m.uploadMethodOptions(arg, false);", served)) == free
    assert list(js("components/upload.js", "return m.uploadMethodOptions(arg, true);", served)) == \
        [x["name"] for x in served] + ["both"]
    note = js("components/upload.js", "return [m.methodsNote(arg, false), m.methodsNote(arg, true)];", served)
    needing = [x["label"] for x in served if x["needs_calibration"]]
    assert note == [" ".join(f"{label} needs the still-standing and AA recordings of this session: upload them first."
                             for label in needing), ""]
    assert js("components/upload.js", "return arg.map(m.sessionCalibrated);",
              [None, {"calibration": None}, {"calibration": {"status": "accepted"}}]) == [False, False, True]
    sides = js("components/upload_status.js", "return arg.map(m.labelSide);",
               ["LFemur", "femur_r_imu", "Right Ankle", "Lumbar", "S1", "tibia_l_imu", "Lower"])
    assert sides == ["left", "right", "right", None, None, "left", None]
    choices = js("components/upload_status.js", """
        const store = new Map(); const storage = { getItem: (k) => store.get(k) ?? null, setItem: (k, v) => store.set(k, v) };
        const guess = [m.initialChoice('apdm', ['Static', 'Upper', 'Middle', 'Lower'], 'right', storage),
                       m.initialChoice('opensense_sto', ['pelvis_imu', 'tibia_r_imu', 'femur_r_imu', 'tibia_l_imu', 'femur_l_imu'], 'left', storage)];
        m.rememberChoice('apdm', ['Static', 'Upper', 'Middle', 'Lower'], {thigh: 'Middle', shank: 'Lower'}, storage);
        return [...guess, m.initialChoice('apdm', ['Lower', 'Middle', 'Upper', 'Static'], 'right', storage),
                m.initialChoice('apdm', ['Upper', 'Lower'], 'right', storage), [...store.keys()]];""")
    assert choices[0] == {"thigh": "Upper", "shank": "Lower"}
    assert choices[1] == {"thigh": "femur_l_imu", "shank": "tibia_l_imu"}
    assert choices[2] == {"thigh": "Middle", "shank": "Lower"}  # remembered, whatever the order of the labels
    assert choices[3] == {"thigh": "Upper", "shank": "Lower"}  # another set of sensors: guessed
    assert choices[4] == ["kneetrack.sensor-choice:apdm:Lower|Middle|Static|Upper"]
    states = js("components/upload_status.js", "return arg.map(m.itemState);",
                [[{"status": "done"}, {"status": "processing"}], [{"status": "done"}, {"status": "failed"}],
                 [{"status": "done"}], [{"status": "queued"}]])
    assert states == ["processing", "failed", "done", "processing"]
    shapes = js("components/filled.js", "return [m.filledShapes(arg), m.filledShapes(null), m.filledNote(arg)];",
                {"interpolated_intervals_s": [[0.5, 1.25], [3, 3.5]], "interpolated_samples": {"n_filled": 12}})
    assert [(s["name"], s["x0"], s["x1"], s["y0"]) for s in shapes[0]] == [
        ("filled-0", 0.5, 1.25, 0), ("filled-0-strip", 0.5, 1.25, 0.97), ("filled-1", 3, 3.5, 0), ("filled-1-strip", 3, 3.5, 0.97)]
    assert shapes[1] == [] and shapes[2] == (" Grey, with a dark strip along the top: 12 samples filled in where a "
                                             "sensor lost packets.")
    assert not page.js_errors, page.js_errors


def test_reference_dropped_with_its_recording_is_not_used_when_it_looks_like_the_other_knee(server, page, sample_dir,
                                                                                           tmp_path):
    from kneetrack.other_leg import stride_time_s

    session = _session(page.request, server, "Otto Dropped")
    truth = np.genfromtxt(sample_dir / "walking_truth.csv", delimiter=",", names=True)
    stride_s = stride_time_s(truth["t"], truth["knee_flexion_deg"])
    folder = tmp_path / "drop"
    folder.mkdir()
    walk = folder / "walking.csv"
    walk.write_bytes((sample_dir / "walking.csv").read_bytes())
    np.savetxt(folder / "walking_truth.csv",
               np.column_stack([truth["t"], np.interp(truth["t"] - stride_s / 2, truth["t"], truth["knee_flexion_deg"])]),
               delimiter=",", header="t,knee_flexion_deg", comments="", fmt="%.6f")
    page.goto(f"{server.url}/#/sessions/{session['id']}")
    page.wait_for_selector("text=No recordings yet")
    page.set_input_files("#drop-single-input", [str(walk), str(folder / "walking_truth.csv")])
    item = page.locator('.upload-item[data-file="walking.csv"]')
    assert "walking_truth.csv" in item.locator(".chip").inner_text()
    page.click("#upload-all")
    page.wait_for_selector("text=Reference: not used, it looks like the other knee's", timeout=120_000)
    rid = int(item.locator(".item-recordings a").first.inner_text().lstrip("#"))
    assert api_call(page.request, "GET", f"{server.url}/api/recordings/{rid}").json()["reference"] is None
    assert not page.js_errors, page.js_errors
