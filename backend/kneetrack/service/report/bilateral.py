"""The report and tables of a session of both legs: each leg of a recording is a part of its own
(its strides, cycle, summary and reference, as ``GET /api/recordings/{id}/symmetry`` and the
recording's summary answer them; the tables get a ``Leg`` column), and a symmetry section: per
recording, the overall and per-bout left/right values of each stride metric, their limb symmetry
index (Robinson et al. 1987) and the flags at the session's threshold; for squats and jumps, per
activity and per bout the repetitions' depth, range of motion and duration (a jump's landing flexion)."""

from __future__ import annotations

from typing import Any

from kneetrack.bilateral import LEGS
from kneetrack.errors import KneetrackError
from kneetrack.service import bilateral_results
from kneetrack.service.errors import ServiceError
from kneetrack.service.models import Recording
from kneetrack.service.storage import FileStore
from kneetrack.symmetry import METRICS
from kneetrack.symmetry_reps import LANDING
from kneetrack.symmetry_reps import METRICS as REP_METRICS

METRIC_WORDS = {"peak_swing_flexion_deg": ("Peak flexion in swing", "°"),
                "peak_stance_flexion_deg": ("Peak flexion in stance", "°"),
                "range_of_motion_deg": ("Range of motion", "°"), "stride_time_s": ("Stride time", "s")}
REP_WORDS = {"peak_flexion_deg": ("Peak flexion (depth)", "°"), "range_of_motion_deg": ("Range of motion", "°"),
             "duration_s": ("Repetition duration", "s"), LANDING: ("Peak landing flexion", "°")}
ACTIVITY_WORDS = {"squats": "squats", "jumps": "jumps", "repetitions": "repetitions"}
LEG_WORDS = {"left": "left leg", "right": "right leg"}


def leg_parts(store: FileStore, r: Recording, rec: dict[str, Any], with_angle: bool, part_cls, trace_points: int
              ) -> list:
    """A part per leg of a done recording of both legs (``part_cls``: content.Part)."""
    sym = bilateral_results.symmetry_json(store, r)
    angle = bilateral_results.angle_fields(store, r, trace_points) if with_angle else {}
    label = rec["motion"] or f"Recording {rec['id']}"
    out = []
    for leg in LEGS:
        body = sym["legs"][leg]
        leg_rec = {**rec, "reference": body["reference"]}  # this leg's agreement with its reference
        summary = dict((rec.get("summary") or {}).get(leg) or {})
        strides = {"kind": "gait" if body["strides"] else "none", "items": body["strides"], "cycle": body["cycle"]}
        trace = {"t": angle.get("t") or [], "knee_flexion_deg": angle.get(f"knee_flexion_{leg}_deg") or []}
        part = part_cls(leg_rec, strides, trace, f"{label} — {LEG_WORDS[leg]}", summary=summary)
        part.leg = leg
        out.append(part)
    return out


def session_symmetry(store: FileStore, recordings: list[Recording]) -> list[dict[str, Any]]:
    """Per done trial of both legs with a symmetry: its label and ``GET .../symmetry``'s answer."""
    out = []
    for r in recordings:
        if not bilateral_results.is_bilateral(r):
            continue
        try:
            sym = bilateral_results.symmetry_json(store, r)
        except (KneetrackError, ServiceError):  # processed as one leg's, or not yet: no symmetry
            continue
        gait = sym["symmetry"] if sym["symmetry"] and sym["symmetry"].get("overall") else None
        reps = sym.get("repetition_symmetry") if (sym.get("repetition_symmetry") or {}).get("pairs") else None
        if gait or reps:
            out.append({"recording_id": r.id, "label": r.motion or f"Recording {r.id}",
                        "threshold_pct": sym["threshold_pct"], "symmetry": gait, "repetition_symmetry": reps})
    return out


def _rows(summary: dict[str, Any], fmt, metrics=METRICS, words_of=METRIC_WORDS) -> list[list[str]]:
    rows = []
    for m in metrics:
        if m not in summary["metrics"]:
            continue
        v = summary["metrics"][m]
        words, unit = words_of[m]
        precision = "s" if unit == "s" else "deg"
        si = "—" if v["si_pct"] is None else f"{v['si_pct']:+.1f} %"
        rows.append([words + f" ({unit})", fmt(v["left"], precision), fmt(v["right"], precision),
                     fmt(v["difference"], precision), si, "FLAGGED" if v["flagged"] else "ok"])
    return rows


def section(pdf, symmetry: list[dict[str, Any]], fmt) -> None:
    """The symmetry pages of the report (nothing for a session of one leg)."""
    if not symmetry:
        return
    pdf.add_page()
    pdf.heading("Left–right symmetry", 14)
    pdf.para("Limb symmetry index (Robinson et al. 1987): 100 × (right − left) / mean of the two, in %; 0 is "
             "symmetric, positive: the right knee's value is larger. Strides are paired by their gait events "
             "(a left stride and the right stride that begins during it), squat and jump repetitions by their "
             f"overlap in time. Flagged: |index| above the "
             f"session's threshold of {symmetry[0]['threshold_pct']:g} %.", 8)
    header = ["Metric", "Left", "Right", "Right − left", "Symmetry index", "Flag"]
    widths = (50, 22, 22, 26, 30, 26)
    for item in symmetry:
        sym = item.get("symmetry")
        if sym:
            overall = sym["overall"]
            pdf.heading(f"{item['label']}: {overall['n_pairs']} stride pairs", 11)
            pdf.table_of(header, _rows(overall, fmt), widths=widths)
            for b in sym["bouts"] if len(sym["bouts"]) > 1 else []:
                pdf.para(f"Bout {b['index'] + 1} ({b['t_start_s']:.1f}–{b['t_end_s']:.1f} s, {b['n_pairs']} pairs)", 9)
                pdf.table_of(header, _rows(b, fmt), widths=widths)
        _repetitions(pdf, item, header, widths, fmt)


def _repetitions(pdf, item: dict[str, Any], header: list[str], widths: tuple, fmt) -> None:
    """The squats' and jumps' tables of one recording: per activity, then per bout when it has several."""
    reps = item.get("repetition_symmetry")
    if not reps:
        return
    rows = lambda s: _rows(s, fmt, (*REP_METRICS, LANDING), REP_WORDS)
    for activity, summary in reps["activities"].items():
        pdf.heading(f"{item['label']}: {ACTIVITY_WORDS.get(activity, activity)}, {summary['n_pairs']} repetition "
                    "pairs (left and right repetitions paired by their overlap in time)", 11)
        pdf.table_of(header, rows(summary), widths=widths)
        bouts = [b for b in reps["bouts"] if b["activity"] == activity]
        for b in bouts if len(bouts) > 1 else []:
            pdf.para(f"Bout ({b['t_start_s']:.1f}–{b['t_end_s']:.1f} s, {b['n_pairs']} pairs)", 9)
            pdf.table_of(header, rows(b), widths=widths)
