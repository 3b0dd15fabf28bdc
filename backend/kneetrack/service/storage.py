"""Files on disk. Uploads are streamed from the request straight into a
staging folder in chunks, hashed (sha256) while written, and only then handed
to the database and the parser, so the bytes as received are always kept.

Layout under ``data_dir`` (FileStore owns every name; nothing else builds one)::

    incoming/<token>/           uploads being received (moved on success)
    recordings/<id>/input/      the files as received (<role>__<name>); live_meta.json (live)
    recordings/<id>/results/    knee_angle.npy, strides.json, settings.json (what they were computed
                                with: kept if a reprocess fails), and per-method comparisons
                                knee_angle.<method>.g<generation>.npy; the bouts: bout_signals.npz,
                                bouts_auto.json (found), bouts.json (corrections applied; bouts_results.py)
    recordings/<id>/corrections/ bouts.json: a coach's corrections of the bouts (no processing touches it)
    recordings/<id>/reference/  reference angle files as received (<nnn>__<name>)
    recordings/<id>/video/      videos as received (<video id>__<name>)
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import time
import uuid
from collections.abc import AsyncIterator, Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import anyio
import numpy as np
from python_multipart.multipart import MultipartParser, parse_options_header

from kneetrack.service.errors import BadRequest, FormTooLarge, UploadTooLarge

_FLUSH_BYTES = 1 << 20  # hand buffered file data to a worker thread every 1 MiB
_MAX_FIELD_BYTES = 64 * 1024  # form fields (role, motion...) are short text
_SAFE_NAME = re.compile(r"[^A-Za-z0-9._-]+")
SHARED_STAGING_IDLE_S = 3600.0  # several processes on one data folder: a staged upload this quiet is abandoned


def _last_write(path: Path) -> float:
    """When ``path`` or a file in it was last written (infinitely recent if it just went away)."""
    try:
        return max([path.lstat().st_mtime, *(p.lstat().st_mtime for p in (path.iterdir() if path.is_dir() else ()))])
    except OSError:
        return float("inf")


def _role_name(role: str, filename: str) -> str:
    """A stored file's name: its role in the recording, then the name it was uploaded as."""
    return f"{role}__{filename}"


def safe_filename(name: str | None, fallback: str = "upload") -> str:
    """The last path component with anything unusual replaced by '_'."""
    base = os.path.basename((name or "").replace("\\", "/")).strip() or fallback
    cleaned = _SAFE_NAME.sub("_", base).strip("._") or fallback
    return cleaned[:150]


@dataclass
class StagedFile:
    """One uploaded file part written to disk: ``field`` is the form field."""

    field: str
    filename: str
    path: Path
    size_bytes: int = 0
    _hash: Any = field(default_factory=hashlib.sha256, repr=False)
    _fh: Any = field(default=None, repr=False)

    @property
    def sha256(self) -> str:
        return self._hash.hexdigest()


@dataclass
class ReceivedForm:
    fields: dict[str, str]
    files: list[StagedFile]
    staging_dir: Path

    def discard(self) -> None:
        shutil.rmtree(self.staging_dir, ignore_errors=True)


