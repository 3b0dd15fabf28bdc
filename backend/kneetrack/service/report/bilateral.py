"""The report and tables of a session of both legs: each leg of a recording is a part of its own
(its strides, cycle, summary and reference, as ``GET /api/recordings/{id}/symmetry`` and the
recording's summary answer them; the tables get a ``Leg`` column), and a symmetry section: per
recording, the overall and per-bout left/right values of each stride metric, their limb symmetry
index (Robinson et al. 1987) and the flags at the session's threshold."""

from __future__ import annotations

from typing import Any

from kneetrack.bilateral import LEGS
from kneetrack.errors import KneetrackError
from kneetrack.service import bilateral_results
from kneetrack.service.errors import ServiceError
from kneetrack.service.models import Recording
from kneetrack.service.storage import FileStore
from kneetrack.symmetry import METRICS

METRIC_WORDS = {"peak_swing_flexion_deg": ("Peak flexion in swing", "°"),
                "peak_stance_flexion_deg": ("Peak flexion in stance", "°"),
                "range_of_motion_deg": ("Range of motion", "°"), "stride_time_s": ("Stride time", "s")}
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
        if sym["symmetry"] and sym["symmetry"].get("overall"):
            out.append({"recording_id": r.id, "label": r.motion or f"Recording {r.id}",
                        "threshold_pct": sym["threshold_pct"], "symmetry": sym["symmetry"]})
    return out


def _rows(summary: dict[str, Any], fmt) -> list[list[str]]:
    rows = []
    for m in METRICS:
        v = summary["metrics"][m]
        words, unit = METRIC_WORDS[m]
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
             f"(a left stride and the right stride that begins during it). Flagged: |index| above the "
             f"session's threshold of {symmetry[0]['threshold_pct']:g} %.", 8)
    header = ["Metric", "Left", "Right", "Right − left", "Symmetry index", "Flag"]
    widths = (50, 22, 22, 26, 30, 26)
    for item in symmetry:
        sym = item["symmetry"]
        overall = sym["overall"]
        pdf.heading(f"{item['label']}: {overall['n_pairs']} stride pairs", 11)
        pdf.table_of(header, _rows(overall, fmt), widths=widths)
        for b in sym["bouts"] if len(sym["bouts"]) > 1 else []:
            pdf.para(f"Bout {b['index'] + 1} ({b['t_start_s']:.1f}–{b['t_end_s']:.1f} s, {b['n_pairs']} pairs)", 9)
            pdf.table_of(header, _rows(b, fmt), widths=widths)
