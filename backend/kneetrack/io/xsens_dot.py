"""Xsens DOT / Movella DOT app CSV exports. acc in m/s^2, gyr in deg/s;
``SampleTimeFine`` counts microseconds (wraps at 2^32), PacketCounter is 16 bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io import _text
from kneetrack.io.reader import Reader
from kneetrack.io.stream import SensorStream, build_stream, unwrap_counter
from kneetrack.io.timing import INTERVAL_MEAN
from kneetrack.io.xsens import (
    COUNTER_WRAP,
    DOT_STF_HZ,
    STF_WRAP,
    device_id,
    fill_forward_nan,
    find_columns,
    has_orientation,
    inertial,
    is_xsens_header,
    numeric_column,
    round_rate,
    xsens_kind,
)


def read_xsens_dot(path: str | Path, *, acc_unit: str | None = None, gyr_unit: str | None = None) -> SensorStream:
    """Read an Xsens DOT / Movella DOT app CSV export (one sensor)."""
    path = Path(path)
    src = str(path)
    text = _text.decode_text(_text.read_bytes(path), src)
    lines = text.splitlines()
    delim = _dot_sep(lines)
    idx = _text.find_header(lines, is_xsens_header, delim)
    if idx is None:
        raise FormatError(
            "no DOT column header found (a line such as 'PacketCounter,SampleTimeFine,Acc_X,...'). "
            "Export the recording again from the Xsens/Movella DOT app.",
            source=src,
        )
    table = _text.parse_table(text, src, idx, delim)
    pre = _text.preamble_values(table.preamble)
    header_rate = _text.rate_from_text(pre.get("outputrate") or pre.get("output rate"))
    t, clock, rate, notes = _dot_time(table, header_rate, pre, src)
    acc, gyr, units, notes2 = inertial(table, acc_unit, gyr_unit, default_gyr="deg/s", rate_hz=rate, source=src, t_s=t)
    meta = {
        "format": "xsens_dot",
        "source": src,
        "sample_timing": INTERVAL_MEAN,  # as MT Manager's (io/timing.py); rebuilt values too (io/orientation.py)
        "device_id": device_id(path, pre),
        "device_tag": pre.get("devicetag"),
        "firmware": pre.get("firmwareversion"),
        "app_version": pre.get("appversion"),
        "measurement_mode": pre.get("measurement mode"),
        "sync_status": pre.get("syncstatus"),
        "nominal_rate_hz": rate,
        "rate_from": "header" if header_rate else "SampleTimeFine",
        "clock": clock,
        "delimiter": _text.delimiter_name(table.delimiter),
        "units": units,
        "has_orientation": has_orientation(table),
        "has_free_acc": find_columns(table, {a: (f"freeacc{a}",) for a in "xyz"}) is not None,
        "columns": table.columns,
    }
    return build_stream(t, acc, gyr, meta, acc_scale=units["acc_scale"], gyr_scale=units["gyr_scale"],
                        notes=table.notes + notes + notes2)


def _dot_sep(lines: list[str]) -> str | None:
    for line in lines[:3]:
        s = line.strip().strip('"').lower()
        if s.startswith("sep="):
            sep = s[4:5]
            return sep if sep in ",;\t|" else None
    return None


def _dot_time(table, header_rate, pre, src):
    notes: list[str] = []
    stf = numeric_column(table, ("sampletimefine",))
    counter = numeric_column(table, ("packetcounter",))
    synced = (pre.get("syncstatus") or "").lower() == "synced"
    if stf is not None and counter is not None and _lost_precision(stf[1]):
        if header_rate:
            notes.append(
                "SampleTimeFine repeats values (shown in scientific notation by a spreadsheet?); time taken from "
                "PacketCounter and the output rate instead"
            )
            stf = None
        else:
            raise FormatError(
                "SampleTimeFine repeats values (a spreadsheet probably rounded it, e.g. to 6.78E+08) and there is no "
                "'OutputRate:' line to use PacketCounter instead. Export again from the DOT app and do not re-save "
                "the file in a spreadsheet.",
                source=src,
            )
    if stf is not None:
        us, n_wraps = unwrap_counter(fill_forward_nan(stf[1]), STF_WRAP)
        t = np.where(np.isfinite(stf[1]), us / DOT_STF_HZ, np.nan)
        rate = header_rate or round_rate(1.0 / np.median(np.diff(t[np.isfinite(t)])))
        clock = {"kind": "dot_stf", "shared": synced, "column": stf[0], "tick_hz": DOT_STF_HZ, "wraps": n_wraps,
                 "sync_status": pre.get("syncstatus")}
        if n_wraps:
            notes.append(f"SampleTimeFine wrapped at 2^32 us {n_wraps} time(s); unwrapped")
        return t, clock, float(rate), notes
    if counter is not None and header_rate:
        c, n_wraps = unwrap_counter(fill_forward_nan(counter[1]), COUNTER_WRAP)
        c = np.where(np.isfinite(counter[1]), c, np.nan)
        clock = {"kind": "dot_counter", "shared": False, "column": counter[0], "wraps": n_wraps}
        notes.append("no SampleTimeFine column; time from PacketCounter and the output rate")
        return c / header_rate, clock, float(header_rate), notes
    raise FormatError(
        "no usable time column: SampleTimeFine is missing or empty (and PacketCounter alone needs the "
        "'OutputRate:' line). Export again from the DOT app with the default columns.",
        source=src,
    )


def _lost_precision(values: np.ndarray) -> bool:
    """More than 5 % of consecutive time stamps equal: the column was rounded."""
    v = values[np.isfinite(values)]
    return len(v) > 10 and float(np.mean(np.diff(v) == 0)) > 0.05


READERS = (
    Reader(
        name="xsens_dot", aliases=("dot", "movella_dot"), description="an Xsens DOT export",
        sniff=lambda head: xsens_kind(head) == "xsens_dot", sniff_order=50,
        read=lambda path, q: read_xsens_dot(path, acc_unit=q.acc_unit, gyr_unit=q.gyr_unit),
        hint="record in an 'Inertial data' / 'Rate quantities' measurement mode (or export with Acc and Gyr "
             "ticked) in the Xsens/Movella DOT app; an export with the quaternion (Quat) ticked is rebuilt "
             "from it",
    ),
)
