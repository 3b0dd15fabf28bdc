"""What the two Xsens readers share: MT Manager ``.txt`` exports (MTw/Awinda, MTi; `//`
preamble, any delimiter; :mod:`kneetrack.io.mtmanager`) and Xsens DOT / Movella DOT app CSV
exports (:mod:`kneetrack.io.xsens_dot`): column names, the inertial channels (or what stands in
for them), counters, and telling the two apart from the content (:func:`xsens_kind`).

Units: MT Manager exports acc in m/s^2 and gyr in rad/s; the DOT app exports
acc in m/s^2 and gyr in deg/s. ``SampleTimeFine`` counts 10 kHz ticks in MT
Manager files and microseconds in DOT files; both wrap at 2^32. PacketCounter
is 16 bit (wraps at 65536)."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io import _text
from kneetrack.io._text import norm_name
from kneetrack.io.reader import Head
from kneetrack.io.stream import SensorStream, build_stream, gyr_from_delta_q
from kneetrack.units import ACC_UNITS, GYR_UNITS, normalise_unit

STF_WRAP = 2.0**32
COUNTER_WRAP = 65536.0
MT_STF_HZ = 10000.0
DOT_STF_HZ = 1e6
_DEVICE_ID_RE = re.compile(r"_([0-9A-Fa-f]{8})\.(?:txt|csv)$")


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


def find_columns(table: _text.TextTable, names: dict[str, tuple[str, ...]]) -> list[str] | None:
    """The table's column for each entry of ``names`` (normalised candidates, units ignored); None if one is missing."""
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


def columns_3(table, names) -> np.ndarray | None:
    """(N, 3) values of the three columns ``names`` finds, or None."""
    cols = find_columns(table, names)
    if cols is None:
        return None
    return np.column_stack([table.numeric(c) for c in cols])


def device_id(path: Path, pre: dict[str, str]) -> str | None:
    """The device id from the preamble, else from an ``_00B42D4D.txt``-style file name."""
    for key in ("deviceid", "device id", "devicetag", "device tag"):
        if pre.get(key):
            return pre[key]
    m = _DEVICE_ID_RE.search(path.name)
    return m.group(1).upper() if m else None


def is_xsens_header(fields: list[str]) -> bool:
    """True for an Xsens column header: a time column (PacketCounter, SampleTimeFine ...) and a data column."""
    normed = {norm_name(f) for f in fields}
    has_time = bool(normed & {"packetcounter", "counter", "sampletimefine", "sampletimecoarse"})
    has_data = any(n.startswith(("acc", "gyr", "quat", "mat", "euler", "freeacc", "dq", "dv", "mag", "roll")) for n in normed)
    return has_time and has_data


def read_table(path: Path, no_header: str, delimiter: Callable[[list[str]], str | None] | None = None
               ) -> tuple[_text.TextTable, dict[str, str]]:
    """The table of an Xsens export and its preamble's ``key: value`` lines. ``delimiter(lines)`` may
    name the delimiter (else it is guessed); FormatError(``no_header``) when no column header is found."""
    src = str(path)
    text = _text.decode_text(_text.read_bytes(path), src)
    lines = text.splitlines()
    delim = delimiter(lines) if delimiter else None
    idx = _text.find_header(lines, is_xsens_header, delim)
    if idx is None:
        raise FormatError(no_header, source=src)
    table = _text.parse_table(text, src, idx, delim)
    return table, _text.preamble_values(table.preamble)


def numeric_column(table, name_options: tuple[str, ...]) -> tuple[str, np.ndarray] | None:
    """(name, values) of the first of ``name_options`` (normalised) that is at least half numbers, or None."""
    lookup = {norm_name(c): c for c in table.columns}
    for n in name_options:
        if n in lookup:
            v = table.numeric(lookup[n])
            if np.isfinite(v).sum() >= max(2, 0.5 * len(v)):
                return lookup[n], v
    return None


def fill_forward_nan(v: np.ndarray) -> np.ndarray:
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


def round_rate(rate: float) -> float:
    """``rate`` snapped to a common sensor rate within 1 %."""
    best = min(_COMMON_RATES, key=lambda r: abs(r - rate))
    return float(best) if abs(best - rate) < 0.01 * best else float(rate)


def has_orientation(table) -> bool:
    """True when the export holds quaternion, matrix or Euler columns."""
    return any(norm_name(c).startswith(_ORIENTATION_PREFIXES) for c in table.columns)


def _header_unit(table, names, units_table, source) -> str | None:
    """A unit written in the column header, e.g. 'Gyr_X (deg/s)'."""
    cols = find_columns(table, names)
    found = {_text.unit_in_name(c) for c in cols} - {None} if cols else set()
    found &= set(units_table)
    return found.pop() if len(found) == 1 else None


