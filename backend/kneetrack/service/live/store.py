"""Append-only raw sample storage for one live session (blocking file I/O, small and fast).

``stream.bin`` is a sequence of records, one per accepted packet::

    b"KTR1", uint64 seq, uint32 n, uint32 crc32(payload)   (20-byte header, little-endian)
    payload: n x 13 float64 rows  t_s, thigh_acc xyz, thigh_gyr xyz, shank_acc xyz, shank_gyr xyz (SI)

A both-knees stream's records start with ``b"KTR2"`` and hold n x 25 rows: t_s, then the left leg's
12 values and the right leg's (the native bilateral CSV's columns, kneetrack.columns.BILATERAL_COLUMNS).

Each packet is written (one ``write`` syscall, so it is in the OS page cache and survives a crash of
the server process) before anything else is done with it; ``fsync`` runs at most every
``fsync_interval_s``, in a worker thread. On open, a torn last record (the process died mid-write) is cut off.
``state.json`` beside it holds the session's phase, calibration and gap log (atomically replaced).
"""

from __future__ import annotations

import json
import os
import struct
import threading
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import BinaryIO

import numpy as np

from kneetrack.recording import Recording
from kneetrack.service.live.rows import N_COLUMNS, SHANK_ACC, SHANK_GYR, THIGH_ACC, THIGH_GYR, T

_MAGIC = b"KTR1"
_HEADER = struct.Struct("<4sQII")
_ROW = N_COLUMNS  # t_s and the 12 values (kneetrack.service.live.rows)
BILATERAL_ROW = 1 + 24  # t_s and both legs' 12 values
_MAGIC_OF_WIDTH = {_ROW: _MAGIC, BILATERAL_ROW: b"KTR2"}
_WIDTH_OF_MAGIC = {m: w for w, m in _MAGIC_OF_WIDTH.items()}
# one writer thread for fsync and state files: off the event loop, and state writes stay in order
_WRITER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="live-writer")


