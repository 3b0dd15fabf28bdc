"""Write simulated sensors as Axivity AX6 .cwa files, from the format's specification (cwa.h of
digitalinteraction/openmovement), to test the reader and a pair without a shared clock end to end."""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

import numpy as np


def _packed_rtc(t_s: float) -> int:
    d = datetime.fromtimestamp(int(t_s), timezone.utc)
    return ((d.year - 2000) << 26) | (d.month << 22) | (d.day << 17) | (d.hour << 12) | (d.minute << 6) | d.second


def write_cwa(path: Path, t0_s: float, rate_hz: float, acc_m_s2: np.ndarray, gyr_rad_s: np.ndarray,
              session_id: int = 7) -> None:
    """An AX6 file: +-16 g (2048 counts/g), 2000 deg/s, 40 samples a block, fractional time stamps
    pinning each block's first sample."""
    rate_bits = int(round(15 - np.log2(3200.0 / rate_hz)))
    header = bytearray(1024)
    header[0:2] = b"MD"
    header[2:4] = (1020).to_bytes(2, "little")
    header[4] = 0x64
    header[5:7] = (4242).to_bytes(2, "little")
    header[7:11] = session_id.to_bytes(4, "little")
    header[11:13] = b"\xff\xff"
    header[35] = 0x02  # gyro 8000 / 2^2 = 2000 deg/s
    header[36] = (0 << 6) | rate_bits  # +-16 g
    header[41] = 54
    acc = np.clip(np.round(acc_m_s2 / 9.80665 * 2048), -32768, 32767).astype("<i2")
    gyr = np.clip(np.round(np.degrees(gyr_rad_s) * 32768 / 2000), -32768, 32767).astype("<i2")
    out = [bytes(header)]
    n = len(acc) // 40
    for k in range(n):
        t_first = t0_s + 40 * k / rate_hz
        whole = np.floor(t_first)
        frac16 = int((t_first - whole) * 65536) & 0xFFFE
        block = bytearray(512)
        block[0:2] = b"AX"
        block[2:4] = (508).to_bytes(2, "little")
        block[4:6] = (0x8000 | (frac16 >> 1)).to_bytes(2, "little")
        block[6:10] = session_id.to_bytes(4, "little")
        block[10:14] = k.to_bytes(4, "little")
        block[14:18] = _packed_rtc(whole).to_bytes(4, "little")
        block[18:20] = ((3 << 13) | (2 << 10)).to_bytes(2, "little")  # 2^(8+3) counts/g, 8000/2^2 deg/s
        block[24] = rate_bits
        block[25] = 0x62  # 6 axes, 2 bytes each
        block[26:28] = int(-((frac16 * int(rate_hz)) >> 16)).to_bytes(2, "little", signed=True)
        block[28:30] = (40).to_bytes(2, "little")
        sl = slice(40 * k, 40 * k + 40)
        block[30:510] = np.column_stack([gyr[sl], acc[sl]]).astype("<i2").tobytes()
        words = np.frombuffer(bytes(block[:510]), dtype="<u2")
        block[510:512] = ((-int(words.sum())) & 0xFFFF).to_bytes(2, "little")
        out.append(bytes(block))
    path.write_bytes(b"".join(out))