def inertial(table, acc_unit, gyr_unit, *, default_gyr: str, rate_hz: float, source: str,
             t_s: np.ndarray | None = None):
    """(acc, gyr, units-dict, notes) from Acc/Gyr columns, or from dv/dq delta quantities."""
    notes: list[str] = []
    acc = columns_3(table, _ACC_NAMES)
    gyr = columns_3(table, _GYR_NAMES)
    acc_u = normalise_unit(acc_unit, ACC_UNITS, "accelerometer", source) or _header_unit(
        table, _ACC_NAMES, ACC_UNITS, source) or "m/s2"
    gyr_u = normalise_unit(gyr_unit, GYR_UNITS, "gyroscope", source) or _header_unit(
        table, _GYR_NAMES, GYR_UNITS, source) or default_gyr
    if acc is None:
        dv = columns_3(table, _DV_NAMES)
        if dv is not None:
            acc = dv * rate_hz
            acc_u = "m/s2"
            notes.append(f"accelerometer derived from velocity increments dv x {rate_hz:g} Hz")
    if gyr is None:
        dq = columns_3(table, _DQ_NAMES)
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


def stream_of(table: _text.TextTable, t, acc, gyr, units: dict, notes: list[str], meta: dict) -> SensorStream:
    """The stream of an Xsens export: ``meta`` and what every Xsens table tells (delimiter, units,
    orientation columns, column names)."""
    meta = {**meta, "delimiter": _text.delimiter_name(table.delimiter), "units": units,
            "has_orientation": has_orientation(table), "columns": table.columns}
    return build_stream(t, acc, gyr, meta, acc_scale=units["acc_scale"], gyr_scale=units["gyr_scale"],
                        notes=table.notes + notes)


def _rebuilt_from_orientation(table, t_s: np.ndarray):
    """(acc, gyr, what) rebuilt from Quat (+ FreeAcc) columns (kneetrack.io.orientation), or None."""
    from kneetrack.io.orientation import rates_from_orientations, specific_force_from_orientations

    cols = find_columns(table, _QUAT_NAMES)
    if cols is None:
        return None
    q = np.column_stack([table.numeric(c) for c in cols])
    free = columns_3(table, _FREE_ACC_NAMES)
    ok = np.isfinite(q).all(axis=1) & np.isfinite(t_s)
    acc, gyr = np.full((len(q), 3), np.nan), np.full((len(q), 3), np.nan)
    if ok.sum() >= 2:  # blank rows are dropped samples: difference over the rows that have an orientation
        gyr[ok] = rates_from_orientations(t_s[ok], q[ok])
        acc[ok] = specific_force_from_orientations(q[ok], None if free is None else np.nan_to_num(free[ok]))
        if free is not None:
            acc[~np.isfinite(free).all(axis=1)] = np.nan
    return acc, gyr, "quaternion and free acceleration" if free is not None else "quaternion only, gravity without linear acceleration"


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


# --------------------------------------------------------------------------- detection
def xsens_kind(head: Head) -> str | None:
    """'xsens_dot' or 'mtmanager' when the file has an Xsens column header followed by numbers, else None
    (worked out once per file, for both readers)."""
    if "xsens" not in head.memo:
        lines = head.lines
        idx = _text.find_header(lines, is_xsens_header, None)
        kind = None
        if idx is not None and _followed_by_numbers(lines, idx):
            dot = looks_like_dot(lines[: idx + 1])
            if dot is None:
                dot = _stf_step_says_dot(lines, idx)
            kind = "xsens_dot" if dot else "mtmanager"
        head.memo["xsens"] = kind
    return head.memo["xsens"]


def _followed_by_numbers(lines: list[str], idx: int) -> bool:
    delim = _text.guess_delimiter(lines[idx], lines[idx + 1 : idx + 21])
    nxt = next((ln for ln in lines[idx + 1 : idx + 6] if ln.strip()), None)
    if nxt is None:
        return True  # a header without data: let the reader say the file is truncated
    vals = [v for v in _text.split_fields(nxt, delim) if v]
    return bool(vals) and sum(_text.is_number(v.replace(",", ".")) or v.lower() == "nan" for v in vals) >= 0.5 * len(vals)


def _stf_step_says_dot(lines: list[str], idx: int) -> bool:
    """DOT SampleTimeFine counts microseconds (steps >= 1000 at <= 1 kHz); MT Manager counts 10 kHz ticks."""
    delim = _text.guess_delimiter(lines[idx], lines[idx + 1 : idx + 21])
    names = [norm_name(c) for c in _text.split_fields(lines[idx], delim)]
    if "sampletimefine" not in names:
        return False
    j = names.index("sampletimefine")
    vals = []
    for ln in lines[idx + 1 : idx + 40]:
        f = _text.split_fields(ln, delim)
        if j < len(f) and _text.is_number(f[j]):
            vals.append(float(f[j]))
    if len(vals) < 3:
        return False
    return float(np.median(np.diff(vals))) >= 1000.0
