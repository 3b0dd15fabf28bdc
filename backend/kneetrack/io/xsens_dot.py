"""Xsens DOT / Movella DOT app CSV exports. acc in m/s^2, gyr in deg/s;
``SampleTimeFine`` counts microseconds (wraps at 2^32), PacketCounter is 16 bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io import _text, xsens
from kneetrack.io.reader import Reader
from kneetrack.io.stream import SensorStream, unwrap_counter
from kneetrack.io.timing import INTERVAL_MEAN


def read_xsens_dot(path: str | Path, *, acc_unit: str | None = None, gyr_unit: str | None = None) -> SensorStream:
    """Read an Xsens DOT / Movella DOT app CSV export (one sensor)."""
    path = Path(path)
    src = str(path)
    table, pre = xsens.read_table(
        path, "no DOT column header found (a line such as 'PacketCounter,SampleTimeFine,Acc_X,...'). "
              "Export the recording again from the Xsens/Movella DOT app.", _dot_sep)
    header_rate = _text.rate_from_text(pre.get("outputrate") or pre.get("output rate"))
    t, clock, rate, notes = _dot_time(table, header_rate, pre, src)
    acc, gyr, units, notes2 = xsens.inertial(table, acc_unit, gyr_unit, default_gyr="deg/s", rate_hz=rate,
                                             source=src, t_s=t)
    meta = {
        "format": "xsens_dot",
        "source": src,
        "sample_timing": INTERVAL_MEAN,  # as MT Manager's (io/timing.py); rebuilt values too (io/orientation.py)
        "device_id": xsens.device_id(path, pre),
        "device_tag": pre.get("devicetag"),
        "firmware": pre.get("firmwareversion"),
        "app_version": pre.get("appversion"),
        "measurement_mode": pre.get("measurement mode"),
        "sync_status": pre.get("syncstatus"),
        "nominal_rate_hz": rate,
        "rate_from": "header" if header_rate else "SampleTimeFine",
        "clock": clock,
        "has_free_acc": xsens.find_columns(table, {a: (f"freeacc{a}",) for a in "xyz"}) is not None,
    }
    return xsens.stream_of(table, t, acc, gyr, units, notes + notes2, meta)


def _dot_sep(lines: list[str]) -> str | None:
    for line in lines[:3]:
        s = line.strip().strip('"').lower()
        if s.startswith("sep="):
            sep = s[4:5]
            return sep if sep in ",;\t|" else None
    return None


def _dot_time(table, header_rate, pre, src):
    notes: list[str] = []
    stf = xsens.numeric_column(table, ("sampletimefine",))
    counter = xsens.numeric_column(table, ("packetcounter",))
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
        us, n_wraps = unwrap_counter(xsens.fill_forward_nan(stf[1]), xsens.STF_WRAP)
        t = np.where(np.isfinite(stf[1]), us / xsens.DOT_STF_HZ, np.nan)
        rate = header_rate or xsens.round_rate(1.0 / np.median(np.diff(t[np.isfinite(t)])))
        clock = {"kind": "dot_stf", "shared": synced, "column": stf[0], "tick_hz": xsens.DOT_STF_HZ, "wraps": n_wraps,
                 "sync_status": pre.get("syncstatus")}
        if n_wraps:
            notes.append(f"SampleTimeFine wrapped at 2^32 us {n_wraps} time(s); unwrapped")
        return t, clock, float(rate), notes
    if counter is not None and header_rate:
        c, n_wraps = unwrap_counter(xsens.fill_forward_nan(counter[1]), xsens.COUNTER_WRAP)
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
        sniff=lambda head: xsens.xsens_kind(head) == "xsens_dot", sniff_order=50,
        read=lambda path, q: read_xsens_dot(path, acc_unit=q.acc_unit, gyr_unit=q.gyr_unit),
        hint="record in an 'Inertial data' / 'Rate quantities' measurement mode (or export with Acc and Gyr "
             "ticked) in the Xsens/Movella DOT app; an export with the quaternion (Quat) ticked is rebuilt "
             "from it",
    ),
)
