"""The session's tables, as the API answers them: the stride/repetition table (one row per
stride or repetition of every processed trial) and the summary table (one row per recording, or
per activity bout once results hold bouts). Headers carry their units. Written as CSV (UTF-8)
and as an .xlsx workbook, one sheet per table (pandas + openpyxl)."""

from __future__ import annotations

import io

import pandas as pd

from kneetrack.service.report.content import Content, Part

# (header, the API's field): the stride/repetition items of GET /api/recordings/{id}/strides
STRIDE_COLUMNS = (
    ("Number", "index"),  # 1, 2, ... (the API's index + 1)
    ("Start (s)", "t_start_s"),
    ("End (s)", "t_end_s"),
    ("Stride time (s)", "stride_time_s"),
    ("Cadence (steps/min)", "cadence_steps_per_min"),
    ("Peak stance flexion (deg)", "peak_stance_flexion_deg"),
    ("Peak swing flexion (deg)", "peak_swing_flexion_deg"),
    ("Peak flexion (deg)", "peak_flexion_deg"),
    ("Time of peak (s)", "t_peak_s"),
    ("Range of motion (deg)", "range_of_motion_deg"),
)
# (header, where in the recording's summary): GET /api/recordings/{id} "summary" and "reference"
SUMMARY_COLUMNS = (
    ("Duration (s)", ("summary", "duration_s")),
    ("Min flexion (deg)", ("summary", "min_deg")),
    ("Max flexion (deg)", ("summary", "max_deg")),
    ("Range (deg)", ("summary", "range_deg")),
    ("Strides", ("strides", "count")),
    ("Cadence (steps/min)", ("strides", "cadence_steps_per_min")),
    ("Stride time mean (s)", ("strides", "stride_time_s_mean")),
    ("Stride time SD (s)", ("strides", "stride_time_s_sd")),
    ("Peak stance flexion mean (deg)", ("strides", "peak_stance_flexion_deg_mean")),
    ("Peak stance flexion SD (deg)", ("strides", "peak_stance_flexion_deg_sd")),
    ("Peak swing flexion mean (deg)", ("strides", "peak_swing_flexion_deg_mean")),
    ("Peak swing flexion SD (deg)", ("strides", "peak_swing_flexion_deg_sd")),
    ("Range of motion mean (deg)", ("strides", "range_of_motion_deg_mean")),
    ("Range of motion SD (deg)", ("strides", "range_of_motion_deg_sd")),
    ("Repetitions", ("repetitions", "count")),
    ("Peak flexion mean (deg)", ("repetitions", "peak_flexion_deg_mean")),
    ("Peak flexion SD (deg)", ("repetitions", "peak_flexion_deg_sd")),
    ("Reference RMSE (deg)", ("reference", "rmse_deg")),
    ("Reference RMSE offset-aligned (deg)", ("reference", "rmse_offset_aligned_deg")),
    ("Reference r", ("reference", "pearson_r")),
)
_ID_COLUMNS = ("Recording", "Motion", "Bout", "Kind")
SHEETS = {"strides": "Strides", "summary": "Summary"}


def _ids(p: Part) -> list:
    return [p.recording["id"], p.recording["motion"], p.bout if p.bout is not None else "", p.kind]


def stride_table(content: Content) -> pd.DataFrame:
    rows = []
    for p in content.parts:
        for it in p.strides.get("items", []):
            values = [it.get(key) for _, key in STRIDE_COLUMNS]
            values[0] = int(it["index"]) + 1
            rows.append(_ids(p) + values)
    return pd.DataFrame(rows, columns=[*_ID_COLUMNS, *(h for h, _ in STRIDE_COLUMNS)])


def summary_table(content: Content) -> pd.DataFrame:
    rows = []
    for p in content.parts:
        where = {"summary": p.summary or {}, "strides": (p.summary or {}).get("strides") or {},
                 "repetitions": (p.summary or {}).get("repetitions") or {},
                 "reference": (p.recording.get("reference") or {}) if p.bout is None else {}}
        start = p.t_start_s if p.t_start_s is not None else ""
        end = p.t_end_s if p.t_end_s is not None else ""
        rows.append(_ids(p) + [p.recording["method"], start, end]
                    + [where[src].get(key) for _, (src, key) in SUMMARY_COLUMNS])
    cols = [*_ID_COLUMNS, "Method", "Bout start (s)", "Bout end (s)", *(h for h, _ in SUMMARY_COLUMNS)]
    return pd.DataFrame(rows, columns=cols)


def tables(content: Content) -> dict[str, pd.DataFrame]:
    """Both tables; a session of both legs has a ``Leg`` column after ``Kind`` (one leg's: none)."""
    out = {"strides": stride_table(content), "summary": summary_table(content)}
    if any(p.leg for p in content.parts):
        out["strides"].insert(4, "Leg", [p.leg for p in content.parts for _ in p.strides.get("items", [])])
        out["summary"].insert(4, "Leg", [p.leg for p in content.parts])
    return out


def to_csv(frame: pd.DataFrame) -> str:
    """Full precision (the API's floats as Python prints them), empty cells where the API has null."""
    return frame.to_csv(index=False, lineterminator="\n")


def to_xlsx(frames: dict[str, pd.DataFrame]) -> bytes:
    buf = io.BytesIO()
    with pd.ExcelWriter(buf, engine="openpyxl") as writer:
        for key, frame in frames.items():
            frame.to_excel(writer, sheet_name=SHEETS[key], index=False)
            sheet = writer.sheets[SHEETS[key]]
            for col in sheet.columns:  # wide enough for the header
                sheet.column_dimensions[col[0].column_letter].width = max(10, len(str(col[0].value)) + 2)
            sheet.freeze_panes = "A2"
    return buf.getvalue()
