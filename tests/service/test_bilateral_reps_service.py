"""Squats and jumps of both legs through the service: a simulated athlete whose right knee squats
15 deg shallower (and bends 15 deg less on landing), calibrated from one still + each leg's AA; the
/symmetry answer carries the repetitions' symmetry per bout and per pair, flagged at the session's
threshold, and the report's symmetry section has the squats' table."""

from __future__ import annotations

import shutil
import subprocess
import time

import pytest

from kneetrack.io.bilateral import write_bilateral_csv
from kneetrack.simulate.bilateral import simulate_bilateral_session

from .conftest import upload, wait_for
from .test_bilateral_service import _both_session, _calibrate

RATE_HZ = 100.0
DEPTH_DEG = 15.0


@pytest.fixture(scope="module")
def squat_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bilateral_reps")
    s = simulate_bilateral_session(4, RATE_HZ, limp_side="right", limp_depth_deg=DEPTH_DEG,
                                   motions=("still", "aa", "squats", "jumps"),
                                   durations={"still": 6.0, "aa": 12.0, "squats": 20.0, "jumps": 20.0})
    files = {}
    for m, trial in s.items():
        files[m] = d / f"{m}.csv"
        write_bilateral_csv(trial.recording, files[m])
    return files, s


def test_a_knee_15_deg_shallower_in_squats_is_flagged(client, squat_files, tmp_path):
    files, sim = squat_files
    sid = _both_session(client)
    _calibrate(client, sid, files)
    rid = upload(client, sid, files["squats"], "trial", "squats").json()["id"]
    assert wait_for(client, rid)["status"] == "done"
    sym = client.get(f"/api/recordings/{rid}/symmetry").json()
    reps = sym["repetition_symmetry"]
    assert reps["definition"] == "robinson_1987" and reps["repetitions"]["paired"] >= 4
    squats = reps["activities"]["squats"]
    depth = squats["metrics"]["peak_flexion_deg"]
    true_diff = sim["squats"].knee_flexion_deg["right"].max() - sim["squats"].knee_flexion_deg["left"].max()
    assert true_diff == pytest.approx(-DEPTH_DEG, abs=0.01)
    assert depth["difference"] == pytest.approx(true_diff, abs=3.0)
    assert depth["flagged"] and depth["si_pct"] < -10.0 and "peak_flexion_deg" in squats["flagged"]
    assert not squats["metrics"]["duration_s"]["flagged"]  # both knees squat together
    assert reps["bouts"] and reps["bouts"][0]["activity"] == "squats"
    assert all(p["metrics"]["peak_flexion_deg"]["flagged"] for p in reps["pairs"])
    for leg in ("left", "right"):  # the legs' bout lists stay without their repetitions
        assert any(b["activity"] == "squats" for b in sym["legs"][leg]["bouts"])
        assert all("items" not in b for b in sym["legs"][leg]["bouts"])
    # the coach's threshold re-flags on read
    client.patch(f"/api/sessions/{sid}", json={"symmetry_threshold_pct": abs(depth["si_pct"]) + 5})
    again = client.get(f"/api/recordings/{rid}/symmetry").json()["repetition_symmetry"]["activities"]["squats"]
    assert again["metrics"]["peak_flexion_deg"]["si_pct"] == pytest.approx(depth["si_pct"])
    assert not again["metrics"]["peak_flexion_deg"]["flagged"]
    client.patch(f"/api/sessions/{sid}", json={"symmetry_threshold_pct": 10})

    jid = upload(client, sid, files["jumps"], "trial", "jumps").json()["id"]
    assert wait_for(client, jid)["status"] == "done"
    jumps = client.get(f"/api/recordings/{jid}/symmetry").json()["repetition_symmetry"]["activities"]["jumps"]
    assert jumps["metrics"]["peak_landing_flexion_deg"]["flagged"]
    assert jumps["metrics"]["peak_landing_flexion_deg"]["difference"] == pytest.approx(-DEPTH_DEG, abs=4.0)

    deadline = time.monotonic() + 120
    while (r := client.get(f"/api/sessions/{sid}/report.pdf")).status_code == 202:
        assert time.monotonic() < deadline
        time.sleep(0.2)
    assert r.status_code == 200 and r.content.startswith(b"%PDF-"), r.text
    if shutil.which("pdftotext") is None:
        pytest.skip("needs Debian's poppler-utils (pdftotext) to read the report")
    (tmp_path / "r.pdf").write_bytes(r.content)
    text = subprocess.run(["pdftotext", "-layout", str(tmp_path / "r.pdf"), "-"], check=True, capture_output=True,
                          text=True).stdout
    assert "squats, " in text and "repetition pairs" in text
    line = next(ln for ln in text.splitlines() if ln.strip().startswith("Peak flexion (depth)"))
    assert f"{depth['left']:.1f}" in line and f"{depth['si_pct']:+.1f} %" in line and "FLAGGED" in line
    assert any(ln.strip().startswith("Peak landing flexion") and "FLAGGED" in ln for ln in text.splitlines())
