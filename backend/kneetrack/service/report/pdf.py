"""The report's pages (fpdf2: text, tables and the SVG figures kept as vector; DejaVu Sans, which
matplotlib ships, so every character prints). The words are the coach's and the athlete's; the
numbers are content.py's (the API's), printed with the precisions of :data:`PRECISION`."""

from __future__ import annotations

import io
import logging
from pathlib import Path

import matplotlib
from fpdf import FPDF
from fpdf.fonts import FontFace

from kneetrack.service.report import bilateral, figures
from kneetrack.service.report.content import Content, Part

logging.getLogger("fpdf.svg").setLevel(logging.ERROR)  # it names each SVG tag it skips (metadata)
_FONTS = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
PRECISION = {"deg": 1, "s": 2, "cadence": 1, "r": 3, "rmse": 2}
SIDE_WORDS = {"left": "Left knee", "right": "Right knee", "both": "Both knees"}
KIND_WORDS = {"gait": "strides", "repetitions": "repetitions", "none": "no strides or repetitions found"}
CALIBRATION_WORDS = {"still+aa": "Calibrated with the session's standing + knee-swing recordings.",
                     "motion": "Calibrated from the movement itself (no standing + knee-swing recordings used)."}
_HEAD = FontFace(emphasis="BOLD", fill_color=(232, 238, 246))

# the stride table's columns: header, the item's field, precision
GAIT_COLUMNS = (("Stride", "index", None), ("Start (s)", "t_start_s", "s"), ("Stride time (s)", "stride_time_s", "s"),
                ("Cadence (steps/min)", "cadence_steps_per_min", "cadence"),
                ("Peak flexion in stance (°)", "peak_stance_flexion_deg", "deg"),
                ("Peak flexion in swing (°)", "peak_swing_flexion_deg", "deg"),
                ("Range of motion (°)", "range_of_motion_deg", "deg"))
REPETITION_COLUMNS = (("Repetition", "index", None), ("Start (s)", "t_start_s", "s"), ("End (s)", "t_end_s", "s"),
                      ("Peak flexion (°)", "peak_flexion_deg", "deg"),
                      ("Range of motion (°)", "range_of_motion_deg", "deg"))


def fmt(value, unit: str | None) -> str:
    if value is None:
        return "–"
    if unit is None:
        return str(value)
    return f"{float(value):.{PRECISION[unit]}f}"


class _Pdf(FPDF):
    def __init__(self, footer_text: str):
        super().__init__(format="A4", unit="mm")
        self.footer_text = footer_text
        self.add_font("dejavu", fname=str(_FONTS / "DejaVuSans.ttf"))
        self.add_font("dejavu", style="B", fname=str(_FONTS / "DejaVuSans-Bold.ttf"))
        self.set_margins(15, 15, 15)
        self.set_auto_page_break(True, margin=15)
        self.set_font("dejavu", size=9)

    def footer(self) -> None:
        self.set_y(-11)
        self.set_font("dejavu", size=7)
        self.set_text_color(110)
        self.cell(0, 5, f"{self.footer_text} · page {self.page_no()}/{{nb}}", align="C")
        self.set_text_color(0)

    def heading(self, text: str, size: float = 13) -> None:
        self.set_font("dejavu", "B", size)
        self.multi_cell(0, size * 0.5, text, new_x="LMARGIN", new_y="NEXT")
        self.set_font("dejavu", size=9)
        self.ln(1)

    def para(self, text: str, size: float = 9) -> None:
        self.set_font("dejavu", size=size)
        self.multi_cell(0, size * 0.48, text, new_x="LMARGIN", new_y="NEXT")

    def svg(self, data: bytes, w: float, x: float | None = None, y: float | None = None):
        return self.image(io.BytesIO(data), x=x, y=y, w=w)

    def table_of(self, header: list[str], rows: list[list[str]], widths: tuple | None = None,
                 numbers: bool = True) -> None:
        """Text in the first column (all columns: ``numbers=False``) left-aligned, numbers right-aligned."""
        self.set_font("dejavu", size=7.5)
        align = ("LEFT",) + ("RIGHT" if numbers else "LEFT",) * (len(header) - 1)
        with self.table(col_widths=widths, text_align=align, headings_style=_HEAD, line_height=4.2,
                        first_row_as_headings=True) as table:
            for row in [header, *rows]:
                r = table.row()
                for cell in row:
                    r.cell(cell)
        self.set_font("dejavu", size=9)
        self.ln(2)


