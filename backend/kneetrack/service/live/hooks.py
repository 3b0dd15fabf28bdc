"""What a live session needs from the service: the :class:`Hooks` it calls (from worker
threads) to look a session up and to turn a finished stream into a recording, and the
defaults a standalone live app uses (no database: nothing known, nothing stored)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass
class Hooks:
    """What a live session needs from the service (all called from worker threads).

    ``session_info(session_id)`` -> None for an unknown session, else ``{"side": "left"|"right"|None,
    "calibration": Calibration.to_dict() | None}`` (the session's accepted calibration, if any).
    ``store_recording(session_id, csv_path, role=, motion=, meta=)`` -> recording id or None: turn a
    native CSV written by the live session into a recording row (reviewable like an upload).
    """

    session_info: Callable[[int], dict | None]
    store_recording: Callable[..., int | None]


def _default_info(session_id: int) -> dict:
    return {"side": None, "calibration": None}


def _default_store(session_id: int, csv_path: Path, **kw: Any) -> None:
    return None


DEFAULT_HOOKS = Hooks(_default_info, _default_store)
