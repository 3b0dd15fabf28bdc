"""Generic delimited files with a column mapping and declared units, and x-io
NGIMU CSV (:mod:`kneetrack.io.ngimu`) is read through it.

Column mapping (``--columns``), a comma-separated list of ``key=value`` (or a dict):

* per-sensor file: ``t=Time,acc_x=AX,acc_y=AY,acc_z=AZ,gyr_x=GX,gyr_y=GY,gyr_z=GZ``
* one file holding both segments: ``t=Time,thigh_acc_x=...,shank_gyr_z=...``
* options: ``t_unit=s|ms|us|ns`` (time unit), ``rate=100`` (when there is no time column),
  ``acc_unit=g``, ``gyr_unit=deg/s``, ``sensor=LABEL`` (multi-sensor files),
  ``thigh=LABEL,shank=LABEL`` (which sensor of a multi-sensor file is which segment),
  ``timing=interval|samples`` (any format: whether a value is the mean over the interval before its
  time stamp or the value at it; kneetrack.io.timing).

Without a mapping, columns are recognised by name (``acc_x``, ``AccX``, ``Accelerometer X (g)``,
``gyro_z``, ``Gyroscope Z (deg/s)``, ``time``, ``timestamp_ms`` ...) and units are taken from the header
when it states them, else from ``acc_unit``/``gyr_unit``, else m/s^2 and rad/s (the recording's
plausibility checks then catch g or deg/s data and say which option to pass)."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from kneetrack.errors import FormatError, InputError
from kneetrack.io import _text
from kneetrack.io._text import norm_name, unit_in_name
from kneetrack.io.reader import Files, Reader, SensorRequest, several_sensors_error
from kneetrack.io.stream import SensorStream, build_stream
from kneetrack.units import ACC_UNITS, GYR_UNITS, normalise_unit

_TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9}
_OPTION_KEYS = {"t_unit", "rate", "acc_unit", "gyr_unit", "sensor", "thigh", "shank", "timing"}
_SEGMENT_KEYS = tuple(f"{seg}_{q}_{a}" for seg in ("thigh", "shank") for q in ("acc", "gyr") for a in "xyz")
_SENSOR_KEYS = tuple(f"{q}_{a}" for q in ("acc", "gyr") for a in "xyz")
_ALLOWED_KEYS = {"t", *_OPTION_KEYS, *_SEGMENT_KEYS, *_SENSOR_KEYS}


def parse_columns(columns: str | Mapping[str, str] | None) -> dict[str, str]:
    """Parse a ``--columns`` mapping string (``key=value,...``) into a dict, checking the keys."""
    if columns is None:
        return {}
    if isinstance(columns, Mapping):
        out = {str(k).strip(): str(v).strip() for k, v in columns.items()}
    else:
        out = {}
        for part in _split_mapping(str(columns)):
            if not part.strip():
                continue
            if "=" not in part:
                raise InputError(
                    f"--columns entry {part!r} is not key=value. Example: "
                    "--columns 't=Time,acc_x=AX,acc_y=AY,acc_z=AZ,gyr_x=GX,gyr_y=GY,gyr_z=GZ'."
                )
            k, _, v = part.partition("=")
            out[k.strip().lower()] = v.strip()
    unknown = sorted(set(out) - _ALLOWED_KEYS)
    if unknown:
        raise InputError(
            f"--columns has unknown key(s) {', '.join(unknown)}; allowed: t, acc_x..gyr_z, thigh_acc_x..shank_gyr_z, "
            f"{', '.join(sorted(_OPTION_KEYS))} (see docs/formats.md)."
        )
    return out


def _split_mapping(s: str) -> list[str]:
    """Split on commas that start a new ``key=`` (column names may contain commas)."""
    parts = re.split(r",(?=\s*[A-Za-z_]+\s*=)", s)
    return parts


# ---------------------------------------------------------------- name-based recognition
_AXIS_RE = re.compile(r"(?:^|[^a-z])([xyz])(?:$|[^a-z])")


def _kind_of(name: str) -> str | None:
    n = name.lower()
    if re.search(r"free|lin(ear)?_?acc|gravity|grav|global|world|quat|euler|mag", n):
        return None
    if re.search(r"acc|accel", n):
        return "acc"
    if re.search(r"gyr|gyro|angular.?vel|angvel|rate.?of.?turn|\bomega", n):
        return "gyr"
    return None


def _axis_of(name: str) -> str | None:
    n = re.sub(r"\(.*?\)|\[.*?\]", "", name.lower())
    m = _AXIS_RE.findall(n.replace("_", " "))
    if m:
        return m[-1]
    tail = re.sub(r"[^a-z]", "", n)[-1:]
    return tail if tail in ("x", "y", "z") else None


def guess_mapping(column_names: list[str]) -> dict[str, str]:
    """Recognise time, acc_x..z and gyr_x..z columns by name (first match wins)."""
    mapping: dict[str, str] = {}
    for c in column_names:
        kind = _kind_of(c)
        ax = _axis_of(c) if kind else None
        if kind and ax and f"{kind}_{ax}" not in mapping:
            mapping[f"{kind}_{ax}"] = c
    for c in column_names:
        n = norm_name(c)
        if re.match(r"^(t|time|timestamp|times|timems|timeus|timestampms|timestampus|timestamps|elapsedtime|"
                    r"seconds|sampletime|tsec|ts|ts)$", n) or re.match(r"^time\w*\(?(s|ms|us|µs|ns)\)?$", c.lower().replace(" ", "")):
            mapping["t"] = c
            break
    return mapping


def sensor_groups(column_names: list[str]) -> dict[str, dict[str, str]]:
    """The sensors of a file of several (``LFemur_AccX, ..., RTibia_GyrZ``): label -> {acc_x: column, ...}
    for every label (the text before the accelerometer/gyroscope word) with all six channels; empty
    when the file holds fewer than two such sensors."""
    groups: dict[str, dict[str, str]] = {}
    for c in column_names:
        kind = _kind_of(c)
        ax = _axis_of(c) if kind else None
        m = re.search(r"acc|gyr|angular|rate.?of.?turn|omega", c, re.IGNORECASE) if ax else None
        label = c[:m.start()].strip(" _-/:.") if m else ""
        if label:
            groups.setdefault(label, {}).setdefault(f"{kind}_{ax}", c)
    full = {k: v for k, v in groups.items() if set(v) == set(_SENSOR_KEYS)}
    return full if len(full) >= 2 else {}


def _time_unit_from_name(name: str) -> str | None:
    n = name.lower().replace(" ", "")
    for pat, u in ((r"\(s\)|\[s\]|_s$|sec", "s"), (r"\(ms\)|\[ms\]|_?ms$", "ms"),
                   (r"\(us\)|\(µs\)|\[us\]|_?us$|micro", "us"), (r"\(ns\)|_?ns$", "ns")):
        if re.search(pat, n):
            return u
    return None


# ---------------------------------------------------------------- reading
def _is_generic_header(fields: list[str]) -> bool:
    named = [f for f in fields if f and not _text.is_number(f)]
    return len(named) >= 2 and len(named) >= 0.6 * len([f for f in fields if f])


def read_table_file(path: str | Path) -> _text.TextTable:
    src = str(path)
    text = _text.decode_text(_text.read_bytes(path), src)
    lines = text.splitlines()
    idx = None
    for i, line in enumerate(lines[:400]):
        if not line.strip() or line.lstrip().startswith(("#", "//", "%")):
            continue
        d = _text.guess_delimiter(line, lines[i + 1 : i + 21])
        if _is_generic_header(_text.split_fields(line, d)):
            nxt = next((ln for ln in lines[i + 1 : i + 5] if ln.strip()), "")
            vals = [v for v in _text.split_fields(nxt, d) if v]
            if vals and sum(_text.is_number(v.replace(",", ".")) for v in vals) >= 0.6 * len(vals):
                idx = i
                break
    if idx is None:
        raise FormatError(
            "no header line followed by numeric rows was found; a generic CSV needs one header line with column "
            "names and one row of numbers per sample.",
            source=src,
        )
    return _text.parse_table(text, src, idx)


def read_generic(
    path: str | Path,
    *,
    columns: str | Mapping[str, str] | None = None,
    acc_unit: str | None = None,
    gyr_unit: str | None = None,
    segment: str | None = None,
    fmt: str = "generic",
) -> SensorStream:
    """Read one sensor from a generic CSV. ``segment`` ('thigh'/'shank') picks ``thigh_acc_x``-style keys."""
    table = read_table_file(path)
    mapping = parse_columns(columns)
    return stream_from_table(table, mapping, acc_unit=acc_unit, gyr_unit=gyr_unit, segment=segment, fmt=fmt)


def stream_from_table(table, mapping, *, acc_unit=None, gyr_unit=None, segment=None, fmt="generic") -> SensorStream:
    src = table.source
    mapping = _with_sensor_columns(table, mapping)
    keys = _resolve_keys(table, mapping, segment)
    acc_u_opt = acc_unit or mapping.get("acc_unit")
    gyr_u_opt = gyr_unit or mapping.get("gyr_unit")
    acc, acc_u = _quantity(table, keys, "acc", acc_u_opt, ACC_UNITS, "m/s2", src)
    gyr, gyr_u = _quantity(table, keys, "gyr", gyr_u_opt, GYR_UNITS, "rad/s", src)
    if acc is None and gyr is None:
        raise FormatError(
            "no accelerometer or gyroscope columns were recognised among "
            f"{', '.join(table.columns[:30])}. Name them with --columns, e.g. "
            "--columns 't=Time,acc_x=AX,acc_y=AY,acc_z=AZ,gyr_x=GX,gyr_y=GY,gyr_z=GZ'.",
            source=src,
        )
    t, t_info, notes = _time(table, keys.get("t"), mapping, src)
    meta = {
        "format": fmt,
        "source": src,
        "device_id": None,
        "nominal_rate_hz": t_info.get("rate_hz"),
        "clock": {"kind": t_info["kind"], "shared": False, **{k: v for k, v in t_info.items() if k != "kind"}},
        "delimiter": _text.delimiter_name(table.delimiter),
        "units": {"acc": acc_u, "gyr": gyr_u},
        "column_mapping": keys,
        "columns": table.columns,
    }
    return build_stream(
        t, acc, gyr, meta,
        acc_scale=ACC_UNITS[acc_u] if acc is not None else 1.0,
        gyr_scale=GYR_UNITS[gyr_u] if gyr is not None else 1.0,
        notes=table.notes + notes,
    )


def _with_sensor_columns(table, mapping: dict[str, str]) -> dict[str, str]:
    """``mapping`` with the channels of its ``sensor=LABEL`` (a file of several sensors) added."""
    label = mapping.get("sensor")
    if not label:
        return mapping
    groups = sensor_groups(table.columns)
    match = next((k for k in groups if k.lower() == label.strip().lower()), None)
    if match is None:
        raise FormatError(f"no sensor {label!r} in this file; it holds {', '.join(groups) or 'one sensor'}.",
                          source=table.source)
    return {**groups[match], **mapping}


def _resolve_keys(table, mapping: dict[str, str], segment: str | None) -> dict[str, str]:
    src = table.source
    guessed = guess_mapping(table.columns)
    keys: dict[str, str] = {}
    for k in _SENSOR_KEYS:
        seg_key = f"{segment}_{k}" if segment else None
        value = mapping.get(seg_key) if seg_key else None
        value = value or mapping.get(k)
        if value:
            keys[k] = value
    if not keys:
        keys.update({k: v for k, v in guessed.items() if k != "t"})
    t_col = mapping.get("t") or guessed.get("t")
    if t_col:
        keys["t"] = t_col
    lookup = {c.strip().lower(): c for c in table.columns}
    for k, v in list(keys.items()):
        if v in table.columns:
            continue
        if v.strip().lower() in lookup:
            keys[k] = lookup[v.strip().lower()]
            continue
        raise FormatError(
            f"--columns maps {k} to {v!r}, but the file has no such column. Columns in the file: "
            f"{', '.join(table.columns[:40])}.",
            source=src,
        )
    return keys


def _quantity(table, keys, kind, unit_opt, units_table, default, src):
    names = [keys.get(f"{kind}_{a}") for a in "xyz"]
    if all(n is None for n in names):
        return None, None
    if any(n is None for n in names):
        missing = [f"{kind}_{a}" for a, n in zip("xyz", names) if n is None]
        label = "accelerometer" if kind == "acc" else "gyroscope"
        raise FormatError(
            f"the {label} needs three columns but {', '.join(missing)} was not found. Add it to --columns "
            f"(e.g. {missing[0]}=COLUMN_NAME).",
            source=src,
        )
    values = np.column_stack([table.numeric(n) for n in names])
    label = "accelerometer" if kind == "acc" else "gyroscope"
    unit = normalise_unit(unit_opt, units_table, label, src)
    header_units = {unit_in_name(n) for n in names} - {None}
    if unit is None and header_units:
        unit = normalise_unit(header_units.pop(), units_table, label, src)
    return values, unit or default


def _time(table, t_col, mapping, src):
    notes: list[str] = []
    rate = mapping.get("rate")
    if t_col is None:
        if not rate:
            raise FormatError(
                "no time column was found. Name it with --columns t=COLUMN (and t_unit=s|ms|us), or give the "
                "sampling rate with --columns rate=HZ if the rows are equally spaced.",
                source=src,
            )
        try:
            rate_hz = float(rate)
        except ValueError:
            raise InputError(f"--columns rate={rate!r} is not a number (Hz).", source=src) from None
        if not 0 < rate_hz < 100000:
            raise InputError(f"--columns rate={rate!r} must be a positive rate in Hz.", source=src)
        t = np.arange(len(table), dtype=np.float64) / rate_hz
        notes.append(f"no time column; rows assumed equally spaced at {rate_hz:g} Hz")
        return t, {"kind": "row_index", "rate_hz": rate_hz}, notes
    raw = table.numeric(t_col)
    unit = mapping.get("t_unit") or _time_unit_from_name(t_col)
    if unit is not None and unit not in _TIME_UNITS:
        raise InputError(f"t_unit={unit!r} is not one of s, ms, us, ns.", source=src)
    if unit is None:
        dt = np.nanmedian(np.diff(raw)) if len(raw) > 1 else 1.0
        unit = "s" if dt < 0.5 else ("ms" if dt < 500 else ("us" if dt < 5e5 else "ns"))
        notes.append(f"time column {t_col!r} has no unit; its step ({dt:g}) suggests {unit} (override with t_unit=)")
    t = raw * _TIME_UNITS[unit]
    info = {"kind": "file_time", "column": t_col, "unit": unit}
    if rate:
        info["rate_hz"] = float(rate)
    return t, info, notes


# ---------------------------------------------------------------- the reader
def for_segment(mapping: dict[str, str], segment: str) -> dict[str, str]:
    """The mapping one sensor file sees: generic keys, its own ``<segment>_*`` keys, and its sensor label."""
    out = {k: v for k, v in mapping.items() if not k.startswith(("thigh", "shank"))}
    out.update({k: v for k, v in mapping.items() if k.startswith(f"{segment}_")})
    if segment in mapping:
        out["sensor"] = mapping[segment]
    return out


def _read_pair(path: Path, request: SensorRequest) -> tuple[SensorStream, SensorStream]:
    """Thigh and shank from one generic CSV mapped with ``thigh_acc_x=...`` keys."""
    mapping = request.mapping
    table = read_table_file(path)
    groups = sensor_groups(table.columns)
    if groups and not any(k.startswith(("thigh_", "shank_")) for k in mapping):
        if "thigh" not in mapping or "shank" not in mapping:
            raise several_sensors_error("generic CSV", list(groups), path)
    elif not any(k.startswith(("thigh_", "shank_")) for k in mapping):
        raise FormatError(
            "a single generic CSV must say which columns belong to which segment: --columns "
            "'t=Time,thigh_acc_x=...,thigh_gyr_z=...,shank_acc_x=...,shank_gyr_z=...'. For one file per "
            "sensor use --thigh FILE --shank FILE.",
            source=str(path),
        )
    units = {"acc_unit": request.acc_unit, "gyr_unit": request.gyr_unit}
    return (stream_from_table(table, for_segment(mapping, "thigh"), segment="thigh", **units),
            stream_from_table(table, for_segment(mapping, "shank"), segment="shank", **units))


READERS = (
    Reader(
        name="generic", aliases=("csv",), description="a generic CSV",
        sniff=lambda head: True, sniff_order=1000,  # any text file the others do not claim
        read=lambda path, q: read_generic(path, columns=q.mapping, acc_unit=q.acc_unit, gyr_unit=q.gyr_unit,
                                          segment=q.segment),
        files=Files.ONE_OR_PER_SENSOR, read_pair=_read_pair,
    ),
)