def render(content: Content, generated_on: str) -> bytes:
    """The report as PDF bytes."""
    s, a = content.session, content.athlete
    pdf = _Pdf(f"kneetrack · {a['name']} · {s['date']} · made {generated_on}")
    pdf.add_page()
    _front_page(pdf, content)
    bilateral.section(pdf, content.symmetry, fmt)
    for part in content.parts:
        _part(pdf, content, part)
    return bytes(pdf.output())


def _front_page(pdf: _Pdf, c: Content) -> None:
    s, a = c.session, c.athlete
    pdf.heading("Knee report", 18)
    pdf.para(f"Athlete: {a['name']}", 11)
    pdf.para(f"Date: {s['date']}", 11)
    pdf.para(f"Leg: {SIDE_WORDS.get(s['side'], s['side'])}", 11)
    pdf.ln(2)
    pdf.heading("Coach's notes", 11)
    pdf.para(s["notes"] or "No notes for this session.")
    if a.get("notes"):
        pdf.para(f"About the athlete: {a['notes']}")
    pdf.ln(2)
    _calibration(pdf, c)
    pdf.heading("What was measured", 11)
    if not c.parts:
        pdf.para("No movement of this session has been processed yet.")
    else:
        pdf.table_of(["Activity", "Count", "Cadence (steps/min)", "Peak flexion in stance (°)",
                      "Peak flexion in swing (°)", "Peak flexion (°)", "Range of motion per stride (°)",
                      "Knee angle range (°)"],
                     [_overview_row(p) for p in c.parts], widths=(26, 12, 16, 18, 18, 16, 20, 18))
        pdf.para("Means over the strides or repetitions of each activity; the knee angle range is from the "
                 "least to the most flexed moment of the whole recording.", 8)
    for r in c.other_recordings:
        pdf.para(f"{r['motion'] or 'Recording ' + str(r['id'])}: not in this report "
                 f"({'it could not be processed' if r['status'] == 'failed' else 'still being processed'}).")


def _calibration(pdf: _Pdf, c: Content) -> None:
    pdf.heading("Calibration", 11)
    cal = c.session.get("calibration")
    if not cal:
        pdf.para("The session has no standing + knee-swing calibration: the angles were calibrated from the "
                 "movement itself.")
        pdf.ln(2)
        return
    quality = cal.get("quality") or {}
    legs = [("Left leg: ", quality["left"] or {}), ("Right leg: ", quality["right"] or {})] if set(quality) == {
        "left", "right"} else [("", quality)]  # a session of both legs: each leg's calibration
    for leg_words, q in legs:
        _calibration_of(pdf, q, leg_words)


def _calibration_of(pdf: _Pdf, q: dict, leg_words: str) -> None:
    still, aa = q.get("still") or {}, q.get("aa") or {}
    verdict = {"ok": "good"}.get(str(q.get("status")), str(q.get("status") or "not rated"))
    pdf.para(f"{leg_words}Standing still and knee-swing recordings, quality: {verdict}.")
    rows = []
    if still:
        rows.append(["Standing still", f"{fmt(still.get('duration_s'), 's')} s",
                     f"thigh {fmt(still.get('thigh_gyr_rms_deg_s'), 's')} °/s, "
                     f"shank {fmt(still.get('shank_gyr_rms_deg_s'), 's')} °/s of residual movement"])
    if aa:
        rows.append(["Knee swing", f"{fmt(aa.get('duration_s'), 's')} s",
                     f"swing range {fmt(aa.get('range_deg'), 'deg')}°, axis consistency "
                     f"{fmt(aa.get('axis_consistency'), 'r')}"])
    if rows:
        pdf.table_of(["Recording", "Duration", "Quality"], rows, widths=(30, 20, 130), numbers=False)
    for w in q.get("warnings") or []:
        pdf.para(f"Note: {w}")
    pdf.ln(1)