class StreamStore:
    """The raw stream file of one session segment plus the session's state file."""

    def __init__(self, directory: Path, *, fsync_interval_s: float = 1.0):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / "stream.bin"
        self.state_path = self.directory / "state.json"
        self.fsync_interval_s = fsync_interval_s
        self.row_width = _ROW  # of an empty read (13, or BILATERAL_ROW once the session knows it is both knees)
        self.n_samples = 0
        self.last_seq: int | None = None
        self.last_t_s: float | None = None
        self.first_t_s: float | None = None
        self.last_write_wall: float | None = None  # time.time() of the last append (the file's mtime on open)
        self._recover()
        self._fh: BinaryIO | None = None  # opened by the first append, closed by release()
        self._last_fsync = time.monotonic()
        self._fsync_lock = threading.Lock()
        self._fsync_pending = False

    # ------------------------------------------------------------------ writing
    def append(self, seq: int, t_s: np.ndarray, values: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Append one packet ((n,) t and (n, 12) SI values, or the (n, 13) ``rows`` of both)."""
        if rows is None:
            rows = np.column_stack([t_s, values])
        payload = rows.astype("<f8", copy=False).tobytes()
        if self._fh is None:
            self._fh = open(self.path, "ab", buffering=0)
        magic = _MAGIC_OF_WIDTH[rows.shape[1]]
        self._fh.write(_HEADER.pack(magic, seq, len(t_s), zlib.crc32(payload)) + payload)
        self.n_samples += len(t_s)
        self.last_seq = seq
        if self.first_t_s is None:
            self.first_t_s = float(t_s[0])
        self.last_t_s = float(t_s[-1])
        self.last_write_wall = time.time()
        now = time.monotonic()
        if now - self._last_fsync >= self.fsync_interval_s and not self._fsync_pending:
            self._last_fsync = now
            self._fsync_pending = True
            _WRITER.submit(self._fsync)

    def _fsync(self) -> None:
        try:
            with self._fsync_lock:
                if self._fh is not None:
                    os.fsync(self._fh.fileno())
        except (OSError, ValueError):  # closed meanwhile: release() synced it
            pass
        finally:
            self._fsync_pending = False

    def release(self) -> None:
        """Sync and close the stream file (the next append opens it again): only a session that is
        being written keeps a file open."""
        with self._fsync_lock:
            if self._fh is not None:
                os.fsync(self._fh.fileno())
                self._fh.close()
                self._fh = None

    def close(self) -> None:
        self.flush_state()
        self.release()

    # ------------------------------------------------------------------ reading
    def _records(self, data: bytes):
        pos = 0
        while pos + _HEADER.size <= len(data):
            magic, seq, n, crc = _HEADER.unpack_from(data, pos)
            width = _WIDTH_OF_MAGIC.get(magic)
            if width is None:
                return
            end = pos + _HEADER.size + n * width * 8
            if end > len(data):
                return
            payload = data[pos + _HEADER.size:end]
            if zlib.crc32(payload) != crc:
                return
            yield end, seq, np.frombuffer(payload, dtype="<f8").reshape(n, width)
            pos = end

    def _recover(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        good_end = 0
        for end, seq, rows in self._records(data):
            good_end = end
            self.n_samples += len(rows)
            self.last_seq = int(seq)
            if self.first_t_s is None:
                self.first_t_s = float(rows[0, T])
            self.last_t_s = float(rows[-1, T])
        if good_end < len(data):
            with open(self.path, "r+b") as fh:  # a torn last write: keep every complete packet
                fh.truncate(good_end)
        if self.n_samples:
            self.last_write_wall = self.path.stat().st_mtime

    def read_rows(self, start_sample: int = 0) -> np.ndarray:
        """All stored samples from ``start_sample`` on, as an (n, 13) float64 array ((n, 25): both knees)."""
        try:
            data = self.path.read_bytes()  # appends are unbuffered: everything written is in the file
        except FileNotFoundError:
            data = b""
        chunks = [rows for _, _, rows in self._records(data)]
        if not chunks:
            return np.zeros((0, self.row_width))
        return np.concatenate(chunks)[start_sample:]

    def read_recording(self, side: str, meta: dict | None = None, start_sample: int = 0) -> Recording | None:
        rows = self.read_rows(start_sample)
        if len(rows) < 2:
            return None
        return rows_to_recording(rows, side, meta)

    # ------------------------------------------------------------------ state
    def load_state(self) -> dict:
        return self.read_state(self.directory)

    @staticmethod
    def read_state(directory: Path) -> dict:
        """The state file of a session directory ({} without one), without opening its stream."""
        try:
            return json.loads((Path(directory) / "state.json").read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return {}

    def save_state(self, state: dict) -> None:
        tmp = self.state_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(state, indent=1, allow_nan=False))
        os.replace(tmp, self.state_path)

    def save_state_async(self, state: dict) -> None:
        """Queue a state write on the writer thread (writes happen in call order)."""
        text = json.dumps(state, indent=1, allow_nan=False)  # serialise now: the caller may change it
        _WRITER.submit(self._write_state_text, text)

    def _write_state_text(self, text: str) -> None:
        tmp = self.state_path.with_suffix(".tmp")
        tmp.write_text(text)
        os.replace(tmp, self.state_path)

    def flush_state(self) -> None:
        """Wait until queued state writes are done."""
        _WRITER.submit(lambda: None).result()

    def archive(self, name: str) -> Path:
        """Close the current stream file, rename it to ``name`` and start an empty one."""
        self.close()
        target = self.directory / name
        os.replace(self.path, target)
        self.n_samples, self.first_t_s, self.last_t_s = 0, None, None  # last_seq carries on
        return target


def rows_to_recording(rows: np.ndarray, side: str, meta: dict | None = None) -> Recording:
    """(n, 13) stored rows -> :class:`Recording` (unit checks skipped: the gateway declared units)."""
    return Recording(
        t_s=rows[:, T], thigh_acc_m_s2=rows[:, THIGH_ACC], thigh_gyr_rad_s=rows[:, THIGH_GYR],
        shank_acc_m_s2=rows[:, SHANK_ACC], shank_gyr_rad_s=rows[:, SHANK_GYR],
        side=side, meta=dict(meta or {}), check_units=False,
    )
