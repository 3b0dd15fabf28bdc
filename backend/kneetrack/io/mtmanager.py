"""Xsens MT Manager ``.txt`` exports (MTw/Awinda, MTi; `//` preamble, any delimiter).
acc in m/s^2, gyr in rad/s; ``SampleTimeFine`` counts 10 kHz ticks (wraps at 2^32),
PacketCounter is 16 bit (wraps at 65536)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io import _text, xsens
from kneetrack.io.reader import Reader
from kneetrack.io.stream import SensorStream, unwrap_counter
from kneetrack.io.timing import AT_TIME_STAMPS, INTERVAL_MEAN


def read_mtmanager(path: str | Path, *, acc_unit: str | None = None, gyr_unit: str | None = None) -> SensorStream:
    """Read an Xsens MT Manager ``.txt`` export (one sensor)."""
    path = Path(path)
    src = str(path)
    table, pre = xsens.read_table(
        path, "no MT Manager column header found (a line such as 'PacketCounter<TAB>SampleTimeFine<TAB>Acc_X...'). "
              "Export again from MT Manager with at least PacketCounter, Acc and Gyr selected.")
    header_rate = _text.rate_from_text(pre.get("update rate") or pre.get("sample rate") or pre.get("output rate"))
    t, clock, rate, notes = _mt_time(table, header_rate, src)
    acc, gyr, units, notes2 = xsens.inertial(table, acc_unit, gyr_unit, default_gyr="rad/s", rate_hz=rate,
                                             source=src, t_s=t)
    meta = {
        "format": "mtmanager",
        "source": src,
        "sample_timing": _mt_sample_timing(pre),
        "device_id": xsens.device_id(path, pre),
        "firmware": pre.get("firmware version"),
        "app_version": pre.get("mt manager version"),
        "nominal_rate_hz": rate,
        "rate_from": "header" if header_rate else clock.get("rate_from"),
        "clock": clock,
        "has_magnetometer": xsens.find_columns(table, {a: (f"mag{a}",) for a in "xyz"}) is not None,
    }
    return xsens.stream_of(table, t, acc, gyr, units, notes + notes2, meta)


def _mt_sample_timing(pre: dict[str, str]) -> str:
    """MT Manager's Gyr/Acc are interval means from the device's strapdown integration (MTw, MTi
    1/10/100/600 series: io/timing.py), except the legacy MTx/MTi of the XKF "scenarios", whose
    calibrated data had "no additional filtering, or other temporal processing" (its manual,
    MT0100P, 4.5.2): a file that names a scenario and no filter profile holds samples."""
    if "scenario" in pre and "filter profile" not in pre:
        return AT_TIME_STAMPS
    return INTERVAL_MEAN


def _mt_time(table, header_rate: float | None, src: str):
    notes: list[str] = []
    stf = xsens.numeric_column(table, ("sampletimefine",))
    counter = xsens.numeric_column(table, ("packetcounter", "counter"))
    if stf is not None:
        ticks, n_wraps = unwrap_counter(xsens.fill_forward_nan(stf[1]), xsens.STF_WRAP)
        t = ticks / xsens.MT_STF_HZ
        step = np.nanmedian(np.diff(t))
        rate = header_rate or xsens.round_rate(1.0 / step)
        clock = {"kind": "xsens_stf", "shared": True, "column": stf[0], "tick_hz": xsens.MT_STF_HZ, "wraps": n_wraps,
                 "rate_from": "SampleTimeFine"}
        if counter is not None:
            clock["first_counter"] = int(np.nanmin(counter[1][:1])) if np.isfinite(counter[1][0]) else None
        return np.where(np.isfinite(stf[1]), t, np.nan), clock, float(rate), notes
    if counter is not None:
        c, n_wraps = unwrap_counter(xsens.fill_forward_nan(counter[1]), xsens.COUNTER_WRAP)
        c = np.where(np.isfinite(counter[1]), c, np.nan)
        if header_rate is None:
            header_rate = 100.0
            notes.append(
                "the file states no update rate and has no SampleTimeFine; assumed 100 Hz (the MTw default). "
                "If the sensor ran at another rate, re-export with SampleTimeFine or give the rate"
            )
            rate_from = "assumed"
        else:
            rate_from = "header"
        clock = {"kind": "xsens_counter", "shared": True, "column": counter[0], "wraps": n_wraps,
                 "first_counter": int(np.nanmin(c)), "rate_from": rate_from}
        return c / header_rate, clock, float(header_rate), notes
    raise FormatError(
        "no usable time column: PacketCounter and SampleTimeFine are missing or empty. "
        "Export again from MT Manager with 'Packet Counter' (and preferably 'Sample Time Fine') ticked.",
        source=src,
    )


READERS = (
    Reader(
        name="mtmanager", aliases=("xsens", "mt", "mtw"), description="an MT Manager export",
        sniff=lambda head: xsens.xsens_kind(head) == "mtmanager", sniff_order=51,
        read=lambda path, q: read_mtmanager(path, acc_unit=q.acc_unit, gyr_unit=q.gyr_unit),
        hint="export again from MT Manager with 'Acceleration' and 'Rate of Turn' ticked (or with the "
             "quaternion, from which they are rebuilt)",
    ),
)
