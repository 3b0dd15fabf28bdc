"""The session's tables and zip opened as a coach's spreadsheet would open them (pandas, openpyxl),
compared with the API's answers."""

from __future__ import annotations

import hashlib
import io
import json
import zipfile

import numpy as np
import pandas as pd
import pytest
from openpyxl import load_workbook

from .test_report import demo  # noqa: F401  (the sample session, loaded once)


@pytest.fixture(scope="module")
def api(demo):  # noqa: F811
    session = demo.get(f"/api/sessions/{demo.session_id}").json()
    trials = [r for r in session["recordings"] if r["role"] == "trial"]
    # the tables have a row per activity bout with strides or repetitions, as the bouts route answers
    parts = [(r, b) for r in trials for b in demo.get(f"/api/recordings/{r['id']}/bouts").json()["bouts"]
             if b["n_cycles"]]
    return session, trials, parts


def _close(a, b) -> bool:
    if a is None or (isinstance(a, float) and np.isnan(a)):
        return b is None or (isinstance(b, float) and np.isnan(b))
    return b is not None and float(a) == pytest.approx(float(b), rel=1e-12, abs=1e-12)


_KIND = {"stride": "gait", "repetition": "repetitions"}


def check_strides(frame: pd.DataFrame, trials, parts) -> None:
    assert {"Start (s)", "Cadence (steps/min)", "Peak stance flexion (deg)", "Peak swing flexion (deg)",
            "Range of motion (deg)", "Peak flexion (deg)"} <= set(frame.columns)
    expected = [(r, b, it) for r, b in parts for it in b["items"]]
    assert len(frame) == len(expected) > 0
    for (_, row), (rec, b, it) in zip(frame.iterrows(), expected):
        assert row["Recording"] == rec["id"] and row["Motion"] == rec["motion"] and row["Bout"] == b["index"] + 1
        assert row["Number"] == it["index"] + 1 and row["Kind"] == _KIND[b["cycle_kind"]]
        for header, key in (("Start (s)", "t_start_s"), ("End (s)", "t_end_s"),
                            ("Cadence (steps/min)", "cadence_steps_per_min"),
                            ("Peak stance flexion (deg)", "peak_stance_flexion_deg"),
                            ("Peak swing flexion (deg)", "peak_swing_flexion_deg"),
                            ("Peak flexion (deg)", "peak_flexion_deg"), ("Range of motion (deg)", "range_of_motion_deg")):
            assert _close(row[header], it.get(key)), (header, row[header], it.get(key))


def check_summary(frame: pd.DataFrame, parts) -> None:
    assert list(frame["Recording"]) == [r["id"] for r, _ in parts]
    assert list(frame["Bout"]) == [b["index"] + 1 for _, b in parts]
    for (_, row), (_rec, b) in zip(frame.iterrows(), parts):
        st = b["summary"] if b["cycle_kind"] == "stride" else {}
        rep = b["summary"] if b["cycle_kind"] == "repetition" else {}
        assert _close(row["Range (deg)"], b["range_of_motion_deg"]) and _close(row["Duration (s)"], b["duration_s"])
        assert _close(row["Cadence (steps/min)"], st.get("cadence_steps_per_min"))
        assert _close(row["Peak swing flexion mean (deg)"], st.get("peak_swing_flexion_deg_mean"))
        assert _close(row["Peak flexion mean (deg)"], rep.get("peak_flexion_deg_mean"))
        assert _close(row["Strides"], st.get("count")) and _close(row["Repetitions"], rep.get("count"))
        assert _close(row["Reference RMSE (deg)"], None)  # the reference scores the whole recording, not a bout


def test_csv_tables_equal_the_api(demo, api):  # noqa: F811
    _, trials, parts = api
    r = demo.get(f"/api/sessions/{demo.session_id}/strides.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert "attachment" in r.headers["content-disposition"]
    check_strides(pd.read_csv(io.StringIO(r.text)), trials, parts)
    check_summary(pd.read_csv(io.StringIO(demo.get(f"/api/sessions/{demo.session_id}/summary.csv").text)), parts)


def test_xlsx_workbook_one_sheet_per_table(demo, api):  # noqa: F811
    _, trials, parts = api
    r = demo.get(f"/api/sessions/{demo.session_id}/tables.xlsx")
    assert r.status_code == 200 and "spreadsheetml" in r.headers["content-type"]
    book = load_workbook(io.BytesIO(r.content))
    assert book.sheetnames == ["Strides", "Summary"]
    assert book["Strides"]["E1"].value is not None and "(" in book["Strides"]["F1"].value  # units in headers
    sheets = pd.read_excel(io.BytesIO(r.content), sheet_name=None, engine="openpyxl")
    check_strides(sheets["Strides"], trials, parts)
    check_summary(sheets["Summary"], parts)


def test_session_zip(demo, api, tmp_path):  # noqa: F811
    session, trials, parts = api
    r = demo.get(f"/api/sessions/{demo.session_id}/export.zip")
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    z = zipfile.ZipFile(io.BytesIO(r.content))
    meta = json.loads(z.read("metadata.json"))
    assert meta["format"] == "kneetrack session export 1" and meta["session"]["id"] == session["id"]
    assert meta["athlete"]["name"] == session["athlete_name"]
    recs = {m["id"]: m for m in meta["session"]["recordings"]}
    assert set(recs) == {x["id"] for x in session["recordings"]}
    for rec in session["recordings"]:  # raw files as uploaded, byte for byte
        for inp in recs[rec["id"]]["inputs"]:
            assert hashlib.sha256(z.read(inp["zip_path"])).hexdigest() == inp["sha256"]
        angle = pd.read_csv(io.BytesIO(z.read(recs[rec["id"]]["knee_angle_csv"])))
        assert list(angle.columns) == ["t", "knee_flexion_deg"]
        assert recs[rec["id"]]["summary"] == rec["summary"]
    check_strides(pd.read_csv(io.BytesIO(z.read(meta["tables"]["strides"]))), trials, parts)
    check_summary(pd.read_csv(io.BytesIO(z.read(meta["tables"]["summary"]))), parts)
    assert z.read(meta["report_pdf"]).startswith(b"%PDF-")
    assert load_workbook(io.BytesIO(z.read(meta["tables_xlsx"]))).sheetnames == ["Strides", "Summary"]
