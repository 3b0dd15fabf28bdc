"""Xsens readers: MT Manager ``.txt`` exports (MTw/Awinda, MTi; `//` preamble,
any delimiter) and Xsens DOT / Movella DOT app CSV exports.

Units: MT Manager exports acc in m/s^2 and gyr in rad/s; the DOT app exports
acc in m/s^2 and gyr in deg/s. ``SampleTimeFine`` counts 10 kHz ticks in MT
Manager files and microseconds in DOT files; both wrap at 2^32. PacketCounter
is 16 bit (wraps at 65536)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io import _text
from kneetrack.io.stream import (
    SensorStream,
    build_stream,
    gyr_from_delta_q,
    unwrap_counter,
)
from kneetrack.io.timing import AT_TIME_STAMPS, INTERVAL_MEAN
from kneetrack.units import ACC_UNITS, GYR_UNITS, normalise_unit

STF_WRAP = 2.0**32
COUNTER_WRAP = 65536.0
MT_STF_HZ = 10000.0
DOT_STF_HZ = 1e6
_DEVICE_ID_RE = re.compile(r"_([0-9A-Fa-f]{8})\.(?:txt|csv)$")


def norm_name(name: str) -> str:
    """'Acc_X' -> 'accx', 'Mat[1][1]' -> 'mat11', 'Gyr X (deg/s)' -> 'gyrxdegs'."""
    return re.sub(r"[^0-9a-z]", "", name.lower())


_ACC_NAMES = {ax: (f"acc{ax}", f"accel{ax}", f"acceleration{ax}") for ax in "xyz"}
_GYR_NAMES = {ax: (f"gyr{ax}", f"gyro{ax}", f"gyroscope{ax}", f"rateofturn{ax}") for ax in "xyz"}
_DV_NAMES = {ax: (f"dv{ax}", f"dv{i}") for i, ax in zip("123", "xyz")}
_DQ_NAMES = {c: (f"dq{c}", f"dq{i}") for i, c in zip("1234", "wxyz")}
_ORIENTATION_PREFIXES = ("quat", "mat", "euler", "roll", "pitch", "yaw")
_QUAT_NAMES = {c: (f"quat{c}", f"quatq{i}") for i, c in enumerate("wxyz")}
_FREE_ACC_NAMES = {ax: (f"freeacc{ax}",) for ax in "xyz"}
REBUILT_NOTE = ("accelerometer and gyroscope rebuilt from the sensor's own orientation output ({what}): the export "
                "holds no raw inertial data, so the angle rests on the sensor's filter (for raw data, record in an "
                "'Inertial data' / 'Rate quantities' mode, or tick Acc and Gyr in the export)")


def _strip_unit(name: str) -> str:
    return re.sub(r"\(.*?\)|\[(?![0-9]\]).*?\]", "", name)  # 'Gyr_X (deg/s)' -> 'Gyr_X'; keeps 'Mat[1][1]'


def _find(table: _text.TextTable, names: dict[str, tuple[str, ...]]) -> list[str] | None:
    lookup = {}
    for c in table.columns:
        lookup.setdefault(norm_name(c), c)
        lookup.setdefault(norm_name(_strip_unit(c)), c)
    found = []
    for _key, cands in names.items():
        hit = next((lookup[c] for c in cands if c in lookup), None)
        if hit is None:
            return None
        found.append(hit)
    return found


def _columns_3(table, names) -> np.ndarray | None:
    cols = _find(table, names)
    if cols is None:
        return None
    return np.column_stack([table.numeric(c) for c in cols])


def _device_id(path: Path, pre: dict[str, str]) -> str | None:
    for key in ("deviceid", "device id", "devicetag", "device tag"):
        if pre.get(key):
            return pre[key]
    m = _DEVICE_ID_RE.search(path.name)
    return m.group(1).upper() if m else None


def _is_xsens_header(fields: list[str]) -> bool:
    normed = {norm_name(f) for f in fields}
    has_time = bool(normed & {"packetcounter", "counter", "sampletimefine", "sampletimecoarse"})
    has_data = any(n.startswith(("acc", "gyr", "quat", "mat", "euler", "freeacc", "dq", "dv", "mag", "roll")) for n in normed)
    return has_time and has_data


# --------------------------------------------------------------------------- MT Manager
def read_mtmanager(path: str | Path, *, acc_unit: str | None = None, gyr_unit: str | None = None) -> SensorStream:
    """Read an Xsens MT Manager ``.txt`` export (one sensor)."""
    path = Path(path)
    src = str(path)
    text = _text.decode_text(_text.read_bytes(path), src)
    lines = text.splitlines()
    idx = _text.find_header(lines, _is_xsens_header, None)
    if idx is None:
        raise FormatError(
            "no MT Manager column header found (a line such as 'PacketCounter<TAB>SampleTimeFine<TAB>Acc_X...'). "
            "Export again from MT Manager with at least PacketCounter, Acc and Gyr selected.",
            source=src,
        )
    table = _text.parse_table(text, src, idx)
    pre = _text.preamble_values(table.preamble)
    header_rate = _text.rate_from_text(pre.get("update rate") or pre.get("sample rate") or pre.get("output rate"))
    t, clock, rate, notes = _mt_time(table, header_rate, src)
    acc, gyr, units, notes2 = _inertial(table, acc_unit, gyr_unit, default_gyr="rad/s", rate_hz=rate, source=src, t_s=t)
    meta = {
        "format": "mtmanager",
        "source": src,
        "sample_timing": _mt_sample_timing(pre),
        "device_id": _device_id(path, pre),
        "firmware": pre.get("firmware version"),
        "app_version": pre.get("mt manager version"),
        "nominal_rate_hz": rate,
        "rate_from": "header" if header_rate else clock.get("rate_from"),
        "clock": clock,
        "delimiter": _text.delimiter_name(table.delimiter),
        "units": units,
        "has_orientation": _has_orientation(table),
        "has_magnetometer": _find(table, {a: (f"mag{a}",) for a in "xyz"}) is not None,
        "columns": table.columns,
    }
    return build_stream(t, acc, gyr, meta, acc_scale=units["acc_scale"], gyr_scale=units["gyr_scale"],
                        notes=table.notes + notes + notes2)


def _mt_sample_timing(pre: dict[str, str]) -> str:
    """MT Manager's Gyr/Acc are interval means from the device's strapdown integration (MTw, MTi
    1/10/100/600 series: io/timing.py), except the legacy MTx/MTi of the XKF "scenarios", whose
    calibrated data had "no additional filtering, or other temporal processing" (its manual,
    MT0100P, 4.5.2): a file that names a scenario and no filter profile holds samples."""
    if "scenario" in pre and "filter profile" not in pre:
        return AT_TIME_STAMPS
    return INTERVAL_MEAN


def _numeric_or_none(table, name_options: tuple[str, ...]) -> tuple[str, np.ndarray] | None:
    lookup = {norm_name(c): c for c in table.columns}
    for n in name_options:
        if n in lookup:
            v = table.numeric(lookup[n])
            if np.isfinite(v).sum() >= max(2, 0.5 * len(v)):
                return lookup[n], v
    return None


def _mt_time(table, header_rate: float | None, src: str):
    notes: list[str] = []
    stf = _numeric_or_none(table, ("sampletimefine",))
    counter = _numeric_or_none(table, ("packetcounter", "counter"))
    if stf is not None:
        ticks, n_wraps = unwrap_counter(_fill_forward_nan(stf[1]), STF_WRAP)
        t = ticks / MT_STF_HZ
        step = np.nanmedian(np.diff(t))
        rate = header_rate or _round_rate(1.0 / step)
        clock = {"kind": "xsens_stf", "shared": True, "column": stf[0], "tick_hz": MT_STF_HZ, "wraps": n_wraps,
                 "rate_from": "SampleTimeFine"}
        if counter is not None:
            clock["first_counter"] = int(np.nanmin(counter[1][:1])) if np.isfinite(counter[1][0]) else None
        return np.where(np.isfinite(stf[1]), t, np.nan), clock, float(rate), notes
    if counter is not None:
        c, n_wraps = unwrap_counter(_fill_forward_nan(counter[1]), COUNTER_WRAP)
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


def _lost_precision(values: np.ndarray) -> bool:
    """More than 5 % of consecutive time stamps equal: the column was rounded."""
    v = values[np.isfinite(values)]
    return len(v) > 10 and float(np.mean(np.diff(v) == 0)) > 0.05


def _fill_forward_nan(v: np.ndarray) -> np.ndarray:
    """Carry the last finite value over NaNs (so unwrapping ignores blanks; blanks are re-masked after)."""
    v = np.array(v, dtype=np.float64)
    ok = np.isfinite(v)
    if not ok.any():
        return v
    idx = np.where(ok, np.arange(len(v)), 0)
    np.maximum.accumulate(idx, out=idx)
    out = v[idx]
    out[: int(np.argmax(ok))] = v[int(np.argmax(ok))]
    return out


_COMMON_RATES = (1, 4, 10, 12, 15, 20, 25, 30, 40, 50, 60, 75, 80, 100, 120, 128, 200, 240, 250, 256, 400, 500,
                 512, 800, 1000, 1024, 2000)


def _round_rate(rate: float) -> float:
    best = min(_COMMON_RATES, key=lambda r: abs(r - rate))
    return float(best) if abs(best - rate) < 0.01 * best else float(rate)


def _has_orientation(table) -> bool:
    return any(norm_name(c).startswith(_ORIENTATION_PREFIXES) for c in table.columns)


def _header_unit(table, names, units_table, source) -> str | None:
    """A unit written in the column header, e.g. 'Gyr_X (deg/s)'."""
    from kneetrack.io.generic import _unit_in_name

    cols = _find(table, names)
    found = {_unit_in_name(c) for c in cols} - {None} if cols else set()
    found &= set(units_table)
    return found.pop() if len(found) == 1 else None


def _inertial(table, acc_unit, gyr_unit, *, default_gyr: str, rate_hz: float, source: str,
              t_s: np.ndarray | None = None):
    """(acc, gyr, units-dict, notes) from Acc/Gyr columns, or from dv/dq delta quantities."""
    notes: list[str] = []
    acc = _columns_3(table, _ACC_NAMES)
    gyr = _columns_3(table, _GYR_NAMES)
    acc_u = normalise_unit(acc_unit, ACC_UNITS, "accelerometer", source) or _header_unit(
        table, _ACC_NAMES, ACC_UNITS, source) or "m/s2"
    gyr_u = normalise_unit(gyr_unit, GYR_UNITS, "gyroscope", source) or _header_unit(
        table, _GYR_NAMES, GYR_UNITS, source) or default_gyr
    if acc is None:
        dv = _columns_3(table, _DV_NAMES)
        if dv is not None:
            acc = dv * rate_hz
            acc_u = "m/s2"
            notes.append(f"accelerometer derived from velocity increments dv x {rate_hz:g} Hz")
    if gyr is None:
        dq = _columns_3(table, _DQ_NAMES)
        if dq is not None:
            gyr = gyr_from_delta_q(dq, rate_hz)
            gyr_u = "rad/s"
            notes.append(f"gyroscope derived from orientation increments dq x {rate_hz:g} Hz")
    rebuilt = None
    if acc is None and gyr is None and t_s is not None:
        rebuilt = _rebuilt_from_orientation(table, t_s)
        if rebuilt is not None:
            acc, gyr, what = rebuilt
            acc_u, gyr_u = "m/s2", "rad/s"
            notes.append(REBUILT_NOTE.format(what=what))
    units = {
        "acc": acc_u if acc is not None else None,
        "gyr": gyr_u if gyr is not None else None,
        "acc_scale": ACC_UNITS[acc_u],
        "gyr_scale": GYR_UNITS[gyr_u],
        "declared_by": "user" if (acc_unit or gyr_unit) else "format default",
    }
    if rebuilt is not None:
        units["rebuilt_from_orientation"] = rebuilt[2]
    return acc, gyr, units, notes


def _rebuilt_from_orientation(table, t_s: np.ndarray):
    """(acc, gyr, what) rebuilt from Quat (+ FreeAcc) columns (kneetrack.io.orientation), or None."""
    from kneetrack.io.orientation import rates_from_orientations, specific_force_from_orientations

    cols = _find(table, _QUAT_NAMES)
    if cols is None:
        return None
    q = np.column_stack([table.numeric(c) for c in cols])
    free = _columns_3(table, _FREE_ACC_NAMES)
    ok = np.isfinite(q).all(axis=1) & np.isfinite(t_s)
    acc, gyr = np.full((len(q), 3), np.nan), np.full((len(q), 3), np.nan)
    if ok.sum() >= 2:  # blank rows are dropped samples: difference over the rows that have an orientation
        gyr[ok] = rates_from_orientations(t_s[ok], q[ok])
        acc[ok] = specific_force_from_orientations(q[ok], None if free is None else np.nan_to_num(free[ok]))
        if free is not None:
            acc[~np.isfinite(free).all(axis=1)] = np.nan
    return acc, gyr, "quaternion and free acceleration" if free is not None else "quaternion only, gravity without linear acceleration"


# --------------------------------------------------------------------------- Xsens DOT
def read_xsens_dot(path: str | Path, *, acc_unit: str | None = None, gyr_unit: str | None = None) -> SensorStream:
    """Read an Xsens DOT / Movella DOT app CSV export (one sensor)."""
    path = Path(path)
    src = str(path)
    text = _text.decode_text(_text.read_bytes(path), src)
    lines = text.splitlines()
    delim = _dot_sep(lines)
    idx = _text.find_header(lines, _is_xsens_header, delim)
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
    acc, gyr, units, notes2 = _inertial(table, acc_unit, gyr_unit, default_gyr="deg/s", rate_hz=rate, source=src, t_s=t)
    meta = {
        "format": "xsens_dot",
        "source": src,
        "sample_timing": INTERVAL_MEAN,  # as MT Manager's (io/timing.py); rebuilt values too (io/orientation.py)
        "device_id": _device_id(path, pre),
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
        "has_orientation": _has_orientation(table),
        "has_free_acc": _find(table, {a: (f"freeacc{a}",) for a in "xyz"}) is not None,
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
    stf = _numeric_or_none(table, ("sampletimefine",))
    counter = _numeric_or_none(table, ("packetcounter",))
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
        us, n_wraps = unwrap_counter(_fill_forward_nan(stf[1]), STF_WRAP)
        t = np.where(np.isfinite(stf[1]), us / DOT_STF_HZ, np.nan)
        rate = header_rate or _round_rate(1.0 / np.median(np.diff(t[np.isfinite(t)])))
        clock = {"kind": "dot_stf", "shared": synced, "column": stf[0], "tick_hz": DOT_STF_HZ, "wraps": n_wraps,
                 "sync_status": pre.get("syncstatus")}
        if n_wraps:
            notes.append(f"SampleTimeFine wrapped at 2^32 us {n_wraps} time(s); unwrapped")
        return t, clock, float(rate), notes
    if counter is not None and header_rate:
        c, n_wraps = unwrap_counter(_fill_forward_nan(counter[1]), COUNTER_WRAP)
        c = np.where(np.isfinite(counter[1]), c, np.nan)
        clock = {"kind": "dot_counter", "shared": False, "column": counter[0], "wraps": n_wraps}
        notes.append("no SampleTimeFine column; time from PacketCounter and the output rate")
        return c / header_rate, clock, float(header_rate), notes
    raise FormatError(
        "no usable time column: SampleTimeFine is missing or empty (and PacketCounter alone needs the "
        "'OutputRate:' line). Export again from the DOT app with the default columns.",
        source=src,
    )


def looks_like_dot(lines: list[str]) -> bool | None:
    """True/False when the preamble or the time step tells DOT from MT Manager; None if undecided."""
    head = "\n".join(lines[:15]).lower()
    if head.lstrip().startswith(("sep=", '"sep=')) or "devicetag" in head or "movella" in head \
            or "xsens technologies" in head or "measurement mode" in head or "outputrate" in head:
        return True
    if any(ln.lstrip().startswith("//") for ln in lines[:3]):
        return False
    if "quat_q0" in head or "mat[1][1]" in head or "utc_nano" in head:
        return False
    if "quat_w" in head or "euler_x" in head or "freeacc_x" in head:
        return True
    return None
