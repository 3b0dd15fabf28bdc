"""The session's hand-outs in Chromium: the Report button gives the PDF once the server has made
it, the Excel button a workbook, and the review page printed (print stylesheet, A4) keeps what a
reader needs (title, metrics, every stride) and drops the controls."""

from __future__ import annotations

import io
import shutil
import subprocess
import time

import pytest

from .conftest import api_call

pytestmark = pytest.mark.browser


def _upload(req, server, session_id: int, path, role: str, motion: str = ""):
    resp = api_call(req, "POST", f"{server.url}/api/sessions/{session_id}/recordings",
                    multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()},
                               "role": role, "motion": motion})
    assert resp.status == 202, resp.text()
    rid = resp.json()["id"]
    deadline = time.monotonic() + 90
    while (body := api_call(req, "GET", f"{server.url}/api/recordings/{rid}").json())["status"] not in ("done", "failed"):
        assert time.monotonic() < deadline, body
        time.sleep(0.3)
    assert body["status"] == "done", body
    return body


@pytest.fixture
def walking_session(server, page, sample_dir):
    req = page.request
    athlete = req.post(f"{server.url}/api/athletes", data={"name": "Robin Print", "side": "right"}).json()
    session = api_call(req, "POST", f"{server.url}/api/sessions",
                       data={"athlete_id": athlete["id"], "date": "2026-10-02", "side": "right",
                             "notes": "Treadmill 5 km/h, new shoes"}).json()
    for role in ("still", "aa"):
        _upload(req, server, session["id"], sample_dir / f"{role}.csv", role)
    rec = _upload(req, server, session["id"], sample_dir / "walking.csv", "trial", "walking")
    return session, rec


def _text(pdf: bytes, tmp_path) -> str:
    path = tmp_path / "out.pdf"
    path.write_bytes(pdf)
    return subprocess.run(["pdftotext", "-layout", str(path), "-"], check=True, capture_output=True, text=True).stdout


@pytest.mark.skipif(shutil.which("pdftotext") is None, reason="needs Debian's poppler-utils")
def test_report_and_excel_buttons(server, page, walking_session, tmp_path):
    from openpyxl import load_workbook

    session, rec = walking_session
    page.goto(f"{server.url}/#/sessions/{session['id']}")
    page.wait_for_selector("#session-report")
    with page.expect_download(timeout=120_000) as dl:
        page.click("#session-report")
    pdf = open(dl.value.path(), "rb").read()
    assert pdf.startswith(b"%PDF-") and dl.value.suggested_filename.endswith(".pdf")
    text = _text(pdf, tmp_path)
    assert "Robin Print" in text and "Treadmill 5 km/h, new shoes" in text and "Right knee" in text
    with page.expect_download() as dl:
        page.click("#export-xlsx")
    book = load_workbook(io.BytesIO(open(dl.value.path(), "rb").read()))
    assert book.sheetnames == ["Strides", "Summary"]
    assert book["Summary"].max_row == 2  # one processed trial
    assert not page.js_errors, page.js_errors


@pytest.mark.skipif(shutil.which("pdftotext") is None, reason="needs Debian's poppler-utils")
def test_review_page_prints_on_a4(server, page, walking_session, tmp_path):
    session, rec = walking_session
    strides = page.request.get(f"{server.url}/api/recordings/{rec['id']}/strides").json()
    page.goto(f"{server.url}/#/recordings/{rec['id']}")
    page.wait_for_selector("#angle-title")
    page.wait_for_function("() => document.querySelectorAll('.js-plotly-plot').length >= 2")
    widths = page.evaluate("() => [...document.querySelectorAll('.js-plotly-plot .main-svg')].map((s) => s.clientWidth)")
    page.emulate_media(media="print")
    page.wait_for_function("w => [...document.querySelectorAll('.js-plotly-plot .main-svg')].every("
                           "(s) => s.clientWidth < w)", arg=min(widths))  # laid out again for the page (print.js)
    assert page.evaluate("() => Math.max(...[...document.querySelectorAll('.js-plotly-plot .main-svg')].map("
                         "(s) => s.clientWidth))") <= 680  # a card's width on A4 at 96 px/inch: none cut off
    pdf = page.pdf(format="A4", print_background=True, prefer_css_page_size=True)
    path = tmp_path / "review.pdf"
    path.write_bytes(pdf)
    info = subprocess.run(["pdfinfo", str(path)], check=True, capture_output=True, text=True).stdout
    assert "pts (A4)" in info, info
    n_pages = int(next(line.split()[-1] for line in info.splitlines() if line.startswith("Pages:")))
    assert n_pages <= 4, info
    text = _text(pdf, tmp_path)
    assert "Knee angle over time" in text and "Calibration quality" in text
    assert "Export CSV" not in text and "Reprocess" not in text  # the controls are not printed
    assert "Athletes & sessions" not in text  # nor the top bar
    rows = [line for line in text.splitlines() if line.strip()[:3].strip().isdigit()]
    assert len(rows) >= len(strides["items"]) > 0  # the per-stride table, opened for print
    subprocess.run(["pdftoppm", "-r", "50", "-png", str(path), str(tmp_path / "review")], check=True)
    page.emulate_media(media="screen")
    assert not page.js_errors, page.js_errors
