"""Axivity ``.cwa`` files (AX6: accelerometer + gyroscope), read with numpy.

The format is the Open Movement one (``cwa.h`` / ``ax3-technical.md`` of
digitalinteraction/openmovement): a 1024-byte ``MD`` header, then 512-byte ``AX`` data blocks,
each with a packed RTC time stamp, the index of the sample it belongs to, and up to 40 samples of
six 16-bit axes (gyro x, y, z, then accel x, y, z) for the AX6. Accel counts per g and the gyro
range are in the block's scale word. The PyPI reader of the vendor (``openmovement`` 0.0.1,
2021) fails on numpy 2, so this is our own, checked against GGIRread's published values
(``tests/test_axivity.py``).

Times: the RTC has whole seconds plus, in newer firmware, a 1/32768 s fraction; each block pins
one of its samples to that time, and sample times are interpolated between the blocks of a
contiguous run (sequence numbers that follow on), so a lost block shows as a gap. The clock is
the device's own RTC, set when the sensor was configured: two sensors are aligned by their
motion (the correlation of the gyro norms), not by the RTC.
"""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io import _text
from kneetrack.io.reader import Reader
from kneetrack.io.stream import SensorStream, build_stream
from kneetrack.units import ACC_UNITS, GYR_UNITS

BLOCK_BYTES = 512
_AX = 0x5841  # "AX", little-endian
_BLOCK = np.dtype([
    ("header", "<u2"), ("length", "<u2"), ("device_fractional", "<u2"), ("session_id", "<u4"),
    ("sequence_id", "<u4"), ("rtc", "<u4"), ("scale_light", "<u2"), ("temperature", "<u2"),
    ("events", "u1"), ("battery", "u1"), ("rate_code", "u1"), ("axes_bps", "u1"),
    ("timestamp_offset", "<i2"), ("sample_count", "<u2"), ("raw", "V480"), ("checksum", "<u2"),
])
assert _BLOCK.itemsize == BLOCK_BYTES


def looks_like_cwa(head: bytes) -> bool:
    """An ``MD`` header block of 1024 bytes, or followed by an ``AX`` data block (content, not the name)."""
    if head[:2] != b"MD" or len(head) < 4:
        return False
    header_bytes = int.from_bytes(head[2:4], "little") + 4
    return header_bytes == 1024 or head[header_bytes:header_bytes + 2] == b"AX"


def _rtc_seconds(packed: np.ndarray) -> np.ndarray:
    """Packed RTC values (YYYYYYMM MMDDDDDh hhhhmmmm mmssssss, device local time) as seconds since
    1970 (read as UTC: the device keeps no time zone). Invalid dates give NaN."""
    out = np.full(packed.shape, np.nan)
    for value in np.unique(packed >> 6):  # one datetime per distinct minute, not per block
        v = int(value) << 6
        try:
            minute = datetime(((v >> 26) & 0x3F) + 2000, (v >> 22) & 0x0F, (v >> 17) & 0x1F, (v >> 12) & 0x1F,
                              (v >> 6) & 0x3F, tzinfo=timezone.utc).timestamp()
        except ValueError:
            continue
        sel = (packed >> 6) == value
        out[sel] = minute + (packed[sel] & 0x3F)
    return out


def _header(data: bytes, src: str) -> tuple[int, dict]:
    header_bytes = int.from_bytes(data[2:4], "little") + 4
    if header_bytes < BLOCK_BYTES or len(data) < header_bytes:
        raise FormatError(f"the .cwa header block is cut short ({len(data)} bytes); the file is truncated. "
                          "Download it from the sensor again (OmGui).", source=src)
    hw = data[4]
    device = {0x64: "AX6", 0x00: "AX3", 0xFF: "AX3", 0x17: "AX3"}.get(hw, f"Axivity type 0x{hw:02x}")
    device_id = int.from_bytes(data[5:7], "little")
    upper = int.from_bytes(data[11:13], "little")
    if upper != 0xFFFF:
        device_id |= upper << 16
    rate_code = data[36]
    return header_bytes, {
        "device": device, "device_id": str(device_id), "session_id": int.from_bytes(data[7:11], "little"),
        "firmware": str(data[41]), "nominal_rate_hz": 3200.0 / (1 << (15 - (rate_code & 0x0F))),
        "accel_range_g": 16 >> (rate_code >> 6),
    }