class _StreamingForm:
    """python-multipart callbacks writing file parts to ``staging_dir``."""

    def __init__(self, staging_dir: Path, file_fields: set[str], limit_bytes: int, max_fields: int,
                 max_field_bytes: int):
        self.staging_dir = staging_dir
        self.file_fields = file_fields
        self.limit_bytes = limit_bytes
        self.max_fields, self.max_field_bytes = max_fields, max_field_bytes
        self.n_fields = 0
        self.total_field_bytes = 0
        self.fields: dict[str, str] = {}
        self.files: list[StagedFile] = []
        self.total_file_bytes = 0
        self._pending: list[tuple[StagedFile, bytes]] = []
        self._pending_bytes = 0
        self._headers: dict[bytes, bytes] = {}
        self._hname = b""
        self._hvalue = b""
        self._field_name = ""
        self._field_buf = bytearray()
        self._file: StagedFile | None = None
        self.error: Exception | None = None

    # ------------------------------------------------------------- callbacks
    def on_part_begin(self) -> None:
        self._headers, self._file, self._field_buf = {}, None, bytearray()

    def on_header_field(self, data: bytes, start: int, end: int) -> None:
        self._hname += data[start:end]

    def on_header_value(self, data: bytes, start: int, end: int) -> None:
        self._hvalue += data[start:end]

    def on_header_end(self) -> None:
        self._headers[self._hname.strip().lower()] = self._hvalue.strip()
        self._hname, self._hvalue = b"", b""

    def on_headers_finished(self) -> None:
        _, opts = parse_options_header(self._headers.get(b"content-disposition", b""))
        name = opts.get(b"name", b"").decode("utf-8", "replace")
        self._field_name = name
        if b"filename" in opts:
            if name not in self.file_fields:
                raise BadRequest(
                    f"Unexpected file field '{name}'. Send one file as 'file', or a pair as 'thigh' and 'shank'."
                )
            if any(f.field == name for f in self.files):
                raise BadRequest(f"The file field '{name}' was sent twice; send each file once.")
            filename = safe_filename(opts[b"filename"].decode("utf-8", "replace"), fallback=name)
            path = self.staging_dir / _role_name(name, filename)
            staged = StagedFile(field=name, filename=filename, path=path)
            staged._fh = open(path, "wb")
            self.files.append(staged)
            self._file = staged
        else:
            self.n_fields += 1
            if self.n_fields > self.max_fields:
                raise FormTooLarge(f"The upload form has more than {self.max_fields} text fields; send the "
                                   "file(s) with only the fields the upload takes (role, motion, format...).")

    def on_part_data(self, data: bytes, start: int, end: int) -> None:
        chunk = data[start:end]
        if self._file is None:
            if len(self._field_buf) + len(chunk) > _MAX_FIELD_BYTES:
                raise BadRequest(f"The form field '{self._field_name[:40]}' is too long.")
            self.total_field_bytes += len(chunk)
            if self.total_field_bytes > self.max_field_bytes:
                raise FormTooLarge(f"The text fields of the upload form are larger than "
                                   f"{self.max_field_bytes // 1024} kB together; they are short settings "
                                   "(role, motion, format...), the recording goes in a file field.")
            self._field_buf.extend(chunk)
            return
        self.total_file_bytes += len(chunk)
        if self.total_file_bytes > self.limit_bytes:
            raise UploadTooLarge(self.limit_bytes)
        self._pending.append((self._file, chunk))
        self._pending_bytes += len(chunk)

    def on_part_end(self) -> None:
        if self._file is None:
            self.fields[self._field_name] = self._field_buf.decode("utf-8", "replace").strip()

    # ---------------------------------------------------------------- writes
    def flush(self) -> None:
        """Write and hash buffered chunks (runs in a worker thread)."""
        pending, self._pending, self._pending_bytes = self._pending, [], 0
        for staged, chunk in pending:
            staged._fh.write(chunk)
            staged._hash.update(chunk)
            staged.size_bytes += len(chunk)

    def close_files(self) -> None:
        for staged in self.files:
            if staged._fh is not None and not staged._fh.closed:
                staged._fh.flush()
                os.fsync(staged._fh.fileno())
                staged._fh.close()


async def receive_multipart(
    headers: Any,
    stream: AsyncIterator[bytes],
    staging_dir: Path,
    *,
    limit_bytes: int,
    file_fields: Iterable[str],
    max_fields: int,
    max_field_bytes: int,
) -> ReceivedForm:
    """Stream a multipart/form-data body to ``staging_dir`` (never into memory).

    Raises UploadTooLarge when the files exceed ``limit_bytes`` (the partial
    files are removed), FormTooLarge when there are more than ``max_fields`` text fields or
    more than ``max_field_bytes`` of them, and BadRequest for a body that is not multipart.
    """
    content_type = headers.get("content-type", "")
    ctype, params = parse_options_header(content_type)
    if ctype != b"multipart/form-data" or b"boundary" not in params:
        raise BadRequest("Send the recording as multipart/form-data (a file upload form), not as "
                         f"'{content_type or 'no content type'}'.")
    declared = headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > limit_bytes + 1024 * 1024:
        raise UploadTooLarge(limit_bytes)
    staging_dir.mkdir(parents=True, exist_ok=False)
    form = _StreamingForm(staging_dir, set(file_fields), limit_bytes, max_fields, max_field_bytes)
    callbacks = {name: getattr(form, name) for name in (
        "on_part_begin", "on_header_field", "on_header_value", "on_header_end",
        "on_headers_finished", "on_part_data", "on_part_end")}
    parser = MultipartParser(params[b"boundary"], callbacks)
    try:
        async for chunk in stream:
            parser.write(chunk)
            if form._pending_bytes >= _FLUSH_BYTES:
                await anyio.to_thread.run_sync(form.flush)
        parser.finalize()
        await anyio.to_thread.run_sync(form.flush)
        await anyio.to_thread.run_sync(form.close_files)
    except BaseException as exc:
        for staged in form.files:
            if staged._fh is not None:
                staged._fh.close()
        shutil.rmtree(staging_dir, ignore_errors=True)
        if isinstance(exc, (BadRequest, FormTooLarge, UploadTooLarge)):
            raise
        if isinstance(exc, Exception) and "multipart" in type(exc).__module__:
            raise BadRequest(f"The upload is not a valid multipart form ({exc}).") from None
        raise
    return ReceivedForm(fields=form.fields, files=form.files, staging_dir=staging_dir)


