"""APDM CSV exports holding several sensors in one file.

Two layouts are read:

* labelled columns: ``Test Name:``/``Sample Rate:`` lines, a header
  ``Time,<Label>/Acceleration/X,...,<Label>/Angular Velocity/Z,...`` and a units row
  (``s,m/s^2,...,rad/s``);
* ``Format=7``: three header rows (sensor id + label, quantity, axis), time in
  microseconds since the Unix epoch, acc in m/s^2, gyr in rad/s.

A sensor is chosen by its label or id (case and spaces ignored)."""

from __future__ import annotations

import re
from functools import partial
from pathlib import Path

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io import _text
from kneetrack.io.reader import Files, Head, Reader, SensorRequest, labelled_pair, several_sensors_error
from kneetrack.io.stream import SensorStream, build_stream
from kneetrack.units import ACC_UNITS, GYR_UNITS, normalise_unit


def _key(s: str) -> str:
    return re.sub(r"[^0-9a-z]", "", s.lower())


def _layout(lines: list[str]) -> str:
    first = lines[0].strip().lower() if lines else ""
    if first.startswith("format="):
        return "format7"
    return "labelled"


def list_apdm_sensors(path: str | Path) -> dict[str, dict]:
    """Sensors in an APDM CSV: label -> {"id", "acc": [cols], "gyr": [cols]} (column indices)."""
    return _parse(path)[1]


def _parse(path):
    src = str(path)
    text = _text.decode_text(_text.read_bytes(path), src)
    lines = text.splitlines()
    if not lines:
        raise FormatError("the file is empty.", source=src)
    if _layout(lines) == "format7":
        return _parse_format7(text, lines, src)
    return _parse_labelled(text, lines, src)


def _parse_labelled(text, lines, src):
    idx = next((i for i, ln in enumerate(lines[:50]) if ln.lower().startswith("time,") and "/" in ln), None)
    if idx is None:
        raise FormatError(
            "no APDM header line ('Time,<Sensor>/Acceleration/X,...') found in the first 50 lines.", source=src
        )
    units_row = idx + 1 < len(lines) and not _text.is_number(lines[idx + 1].split(",")[0] or "x")
    table = _text.parse_table(text, src, idx, ",", n_header_lines=2 if units_row else 1)
    units = _text.split_fields(lines[idx + 1], ",") if units_row else []
    pre = _text.preamble_values(lines[:idx])
    sensors: dict[str, dict] = {}
    for j, col in enumerate(table.columns):
        parts = col.split("/")
        if len(parts) != 3:
            continue
        label, qty, axis = parts
        s = sensors.setdefault(label, {"id": None, "acc": {}, "gyr": {}, "units": {}})
        kind = {"acceleration": "acc", "angularvelocity": "gyr"}.get(_key(qty))
        if kind and axis.upper() in "XYZ":
            s[kind][axis.upper()] = col
            if j < len(units) and units[j]:
                s["units"][kind] = units[j]
    info = {"time_col": table.columns[0], "time_scale": 1.0, "rate_hz": _text.rate_from_text(pre.get("sample rate")),
            "test_name": pre.get("test name")}
    return table, sensors, info


def _parse_format7(text, lines, src):
    if len(lines) < 4:
        raise FormatError("an APDM Format=7 file needs 3 header rows and data; this one is truncated.", source=src)
    row_sensor = lines[0].split(",")
    row_qty = lines[1].split(",")
    row_axis = lines[2].split(",")
    table = _text.parse_table(text, src, 2, ",")  # names from the axis row; rebuilt below
    ncol = len(table.columns)
    if not (len(row_sensor) == len(row_qty) == len(row_axis)):
        raise FormatError(
            f"the three APDM header rows have {len(row_sensor)}, {len(row_qty)} and {len(row_axis)} fields; they "
            "must have the same number (one per column). The header is damaged; export the file again.",
            source=src,
        )
    starts = [j for j in range(1, min(ncol, len(row_sensor))) if row_sensor[j].strip().isdigit()]
    group_of = np.full(ncol, -1)
    for g, j0 in enumerate(starts):
        j1 = starts[g + 1] if g + 1 < len(starts) else ncol
        group_of[j0:j1] = g
    labels = []
    for g, j0 in enumerate(starts):
        j1 = starts[g + 1] if g + 1 < len(starts) else min(ncol, len(row_sensor))
        cells = [c.strip() for c in row_sensor[j0 + 1 : j1] if c.strip()]
        labels.append(cells[0] if cells else row_sensor[j0].strip())
    for j0 in starts:
        if not (j0 < len(row_qty) and row_qty[j0].strip()):
            raise FormatError(
                f"APDM header column {j0 + 1}: sensor id {row_sensor[j0].strip()!r} does not start a group of "
                "quantities (row 2 is empty there). The header is damaged; export the file again.",
                source=src,
            )
    names = ["Time"]
    sensors: dict[str, dict] = {lab: {"id": row_sensor[j0].strip(), "acc": {}, "gyr": {}, "units": {}}
                                for lab, j0 in zip(labels, starts)}
    qty = None
    for j in range(1, ncol):
        if j < len(row_qty) and row_qty[j].strip():
            qty = row_qty[j].strip()
        axis = row_axis[j].strip() if j < len(row_axis) else ""
        label = labels[group_of[j]] if group_of[j] >= 0 else "?"
        names.append(f"{label}/{qty}/{axis or j}")
        kind = {"accelerometer": "acc", "gyroscope": "gyr"}.get(_key(qty or ""))
        if group_of[j] >= 0 and kind and axis.upper() in ("X", "Y", "Z"):
            sensors[label][kind][axis.upper()] = names[-1]
    names = _text.unique_names(names)
    table.columns = names
    table.cells.columns = names
    for s in sensors.values():
        s["units"] = {"acc": "m/s2", "gyr": "rad/s"}
    info = {"time_col": "Time", "time_scale": 1e-6, "rate_hz": None, "test_name": None}
    return table, sensors, info


