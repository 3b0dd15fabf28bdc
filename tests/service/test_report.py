"""The session report read as a reader reads it: the sample session's report fetched from the API
(202 while the job makes it, then the PDF), its pages rendered to PNG (pdftoppm) and its text
extracted (pdftotext); every number printed equals the API's answer at the printed precision, the
figures are where the pages say. The command line writes the same report."""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from kneetrack.service.demo import create_demo_app
from kneetrack.service.report.pdf import PRECISION

SAMPLES = Path(__file__).resolve().parents[2] / "sample_sessions"
pytestmark = pytest.mark.skipif(shutil.which("pdftoppm") is None or shutil.which("pdftotext") is None,
                                reason="needs Debian's poppler-utils (pdftoppm, pdftotext)")


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    if not (SAMPLES / "athlete-01" / "still.csv").exists():
        pytest.skip("sample_sessions/athlete-01 has not been generated (scripts/make_sample_sessions.py)")
    from kneetrack.service.settings import Settings

    data_dir = tmp_path_factory.mktemp("report") / "data"
    settings = Settings(data_dir=data_dir, frontend_dir=data_dir / "none")
    with TestClient(create_demo_app(settings, samples_dir=SAMPLES)) as c:
        c.get(c.app.state.login_link)
        c.data_dir = data_dir
        c.session_id = c.get("/api/sessions").json()[0]["id"]
        yield c


def fetch_report(c: TestClient, session_id: int, timeout_s: float = 120.0):
    """GET report.pdf until it is no longer 202; (first answer's status, last answer)."""
    first = None
    deadline = time.monotonic() + timeout_s
    while True:
        r = c.get(f"/api/sessions/{session_id}/report.pdf")
        first = first or r
        if r.status_code != 202:
            return first, r
        assert r.json()["status"] == "queued" and r.headers["retry-after"] == "1", r.json()
        assert time.monotonic() < deadline, "the report was not made in time"
        time.sleep(0.2)


def pdf_text(path: Path) -> list[str]:
    """The text of each page (pdftotext -layout: table rows stay on one line)."""
    out = subprocess.run(["pdftotext", "-layout", str(path), "-"], check=True, capture_output=True, text=True).stdout
    return out.split("\f")[:-1] if out.endswith("\f") else out.split("\f")


def page_pngs(path: Path, out_dir: Path, dpi: int = 60) -> list[Path]:
    subprocess.run(["pdftoppm", "-r", str(dpi), "-png", str(path), str(out_dir / "page")], check=True)
    return sorted(out_dir.glob("page-*.png"))


def f(value, unit: str) -> str:
    return f"{float(value):.{PRECISION[unit]}f}"


def numbers(line: str) -> list[str]:
    return re.findall(r"-?\d+\.\d+|-?\d+", line)


@pytest.fixture(scope="module")
def report(demo, tmp_path_factory):
    first, r = fetch_report(demo, demo.session_id)
    assert r.status_code == 200, r.text
    path = tmp_path_factory.mktemp("pdf") / "report.pdf"
    path.write_bytes(r.content)
    return first, r, path


def test_report_is_a_background_job_then_the_pdf(report, demo):
    first, r, path = report
    assert first.status_code == 202  # queued first: made by the job runner, not in the request
    assert r.headers["content-type"] == "application/pdf" and r.content.startswith(b"%PDF-")
    again = demo.get(f"/api/sessions/{demo.session_id}/report.pdf")  # kept: no second job
    assert again.status_code == 200 and again.content == r.content


