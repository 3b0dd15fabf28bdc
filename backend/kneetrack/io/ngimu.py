"""x-io NGIMU ``sensors.csv``: a generic CSV whose header names the units
('Time (s)', 'Gyroscope X (deg/s)', 'Accelerometer X (g)', ...)."""

from __future__ import annotations

from pathlib import Path

from kneetrack.errors import FormatError
from kneetrack.io.generic import read_table_file, stream_from_table
from kneetrack.io.reader import Head, Reader
from kneetrack.io.stream import SensorStream


def read_ngimu(path: str | Path, *, acc_unit: str | None = None, gyr_unit: str | None = None) -> SensorStream:
    """x-io NGIMU ``sensors.csv``: 'Time (s)', 'Gyroscope X (deg/s)', 'Accelerometer X (g)', ..."""
    table = read_table_file(path)
    need = ["Time (s)"] + [f"Gyroscope {a} (deg/s)" for a in "XYZ"] + [f"Accelerometer {a} (g)" for a in "XYZ"]
    missing = [c for c in need if c not in table.columns]
    if missing:
        raise FormatError(
            f"not an NGIMU sensors CSV: missing column(s) {', '.join(missing)}. Expected the NGIMU GUI export "
            "'Time (s),Gyroscope X (deg/s),...,Accelerometer X (g),...'.",
            source=str(path),
        )
    mapping = {"t": "Time (s)", "t_unit": "s"}
    mapping.update({f"gyr_{a.lower()}": f"Gyroscope {a} (deg/s)" for a in "XYZ"})
    mapping.update({f"acc_{a.lower()}": f"Accelerometer {a} (g)" for a in "XYZ"})
    return stream_from_table(table, mapping, acc_unit=acc_unit, gyr_unit=gyr_unit, fmt="ngimu")


def _sniff(head: Head) -> bool:
    return any("gyroscope x (deg/s)" in ln and "accelerometer x (g)" in ln for ln in head.low[:5])


READERS = (
    Reader(
        name="ngimu", aliases=("xio",), description="an NGIMU export", sniff=_sniff, sniff_order=40,
        read=lambda path, q: read_ngimu(path, acc_unit=q.acc_unit, gyr_unit=q.gyr_unit),
    ),
)