def _match(sensors: dict[str, dict], wanted: str) -> str | None:
    w = _key(wanted)
    for label, s in sensors.items():
        if _key(label) == w or (s.get("id") and _key(str(s["id"])) == w):
            return label
    return None


def read_apdm(path: str | Path, *, sensor: str | None = None, acc_unit: str | None = None,
              gyr_unit: str | None = None) -> SensorStream:
    src = str(path)
    table, sensors, info = _parse(path)
    usable = [k for k, s in sensors.items() if len(s["acc"]) == 3 and len(s["gyr"]) == 3]
    choices = ", ".join(f"{k}" + (f" (id {sensors[k]['id']})" if sensors[k].get("id") else "") for k in sensors)
    if sensor is None:
        if len(usable) == 1:
            sensor = usable[0]
        elif usable:
            raise several_sensors_error("apdm", usable, src)
        else:
            raise FormatError(f"this APDM file holds {len(sensors)} sensors ({choices}), none with a complete "
                              "accelerometer + gyroscope (X, Y, Z).", source=src)
    label = _match(sensors, sensor)
    if label is None:
        raise FormatError(f"no sensor {sensor!r} in this APDM file; it holds {choices}.", source=src)
    s = sensors[label]
    if label not in usable:
        raise FormatError(
            f"sensor {label!r} has no complete accelerometer + gyroscope (X, Y, Z) columns.", source=src
        )
    acc = np.column_stack([table.numeric(s["acc"][a]) for a in "XYZ"])
    gyr = np.column_stack([table.numeric(s["gyr"][a]) for a in "XYZ"])
    t = table.numeric(info["time_col"]) * info["time_scale"]
    acc_u = normalise_unit(acc_unit or s["units"].get("acc", "m/s2").replace("^", "^"), ACC_UNITS, "accelerometer", src)
    gyr_u = normalise_unit(gyr_unit or s["units"].get("gyr", "rad/s"), GYR_UNITS, "gyroscope", src)
    meta = {
        "format": "apdm",
        "source": src,
        "device_id": s.get("id") or label,
        "sensor_label": label,
        "sensors_in_file": list(sensors),
        "nominal_rate_hz": info["rate_hz"],
        "clock": {"kind": "apdm_time", "shared": True, "file": src},
        "units": {"acc": acc_u, "gyr": gyr_u},
        "test_name": info["test_name"],
    }
    return build_stream(t, acc, gyr, meta, acc_scale=ACC_UNITS[acc_u], gyr_scale=GYR_UNITS[gyr_u], notes=table.notes)


def _sniff(head: Head) -> bool:
    low = head.low
    return bool(low) and low[0].startswith("format=") or (
        any(ln.startswith("test name:") for ln in low[:5]) and any("/acceleration/" in ln for ln in low[:10])
    ) or any(ln.startswith("time,") and "/angular velocity/" in ln for ln in low[:10])


def sensor_labels(path: Path) -> list[str]:
    """The labels of the sensors of an APDM file that have an accelerometer and a gyroscope."""
    _table, sensors, _info = _parse(path)
    return [k for k, s in sensors.items() if len(s["acc"]) == 3 and len(s["gyr"]) == 3]


def _read(path: Path, request: SensorRequest) -> SensorStream:
    return read_apdm(path, sensor=request.sensor, acc_unit=request.acc_unit, gyr_unit=request.gyr_unit)


READERS = (
    Reader(
        name="apdm", description="an APDM export", sniff=_sniff, sniff_order=20, read=_read,
        files=Files.ONE_OR_PER_SENSOR, read_pair=partial(labelled_pair, "apdm", _read, sensor_labels),
    ),
)