def test_report_numbers_equal_the_api(report, demo):
    """A part per activity bout with strides or repetitions (GET /api/recordings/{id}/bouts), each
    number at the printed precision; the reference agreement is the whole recording's."""
    _, _, path = report
    pages = pdf_text(path)
    session = demo.get(f"/api/sessions/{demo.session_id}").json()
    athlete = demo.get(f"/api/athletes/{session['athlete_id']}").json()
    trials = [x for x in session["recordings"] if x["role"] == "trial"]
    parts = [(rec, b) for rec in trials for b in demo.get(f"/api/recordings/{rec['id']}/bouts").json()["bouts"]
             if b["n_cycles"]]
    assert len(parts) >= len(trials)  # every sample trial has at least one bout of its motion
    assert len(pages) == 1 + len(parts)  # the front page, then a page per bout (its table fits)
    front = pages[0]
    assert athlete["name"] in front and session["date"] in front and "Right knee" in front
    assert " ".join(session["notes"].split()[:4]) in " ".join(front.split())
    q = session["calibration"]["quality"]
    assert f"{f(q['still']['thigh_gyr_rms_deg_s'], 's')} °/s" in front
    assert f"swing range {f(q['aa']['range_deg'], 'deg')}°" in front
    for (rec, b), page in zip(parts, pages[1:]):
        label = (b["pace"] or b["activity"]) + f" (bout {b['index'] + 1})"
        row = next((line for line in front.splitlines() if line.strip().startswith(label)), None)
        assert row is not None, (label, front)
        s = b["summary"]
        if b["cycle_kind"] == "stride":
            assert numbers(row.split(label, 1)[1]) == [
                str(s["count"]), f(s["cadence_steps_per_min"], "cadence"), f(s["peak_stance_flexion_deg_mean"], "deg"),
                f(s["peak_swing_flexion_deg_mean"], "deg"), f(s["range_of_motion_deg_mean"], "deg"),
                f(b["range_of_motion_deg"], "deg")], row
            expected = [[str(it["index"] + 1), f(it["t_start_s"], "s"), f(it["stride_time_s"], "s"),
                         f(it["cadence_steps_per_min"], "cadence"), f(it["peak_stance_flexion_deg"], "deg"),
                         f(it["peak_swing_flexion_deg"], "deg"), f(it["range_of_motion_deg"], "deg")]
                        for it in b["items"]]
        else:
            assert numbers(row.split(label, 1)[1]) == [str(s["count"]), f(s["peak_flexion_deg_mean"], "deg"),
                                                       f(b["range_of_motion_deg"], "deg")], row
            expected = [[str(it["index"] + 1), f(it["t_start_s"], "s"), f(it["t_end_s"], "s"),
                         f(it["peak_flexion_deg"], "deg"), f(it["range_of_motion_deg"], "deg")]
                        for it in b["items"]]
        assert len(expected) > 0
        table = [numbers(line) for line in page.splitlines()
                 if re.fullmatch(r"\s*\d+(\s+-?\d+\.\d+)+\s*", line)]
        assert table == expected, label
        assert f"to {f(b['peak_flexion_deg'], 'deg')}°" in page
        assert rec["summary"]["calibration_source"] == "still+aa"
        assert "Calibrated with the session's standing + knee-swing recordings." in " ".join(page.split())
        ref = rec["reference"]
        assert (f"over the whole recording #{rec['id']}: RMSE {f(ref['rmse_deg'], 'rmse')}°, "
                f"{f(ref['rmse_offset_aligned_deg'], 'rmse')}°" in " ".join(page.split())), label
        assert f"r = {f(ref['pearson_r'], 'r')}" in page


def test_report_pages_have_their_figures(report, tmp_path):
    """Each recording's page: the trace under the heading, the cycle and progress charts beside each
    other below it (the figures' blue line), the table under them (black on white)."""
    from PIL import Image

    _, _, path = report
    pngs = page_pngs(path, tmp_path)
    assert len(pngs) >= 2

    def blue(img, top: float, bottom: float, left: float = 0.0, right: float = 1.0) -> int:
        w, h = img.size
        a = np.asarray(img.convert("RGB").crop((int(left * w), int(top * h), int(right * w), int(bottom * h))),
                       dtype=int)
        return int(((a[..., 2] - a[..., 0] > 60) & (a[..., 2] > 120)).sum())  # the line colour, #1f5fa8

    front = Image.open(pngs[0])
    assert blue(front, 0.0, 1.0) == 0  # text and tables only
    for png in pngs[1:]:
        img = Image.open(png)
        assert blue(img, 0.08, 0.28) > 200, png.name      # the knee-angle trace
        assert blue(img, 0.30, 0.48, 0.0, 0.5) > 200, png.name  # the cycle, mean ± SD
        assert blue(img, 0.30, 0.48, 0.5, 1.0) > 20, png.name  # the progress chart (one session: one point)
        assert blue(img, 0.60, 0.95) == 0, png.name         # the stride table


def test_the_command_line_writes_the_same_report(report, demo, tmp_path):
    from kneetrack.cli import main

    _, r, path = report
    out = tmp_path / "cli.pdf"
    assert main(["report", str(demo.session_id), "-o", str(out), "--data-dir", str(demo.data_dir)]) == 0
    assert pdf_text(out) == pdf_text(path)
    assert main(["report", "999", "-o", str(tmp_path / "x.pdf"), "--data-dir", str(demo.data_dir)]) == 1


def test_a_change_makes_a_new_report(report, demo):
    """A reprocessed recording: the kept report is stale, a new job makes the next one."""
    _, r, _ = report
    rec = next(x for x in demo.get(f"/api/sessions/{demo.session_id}").json()["recordings"] if x["motion"] == "jumps")
    assert demo.post(f"/api/recordings/{rec['id']}/reprocess", json={}).status_code == 202
    demo.app.state.jobs.wait_idle(60)
    first, again = fetch_report(demo, demo.session_id)
    assert first.status_code == 202 and again.status_code == 200


def test_another_club_cannot_read_the_report(demo):
    from .conftest import signed_in

    other = signed_in(TestClient(demo.app), "coach-elsewhere", "coach", "Another club")
    assert other.get(f"/api/sessions/{demo.session_id}/report.pdf").status_code == 404
    assert other.get(f"/api/sessions/{demo.session_id}/strides.csv").status_code == 404
