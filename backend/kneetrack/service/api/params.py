"""Bounded id types for path and query parameters: a database id is a positive signed 64-bit
integer, so anything else answers 422 (never an OverflowError and a 500, never a dropped WebSocket)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Path, Query

MAX_ID = 2**63 - 1

Id = Annotated[int, Path(ge=1, le=MAX_ID)]
"""A path id (``/api/athletes/{athlete_id}``...)."""

IdQuery = Annotated[int | None, Query(ge=1, le=MAX_ID)]
"""An optional id filter in the query string (``?athlete_id=``)."""
