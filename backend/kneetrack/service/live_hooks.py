"""What the live package needs from the service (``kneetrack.service.live.hooks.Hooks``):
session lookup and turning a finished live stream into a recording."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from kneetrack.jsonsafe import json_safe
from kneetrack.service.db import session_scope
from kneetrack.service.jobs import JobRunner
from kneetrack.service.live.hooks import Hooks
from kneetrack.service.models import Recording, Session, StoredFile
from kneetrack.service.storage import FileStore, sha256_file
from kneetrack.vocab import FileRole, Role


def live_calibration(stored: dict | None) -> dict | None:
    """A session's stored calibration in the live session's shape: one leg's as it is; both legs'
    (``{"bilateral": true, "left": ..., "right": ...}``, service.bilateral_job) as the live
    ``{"side": "both", "legs": {leg: ...}, "quality": {leg: ...}}`` (service.live.both_calibration)."""
    if not stored or not stored.get("bilateral"):
        return stored
    legs = {leg: stored[leg] for leg in ("left", "right")}
    return {"side": "both", "legs": legs, "quality": {leg: (legs[leg] or {}).get("quality") for leg in legs}}


class ServiceLiveHooks:
    def __init__(self, factory, store: FileStore, jobs: JobRunner):
        self.factory, self.store, self.jobs = factory, store, jobs

    def session_info(self, session_id: int) -> dict | None:
        with session_scope(self.factory) as db:
            s = db.get(Session, session_id)
            if s is None:
                return None
            return {"side": s.side, "calibration": live_calibration(s.calibration)}

    def store_recording(self, session_id: int, csv_path: Path, *, role: str = "trial", motion: str = "live",
                        meta: dict[str, Any] | None = None) -> int | None:
        """Copy a native CSV written by the live session into a new recording and queue it."""
        csv_path = Path(csv_path)
        if role not in Role.values():
            role = Role.TRIAL.value
        with session_scope(self.factory) as db:
            if db.get(Session, session_id) is None:
                return None
            # processed with the calibration exactly as the live estimator used it, so the review shows the
            # angles the coach saw live (offline processing would refine its flexion axes: docs/method.md, item 8)
            rec = Recording(session_id=session_id, role=role, motion=motion or "live", format="native",
                            method="fusion", params={"refine_axes": False}, reader_options={}, warnings=[],
                            status="queued", job_generation=1)
            db.add(rec)
            db.flush()
            dest_dir = self.store.input_dir(rec.id)
            dest_dir.mkdir(parents=True, exist_ok=True)
            dest = self.store.input_path(rec.id, FileRole.FILE, csv_path.name)
            shutil.copyfile(csv_path, dest)
            if meta:
                self.store.live_meta_path(rec.id).write_text(json.dumps(json_safe(meta)))
            db.add(StoredFile(recording_id=rec.id, role="file", name=csv_path.name,
                              rel_path=self.store.relpath(dest), size_bytes=dest.stat().st_size,
                              sha256=sha256_file(dest)))
            rec_id = rec.id
        self.jobs.submit(rec_id)
        return rec_id

    def as_hooks(self):
        return Hooks(session_info=self.session_info, store_recording=self.store_recording)