def _valid_blocks(data: bytes, header_bytes: int, src: str) -> tuple[np.ndarray, list[str]]:
    body = data[header_bytes:]
    n = len(body) // BLOCK_BYTES
    notes = []
    if len(body) % BLOCK_BYTES:
        notes.append(f"the file ends {len(body) % BLOCK_BYTES} bytes into a block (truncated copy); that part dropped")
    if n == 0:
        raise FormatError("the .cwa file has a header but no data blocks: the sensor recorded nothing, or the copy "
                          "is truncated. Download it from the sensor again.", source=src)
    blocks = np.frombuffer(body, dtype=_BLOCK, count=n)
    words = np.frombuffer(body, dtype="<u2", count=n * BLOCK_BYTES // 2).reshape(n, -1)
    ok = (blocks["header"] == _AX) & (blocks["length"] == BLOCK_BYTES - 4)
    ok &= (words.sum(axis=1, dtype=np.uint64) & 0xFFFF) == 0
    if not ok.any():
        raise FormatError("no valid data block in the .cwa file (wrong block markers or checksums): the file is "
                          "damaged. Download it from the sensor again.", source=src)
    first = blocks[ok][0]
    ok &= (blocks["axes_bps"] == first["axes_bps"]) & (blocks["rate_code"] == first["rate_code"])
    ok &= blocks["sample_count"] > 0
    bad = int(n - ok.sum())
    if bad:
        notes.append(f"{bad} of {n} data block(s) damaged or of another configuration (checksum, marker) dropped")
    return blocks[ok], notes


def _block_times(blocks: np.ndarray, counts: np.ndarray, rate_hz: float) -> tuple[np.ndarray, int]:
    """The time (s) of every sample (``counts`` per block), and how many contiguous runs the blocks form."""
    t_rtc = _rtc_seconds(blocks["rtc"].astype(np.int64))
    offset = blocks["timestamp_offset"].astype(np.float64)
    frac = blocks["device_fractional"].astype(np.int64)
    fractional = (frac & 0x8000) != 0
    frac16 = (frac & 0x7FFF) << 1
    # newer firmware: the offset was shifted by the fraction's whole samples (backwards compatible); undo it
    offset = np.where(fractional, offset + ((frac16 * int(rate_hz)) >> 16), offset)
    t_anchor = t_rtc + np.where(fractional, frac16 / 65536.0, 0.0)
    seq = blocks["sequence_id"].astype(np.int64)
    run_start = np.r_[True, (np.diff(seq) != 1) | (np.diff(blocks["session_id"].astype(np.int64)) != 0)]
    out = np.empty(int(counts.sum()))
    pos = 0
    starts = np.flatnonzero(run_start)
    for a, b in zip(starts, np.r_[starts[1:], len(blocks)]):
        first_index = np.r_[0, np.cumsum(counts[a:b])[:-1]]
        anchor_i = first_index + offset[a:b]
        good = np.isfinite(t_anchor[a:b])
        n = int(counts[a:b].sum())
        idx = np.arange(n, dtype=np.float64)
        if good.sum() >= 2:
            ai, at = anchor_i[good], t_anchor[a:b][good]
            slope = (at[-1] - at[0]) / (ai[-1] - ai[0]) if ai[-1] > ai[0] else 1.0 / rate_hz
            t = np.interp(idx, ai, at)
            t = np.where(idx < ai[0], at[0] + (idx - ai[0]) * slope, t)
            t = np.where(idx > ai[-1], at[-1] + (idx - ai[-1]) * slope, t)
        elif good.any():
            k = int(np.flatnonzero(good)[0])
            t = t_anchor[a + k] + (idx - anchor_i[k]) / rate_hz
        else:
            t = np.full(n, np.nan)
        out[pos:pos + n] = t
        pos += n
    return out, len(starts)


def read_axivity(path: str | Path, *, acc_unit: str | None = None, gyr_unit: str | None = None) -> SensorStream:
    """Read an AX6 ``.cwa`` file (acc in g, gyro in deg/s in the file; SI out)."""
    src = str(path)
    if acc_unit or gyr_unit:
        raise FormatError("a .cwa file states its own units and ranges; drop --acc-unit/--gyr-unit.", source=src)
    data = _text.read_bytes(path)
    if data[:2] != b"MD":
        raise FormatError("not an Axivity .cwa file (no 'MD' header block).", source=src)
    header_bytes, info = _header(data, src)
    blocks, notes = _valid_blocks(data, header_bytes, src)
    first = blocks[0]
    channels, bytes_per_axis = int(first["axes_bps"]) >> 4, int(first["axes_bps"]) & 0x0F
    if channels < 6 or bytes_per_axis != 2:
        raise FormatError(
            f"this {info['device']} .cwa file holds {channels} axes ({'accelerometer only' if channels == 3 else 'no gyroscope'}); "
            "knee angles need a gyroscope too. Record with an AX6 configured for accelerometer + gyroscope.",
            source=src)
    rate_hz = 3200.0 / (1 << (15 - (int(first["rate_code"]) & 0x0F)))
    per_block = 480 // (2 * channels)
    counts = np.minimum(blocks["sample_count"].astype(np.int64), per_block)
    raw = np.frombuffer(blocks["raw"].tobytes(), dtype="<i2").reshape(len(blocks), 240)
    raw = raw[:, :per_block * channels].reshape(len(blocks), per_block, channels)
    keep = np.arange(per_block)[None, :] < counts[:, None]
    samples = raw[keep].astype(np.float64)  # (N, channels), block by block
    scale = blocks["scale_light"].astype(np.int64)
    acc_counts_per_g = np.repeat(1 << (8 + ((scale >> 13) & 0x07)), counts)
    gyro_code = (scale >> 10) & 0x07
    gyro_range_dps = np.repeat(np.where(gyro_code != 0, 8000 // (1 << gyro_code), 2000), counts)
    gyr_dps = samples[:, 0:3] * (gyro_range_dps / 32768.0)[:, None]
    acc_g = samples[:, 3:6] / acc_counts_per_g[:, None]
    t, runs = _block_times(blocks, counts, rate_hz)
    if runs > 1:
        notes.append(f"the block sequence breaks {runs - 1} time(s) (lost blocks or a restarted recording)")
    t0 = float(np.nanmin(t)) if np.isfinite(t).any() else float("nan")
    if not np.isfinite(t0):
        raise FormatError("the .cwa blocks carry no valid time stamp (the sensor clock was not set). Configure the "
                          "sensor in OmGui, which sets its clock, and record again.", source=src)
    meta = {
        "format": "axivity", "source": src, "device_id": info["device_id"], "device": info["device"],
        "firmware": info["firmware"], "nominal_rate_hz": rate_hz,
        "clock": {"kind": "axivity_rtc", "shared": False, "session_id": info["session_id"],
                  "start_device_local": datetime.fromtimestamp(t0, timezone.utc).replace(tzinfo=None).isoformat()},
        "units": {"acc": "g", "gyr": "deg/s"},
        "blocks": int(len(blocks)),
    }
    return build_stream(t, acc_g, gyr_dps, meta, acc_scale=ACC_UNITS["g"], gyr_scale=GYR_UNITS["deg/s"],
                        notes=notes)


READERS = (
    Reader(
        name="axivity", aliases=("cwa", "ax6"), description="an Axivity .cwa file", binary=True,
        sniff=lambda head: looks_like_cwa(head.data), sniff_order=10,
        read=lambda path, q: read_axivity(path, acc_unit=q.acc_unit, gyr_unit=q.gyr_unit),
    ),
)
