"""OpenSense / OpenSim ``.sto`` tables. kneetrack reads the orientation
(quaternion) tables OpenSense writes, but they hold no raw accelerometer or
gyroscope, so they cannot be processed; ``.sto`` tables with ``*_imu_gyro``-style
vec3 columns could be, but OpenSense does not write such files by default."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io import _text
from kneetrack.io.reader import Files, Reader, SensorRequest, labelled_pair
from kneetrack.io.stream import SensorStream


def read_opensense_sto(path: str | Path, *, sensor: str | None = None) -> SensorStream:
    """Read an OpenSense .sto; returns a stream with orientations only (acc and gyr are None)."""
    src = str(path)
    text = _text.decode_text(_text.read_bytes(path), src)
    lines = text.splitlines()
    end = next((i for i, ln in enumerate(lines[:200]) if ln.strip().lower() == "endheader"), None)
    if end is None:
        raise FormatError("no 'endheader' line: not an OpenSim .sto table.", source=src)
    header_idx = next((i for i in range(end + 1, len(lines)) if lines[i].strip()), None)
    if header_idx is None:
        raise FormatError("the .sto file has a header but no column line or data; it is truncated.", source=src)
    table = _text.parse_table(text, src, header_idx, "\t")
    pre = _text.preamble_values([ln.replace("=", ":", 1) for ln in lines[:end]])
    if table.columns[0].lower() != "time":
        raise FormatError(f"the first column of a .sto table must be 'time', found {table.columns[0]!r}.", source=src)
    t = table.numeric("time", allow_missing=False)
    sensors = table.columns[1:]
    data_type = pre.get("datatype", "")
    if sensor is not None and sensor not in sensors:
        raise FormatError(f"no column {sensor!r} in this .sto; it holds {', '.join(sensors)}.", source=src)
    col = sensor or (sensors[0] if sensors else None)
    n_components = len(str(table.cells[col].iloc[0]).split(",")) if col else 0
    if n_components == 4 and len(table):
        q = np.array([[float(v) for v in str(c).split(",")] for c in table.cells[col].iloc[:5]])
        if not np.all(np.abs(np.linalg.norm(q, axis=1) - 1) < 1e-3):
            raise FormatError(f"column {col!r} does not hold unit quaternions.", source=src)
    if len(t) > 1 and (np.diff(t) <= 0).any():
        raise FormatError("the time column is not strictly increasing.", source=src)
    rate = _text.rate_from_text(pre.get("datarate"))
    meta = {
        "format": "opensense_sto",
        "source": src,
        "device_id": col,
        "nominal_rate_hz": rate or (float(1 / np.median(np.diff(t))) if len(t) > 1 else None),
        "data_type": data_type or None,
        "sensors_in_file": sensors,
        "orientation_only": True,
        "clock": {"kind": "sto_time", "shared": True},
        "n_samples": int(len(t)),
        "gaps": [],
        "cleaning": table.notes,
    }
    t = np.array(t)
    t.setflags(write=False)
    return SensorStream(t, None, None, meta)


def sensor_labels(path: Path) -> list[str]:
    """The sensor columns of a .sto table (every column after time)."""
    return list(read_opensense_sto(path).meta["sensors_in_file"])


def _read(path: Path, request: SensorRequest) -> SensorStream:
    return read_opensense_sto(path, sensor=request.sensor)


READERS = (
    Reader(
        name="opensense_sto", aliases=("sto", "opensense"), description="an OpenSense .sto table",
        sniff=lambda head: "endheader" in head.low, sniff_order=10, read=_read,
        files=Files.ONE_OR_PER_SENSOR, read_pair=partial(labelled_pair, "opensense_sto", _read, sensor_labels),
        hint="use the raw sensor exports the orientations were computed from",
    ),
)