def sha256_file(path: Path, chunk_bytes: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(chunk_bytes), b""):
            h.update(chunk)
    return h.hexdigest()


def write_atomic(path: Path, write: Callable[[Path], Any], ext: str = "") -> None:
    """``write(tmp)`` into a temporary file of its own beside ``path`` (ending in ``ext``, for numpy's
    savers), then renamed over ``path``: a reader sees the old file or the new one, never half of
    one. The name is unique, so two writers of one result at once (two claims of one job: the
    same numbers) do not rename each other's file away."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{uuid.uuid4().hex[:12]}.tmp{ext}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


class FileStore:
    """Every path under the data directory, and the small file helpers around them."""

    ANGLE = "knee_angle.npy"
    STRIDES = "strides.json"
    RESULT_SETTINGS = "settings.json"  # the method, format and options the stored result was computed with
    BOUT_SIGNALS, BOUTS_AUTO, BOUTS = "bout_signals.npz", "bouts_auto.json", "bouts.json"

    def __init__(self, data_dir: Path):
        self.data_dir = Path(data_dir)

    def clear_staging(self, idle_s: float = 0.0) -> int:
        """Remove what uploads cut short (a killed server) left in ``incoming/``; returns how many.
        Called on start-up, before any request is received. With ``idle_s`` (several processes share the
        folder) only what nobody wrote to for that long: the others may be receiving the rest right now."""
        incoming = self.data_dir / "incoming"
        if not incoming.is_dir():
            return 0
        n, cutoff = 0, time.time() - idle_s
        for entry in incoming.iterdir():
            if idle_s and _last_write(entry) > cutoff:
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                entry.unlink(missing_ok=True)
            n += 1
        return n

    def new_staging_dir(self) -> Path:
        (self.data_dir / "incoming").mkdir(parents=True, exist_ok=True)
        return self.data_dir / "incoming" / uuid.uuid4().hex

    def recording_dir(self, recording_id: int) -> Path:
        return self.data_dir / "recordings" / str(recording_id)

    def input_dir(self, recording_id: int) -> Path:
        return self.recording_dir(recording_id) / "input"

    def input_path(self, recording_id: int, role: str, filename: str) -> Path:
        """Where an input file (role file|thigh|shank) uploaded as ``filename`` is kept."""
        return self.input_dir(recording_id) / _role_name(str(role), filename)

    def live_meta_path(self, recording_id: int) -> Path:
        """What a live session says of the recording it stored (calibration, timing), beside its input."""
        return self.input_dir(recording_id) / "live_meta.json"

    def results_dir(self, recording_id: int) -> Path:
        return self.recording_dir(recording_id) / "results"

    def bout_corrections_path(self, recording_id: int) -> Path:
        """A coach's corrections of the bouts: beside the results, never rewritten by processing."""
        return self.recording_dir(recording_id) / "corrections" / "bouts.json"

    def reference_dir(self, recording_id: int) -> Path:
        return self.recording_dir(recording_id) / "reference"

    def reference_path(self, recording_id: int, number: int, filename: str) -> Path:
        """Where the ``number``-th reference file (from 1) uploaded as ``filename`` is kept."""
        return self.reference_dir(recording_id) / f"{number:03d}__{filename}"

    def video_path(self, recording_id: int, video_id: int, filename: str) -> Path:
        """Where the recording's video ``video_id`` uploaded as ``filename`` is kept."""
        return self.recording_dir(recording_id) / "video" / f"{int(video_id)}__{filename}"

    def remove_recording(self, recording_id: int) -> None:
        """Remove everything kept of a recording (inputs, results, references, videos): it was deleted."""
        shutil.rmtree(self.recording_dir(recording_id), ignore_errors=True)

    def abspath(self, rel_path: str) -> Path:
        return self.data_dir / rel_path

    def relpath(self, path: Path) -> str:
        return Path(path).relative_to(self.data_dir).as_posix()

    def stage_local_file(self, path: Path, field: str) -> ReceivedForm:
        """Copy a file from disk into staging (hashing it), as an upload of ``field`` would."""
        staging = self.new_staging_dir()
        staging.mkdir(parents=True)
        name = safe_filename(Path(path).name, fallback=field)
        staged = StagedFile(field=str(field), filename=name, path=staging / _role_name(field, name))
        with open(path, "rb") as src, open(staged.path, "wb") as dst:
            for chunk in iter(lambda: src.read(1 << 20), b""):
                dst.write(chunk)
                staged._hash.update(chunk)
                staged.size_bytes += len(chunk)
        return ReceivedForm(fields={}, files=[staged], staging_dir=staging)

    def adopt(self, staged: StagedFile, dest: Path) -> Path:
        """Move a staged file to ``dest`` (same filesystem: a rename)."""
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staged.path, dest)
        return dest

    # --------------------------------------------------------------- results
    def save_angle(self, recording_id: int, t_s: np.ndarray, knee_flexion_deg: np.ndarray) -> Path | None:
        path = self.results_dir(recording_id) / self.ANGLE
        if not np.any(np.isfinite(knee_flexion_deg)):  # e.g. a calibration recording: no angle
            path.unlink(missing_ok=True)
            return None
        return self._save_series(path, t_s, knee_flexion_deg)

    def load_angle(self, recording_id: int) -> tuple[np.ndarray, np.ndarray] | None:
        return self._load_series(self.results_dir(recording_id) / self.ANGLE)

    def _method_angle_path(self, recording_id: int, method: str, generation: int) -> Path:
        return self.results_dir(recording_id) / f"knee_angle.{method}.g{int(generation)}.npy"

    def save_method_angle(self, recording_id: int, method: str, generation: int, t_s: np.ndarray,
                          knee_flexion_deg: np.ndarray) -> Path:
        """The angle of the recording's ``generation`` computed with another ``method`` (a comparison)."""
        return self._save_series(self._method_angle_path(recording_id, method, generation), t_s, knee_flexion_deg)

    def load_method_angle(self, recording_id: int, method: str, generation: int
                          ) -> tuple[np.ndarray, np.ndarray] | None:
        return self._load_series(self._method_angle_path(recording_id, method, generation))

    def discard_method_angle(self, recording_id: int, method: str, generation: int) -> None:
        self._method_angle_path(recording_id, method, generation).unlink(missing_ok=True)

    def clear_method_angles(self, recording_id: int) -> None:
        """Forget every per-method comparison (the recording has a new result)."""
        for path in self.results_dir(recording_id).glob("knee_angle.*.g*.npy"):
            path.unlink(missing_ok=True)

    def save_strides(self, recording_id: int, strides: dict[str, Any]) -> None:
        self._save_json(self.results_dir(recording_id) / self.STRIDES, strides)

    def save_result_settings(self, recording_id: int, settings: dict[str, Any]) -> None:
        self._save_json(self.results_dir(recording_id) / self.RESULT_SETTINGS, settings)

    def load_result_settings(self, recording_id: int) -> dict[str, Any] | None:
        path = self.results_dir(recording_id) / self.RESULT_SETTINGS
        return json.loads(path.read_text()) if path.exists() else None

    def load_strides(self, recording_id: int) -> dict[str, Any] | None:
        path = self.results_dir(recording_id) / self.STRIDES
        return json.loads(path.read_text()) if path.exists() else None

    def save_json(self, recording_id: int, name: str, obj: Any) -> None:
        """A small JSON result ``name`` in the recording's results folder (e.g. the impacts found)."""
        self._save_json(self.results_dir(recording_id) / name, obj)

    def load_json(self, recording_id: int, name: str) -> Any | None:
        path = self.results_dir(recording_id) / name
        return json.loads(path.read_text()) if path.exists() else None

    @staticmethod
    def _save_series(path: Path, t_s: np.ndarray, values: np.ndarray) -> Path:
        series = np.vstack([np.asarray(t_s, float), np.asarray(values, float)])
        write_atomic(path, lambda tmp: np.save(tmp, series), ".npy")
        return path

    @staticmethod
    def _load_series(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
        if not path.exists():
            return None
        data = np.load(path)
        return data[0], data[1]

    @staticmethod
    def _save_json(path: Path, obj: Any) -> None:
        write_atomic(path, lambda tmp: tmp.write_text(json.dumps(obj)))