def _summary(p: Part) -> tuple[dict, dict]:
    s = p.summary or {}
    return s.get("strides") or {}, s.get("repetitions") or {}


def _overview_row(p: Part) -> list[str]:
    st, rep = _summary(p)
    count = st.get("count", rep.get("count"))
    return [p.label, fmt(count, None), fmt(st.get("cadence_steps_per_min"), "cadence"),
            fmt(st.get("peak_stance_flexion_deg_mean"), "deg"), fmt(st.get("peak_swing_flexion_deg_mean"), "deg"),
            fmt(rep.get("peak_flexion_deg_mean"), "deg"), fmt(st.get("range_of_motion_deg_mean"), "deg"),
            fmt((p.summary or {}).get("range_deg"), "deg")]


def _part(pdf: _Pdf, c: Content, p: Part) -> None:
    pdf.add_page()
    pdf.heading(p.label.capitalize() if p.label.islower() else p.label, 14)
    st, rep = _summary(p)
    s = p.summary or {}
    pdf.para(f"{fmt(s.get('duration_s'), 's')} s recorded; knee flexion from {fmt(s.get('min_deg'), 'deg')}° "
             f"to {fmt(s.get('max_deg'), 'deg')}°; {fmt(st.get('count', rep.get('count', 0)), None)} "
             f"{KIND_WORDS.get(p.kind, p.kind)}. {CALIBRATION_WORDS.get(s.get('calibration_source'), '')}".strip())
    pdf.ln(1)
    pdf.svg(figures.trace_svg(p.angle["t"], p.angle["knee_flexion_deg"]), w=180)
    pdf.ln(1)
    y, bottom = pdf.get_y(), pdf.get_y()
    cycle = p.strides.get("cycle")
    if cycle:
        bottom = max(bottom, y + pdf.svg(figures.cycle_svg(cycle, p.kind), w=88, x=15, y=y).rendered_height)
    prog = c.progress.get(p.activity or p.recording["motion"])
    if prog and prog["points"]:
        label = "peak flexion in swing (°)" if prog["metric"] == "peak_swing_flexion_deg" else "peak flexion (°)"
        bottom = max(bottom, y + pdf.svg(figures.progress_svg(prog["points"], label), w=88, x=107, y=y).rendered_height)
    pdf.set_y(bottom + 1)
    if cycle or (prog and prog["points"]):
        words = []
        if cycle:
            words.append(f"Left: every {'stride' if p.kind == 'gait' else 'repetition'} on one time scale, "
                         "mean ± SD.")
        if prog and prog["points"]:
            words.append(f"Right: {label.split(' (')[0]} over this athlete's sessions up to this one, mean ± SD"
                         f"{' (the first session: a trend shows once there are more)' if len(prog['points']) == 1 else ''}.")
        pdf.para(" ".join(words), 8)
        pdf.ln(1)
    _agreement(pdf, p)
    _stride_table(pdf, p)


def _agreement(pdf: _Pdf, p: Part) -> None:
    ref = p.recording.get("reference")
    if not ref:
        return
    whole = "" if p.bout is None else f" over the whole recording #{p.recording['id']}"
    pdf.para(f"Agreement with the reference (e.g. motion capture){whole}: RMSE {fmt(ref.get('rmse_deg'), 'rmse')}°, "
             f"{fmt(ref.get('rmse_offset_aligned_deg'), 'rmse')}° once the constant offset is removed; "
             f"correlation r = {fmt(ref.get('pearson_r'), 'r')}.")
    pdf.ln(1)


def _stride_table(pdf: _Pdf, p: Part) -> None:
    items = p.strides.get("items") or []
    if not items:
        return
    columns = GAIT_COLUMNS if p.kind == "gait" else REPETITION_COLUMNS
    rows = [[str(int(it["index"]) + 1) if key == "index" else fmt(it.get(key), unit) for _, key, unit in columns]
            for it in items]
    pdf.heading("Strides" if p.kind == "gait" else "Repetitions", 11)
    pdf.table_of([h for h, _, _ in columns], rows)
