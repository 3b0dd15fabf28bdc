"""NilsPod ``.bin`` files via the maintained ``nilspodlib`` reader (units after
nilspodlib's conversion: acc m/s^2, gyr deg/s -> converted here to rad/s)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io.reader import Reader
from kneetrack.io.stream import SensorStream, build_stream
from kneetrack.units import ACC_UNITS, GYR_UNITS, normalise_unit


def read_nilspod(path: str | Path, *, acc_unit: str | None = None, gyr_unit: str | None = None) -> SensorStream:
    src = str(path)
    try:
        from nilspodlib import Dataset
    except ImportError as exc:  # pragma: no cover - nilspodlib is a dependency
        raise FormatError("reading NilsPod .bin needs the 'nilspodlib' package (pip install nilspodlib).",
                          source=src) from exc
    if not Path(path).is_file():
        raise FormatError("file not found.", source=src)
    import warnings

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ds = _load(Dataset, Path(path))
    except Exception as exc:  # nilspodlib raises many types for damaged files
        raise FormatError(
            f"not a readable NilsPod .bin file ({type(exc).__name__}: {str(exc)[:200]}). The file may be truncated; "
            "copy it from the sensor again.",
            source=src,
        ) from None
    info = ds.info
    if ds.acc is None or ds.gyro is None:
        raise FormatError(
            f"the NilsPod recorded {', '.join(info.enabled_sensors)} but not both 'acc' and 'gyro'; "
            "enable both sensors before recording.",
            source=src,
        )
    rate = float(info.sampling_rate_hz)
    counter = np.asarray(ds.counter, dtype=np.float64)
    if len(counter) < 2:
        raise FormatError(
            f"the NilsPod file holds {len(counter)} sample(s); it is truncated or empty. Copy it from the sensor again.",
            source=src,
        )
    notes = [f"nilspodlib: {str(w.message).splitlines()[0][:200]}" for w in caught]
    t = counter / rate
    acc_u = normalise_unit(acc_unit, ACC_UNITS, "accelerometer", src) or "m/s2"
    gyr_u = normalise_unit(gyr_unit, GYR_UNITS, "gyroscope", src) or "deg/s"
    meta = {
        "format": "nilspod",
        "source": src,
        "device_id": str(getattr(info, "sensor_id", "") or info.mac_address),
        "firmware": str(info.version_firmware),
        "nominal_rate_hz": rate,
        "clock": {"kind": "nilspod_counter", "shared": info.sync_role in ("master", "slave"),
                  "sync_role": info.sync_role, "utc_start": int(info.utc_start), "first_counter": int(counter[0])},
        "units": {"acc": acc_u, "gyr": gyr_u},
        "enabled_sensors": list(info.enabled_sensors),
    }
    return build_stream(t, np.asarray(ds.acc.data), np.asarray(ds.gyro.data), meta,
                        acc_scale=ACC_UNITS[acc_u], gyr_scale=GYR_UNITS[gyr_u], notes=notes)


def _load(dataset_cls, path: Path):
    """nilspodlib insists on a '.bin' suffix; uploads may have another name, so link a temporary copy."""
    if path.suffix == ".bin":
        return _load_resolving_legacy(dataset_cls, path)
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp) / "recording.bin"
        shutil.copyfile(path, tmp_path)
        return _load_resolving_legacy(dataset_cls, tmp_path)


def _load_resolving_legacy(dataset_cls, path: Path):
    try:
        return dataset_cls.from_bin_file(path)
    except Exception as exc:
        if "version" not in type(exc).__name__.lower():
            raise
        return dataset_cls.from_bin_file(path, legacy_support="resolve")


def looks_like_nilspod(path: str | Path) -> bool:
    """True if nilspodlib can parse the session header of ``path`` (a content check, not the name)."""
    try:
        from nilspodlib.header import Header
        from nilspodlib.utils import get_header_and_data_bytes

        header_bytes, data_bytes = get_header_and_data_bytes(Path(path))
        header = Header.from_bin_array(header_bytes[1:])
        return bool(header.sample_size) and 0 < float(header.sampling_rate_hz) <= 10000 and len(data_bytes) >= 0
    except Exception:
        return False


READERS = (
    Reader(
        name="nilspod", aliases=("bin",), description="a NilsPod file", binary=True,
        sniff=lambda head: looks_like_nilspod(head.path), sniff_order=20,
        read=lambda path, q: read_nilspod(path, acc_unit=q.acc_unit, gyr_unit=q.gyr_unit),
    ),
)
