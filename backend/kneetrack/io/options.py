"""How to read a recording: one :class:`ReadOptions`, built once by each door (the command
line from its arguments, the service from a recording's stored ``reader_options``, the
``stream`` command) and given to :func:`kneetrack.io.loaders.load_recording`. No heavy imports:
the command line builds its parser from this module before it knows whether it will read."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from kneetrack.errors import InputError
from kneetrack.vocab import Side

DEFAULT_MAX_GAP_S = 0.1  # longest gap (s) interpolated when putting two sensors on one time base
SYNC_MODES = ("auto", "clock", "xcorr", "start")  # how two files are put on one time base
LONG_GAP_POLICIES = ("error", "longest")  # a gap longer than max_gap_s: refuse, or keep the longest stretch


@dataclass(frozen=True)
class ReadOptions:
    """Reading options (``--format``, ``--columns`` ... of the command line; docs/formats.md).

    * ``format``: a reader's name or alias, or "auto" (detected from the content);
    * ``side``: the measured leg ("left"/"right");
    * ``columns``: the column mapping, ``"t=Time,acc_x=AX,..."`` or ``"thigh=Upper,shank=Lower"`` or a dict;
    * ``acc_unit`` / ``gyr_unit``: units when not the format's ("g", "mg", "m/s2"; "deg/s", "rad/s");
    * ``rate_hz``: the output sampling rate (None: the sensors');
    * ``sync``: how two files are put on one time base ("auto", "clock", "xcorr", "start");
    * ``max_gap_s``: the longest gap interpolated; ``on_long_gap``: "error" or "longest";
    * ``check_names``: refuse files whose names/tags say they are the other segment.
    """

    format: str = "auto"
    side: str = Side.RIGHT.value
    columns: str | Mapping[str, str] | None = None
    acc_unit: str | None = None
    gyr_unit: str | None = None
    rate_hz: float | None = None
    sync: str = "auto"
    max_gap_s: float = DEFAULT_MAX_GAP_S
    on_long_gap: str = "error"
    check_names: bool = True

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> ReadOptions:
        """Options from a JSON-like dict (a recording's stored ``reader_options`` plus its ``format``
        and ``side``); missing keys take their defaults, unknown keys are refused."""
        unknown = sorted(set(values) - set(cls.fields()))
        if unknown:
            raise InputError(f"unknown reader option(s) {', '.join(unknown)}; use {', '.join(cls.fields())}.")
        return cls(**dict(values))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe dict that :meth:`from_dict` turns back into these options."""
        out = dataclasses.asdict(self)
        if isinstance(self.columns, Mapping):
            out["columns"] = dict(self.columns)
        return out

    def replace(self, **changes: Any) -> ReadOptions:
        return dataclasses.replace(self, **changes)
