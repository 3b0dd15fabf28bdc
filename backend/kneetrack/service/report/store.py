"""Where a session's report is kept: ``<data_dir>/reports/session-<id>/`` holds ``<fingerprint>.pdf``
(the report of the session as it was when the fingerprint was taken) and ``state.json`` (the job for
the newest fingerprint asked for: queued, done or failed, with the reason). Files, not rows: the web
process and ``kneetrack worker`` processes share the data folder, and no migration is needed."""

from __future__ import annotations

import json
import os
import shutil
import time
import uuid
from pathlib import Path
from typing import Any


class ReportStore:
    def __init__(self, data_dir: Path):
        self.root = Path(data_dir) / "reports"

    def folder(self, session_id: int) -> Path:
        return self.root / f"session-{int(session_id)}"

    def pdf_path(self, session_id: int, fingerprint: str) -> Path:
        return self.folder(session_id) / f"{fingerprint}.pdf"

    def ready(self, session_id: int, fingerprint: str) -> Path | None:
        path = self.pdf_path(session_id, fingerprint)
        return path if path.is_file() else None

    def state(self, session_id: int) -> dict[str, Any] | None:
        try:
            return json.loads((self.folder(session_id) / "state.json").read_text())
        except (OSError, ValueError):
            return None

    def set_state(self, session_id: int, fingerprint: str, status: str, error: str | None = None) -> None:
        self._write(self.folder(session_id) / "state.json", json.dumps(
            {"fingerprint": fingerprint, "status": status, "error": error, "at": time.time()}).encode())

    def save_pdf(self, session_id: int, fingerprint: str, pdf: bytes) -> Path:
        """Keep ``pdf`` as the report of ``fingerprint``; older reports of the session go."""
        path = self.pdf_path(session_id, fingerprint)
        self._write(path, pdf)
        for old in self.folder(session_id).glob("*.pdf"):
            if old != path:
                old.unlink(missing_ok=True)
        return path

    def remove_session(self, session_id: int) -> None:
        shutil.rmtree(self.folder(session_id), ignore_errors=True)

    @staticmethod
    def _write(path: Path, data: bytes) -> None:
        """Written whole or not at all (another process may read it at any moment)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)
