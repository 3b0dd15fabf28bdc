"""A live session's persistent state as one value: :class:`LiveState`, what ``state.json``
in the session's directory holds (same file format as before: one JSON object of these
fields). Everything else a session holds is rebuilt from the raw stream or is transient,
so a session can be closed in one process and reopened from its directory in another."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, fields
from typing import Any

from kneetrack.jsonsafe import json_safe
from kneetrack.service.live.store import StreamStore
from kneetrack.vocab import Phase


class CalibrationStatus(str, enum.Enum):
    """Where the session's calibration stands: none yet, waiting for the coach's review, accepted."""
    NONE = "none"
    REVIEW = "review"
    ACCEPTED = "accepted"

    def __str__(self) -> str:
        return self.value


@dataclass
class LiveState:
    """What a live session persists (``state.json``); field order is the file's key order."""

    meta: dict | None = None  # hello of the stream (rate, side, devices, units)
    phase: Phase = Phase.IDLE
    calibration: dict | None = None  # Calibration.to_dict(), JSON-safe
    calibration_status: CalibrationStatus = CalibrationStatus.NONE
    recording_ids: list[int | None] = field(default_factory=list)
    segment_index: int = 0  # the next stored stream's number (live-000.csv, ...)
    gaps: list[dict] = field(default_factory=list)  # declared gaps of the current segment
    windows: dict = field(default_factory=dict)  # phase -> [t0_s, t1_s] (still, aa)
    last_seq: int | None = None  # the sequencer's acked seq when saved
    rejected: int = 0  # packets refused (time going backwards)
    message: str = ""
    live_from_sample: int = 0  # the first sample of the live (or motion calibration) stretch

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe dict (the vocabularies as their words)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["phase"], out["calibration_status"] = self.phase.value, self.calibration_status.value
        return json_safe(out)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LiveState:
        """The state :meth:`to_dict` gave (missing keys take their defaults: an empty dict is a new session)."""
        return cls(
            meta=d.get("meta"),
            phase=Phase(d.get("phase", Phase.IDLE)),
            calibration=d.get("calibration"),
            calibration_status=CalibrationStatus(d.get("calibration_status", CalibrationStatus.NONE)),
            recording_ids=list(d.get("recording_ids", [])),
            segment_index=d.get("segment_index", 0),
            gaps=list(d.get("gaps", [])),
            windows=dict(d.get("windows", {})),
            last_seq=d.get("last_seq"),
            rejected=d.get("rejected", 0),
            message=d.get("message", ""),
            live_from_sample=int(d.get("live_from_sample", 0)),
        )

    @classmethod
    def load(cls, store: StreamStore) -> LiveState:
        """The state saved in the store's directory (a new state if there is none)."""
        return cls.from_dict(store.load_state())

    def save(self, store: StreamStore) -> None:
        """Queue the write of ``state.json`` (in call order, on the store's writer thread)."""
        store.save_state_async(self.to_dict())
