"""What an upload form or a reprocess request may say about reading and processing a recording:
``reader_options`` (the readers' options, kneetrack.io.options.ReadOptions) and ``params`` (the
segments of a continuous recording), checked before anything is stored or queued, with messages
in the words of the form (``acc_unit``, not ``--acc-unit``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from kneetrack.errors import InputError
from kneetrack.io.options import LONG_GAP_POLICIES, SYNC_MODES, ReadOptions
from kneetrack.service.errors import BadRequest, Unprocessable
from kneetrack.units import ACC_UNITS, GYR_UNITS, normalise_unit
from kneetrack.vocab import Role

# what a form may set: ReadOptions less what the recording itself says (format, side) and check_names
READER_OPTION_FIELDS = tuple(f for f in ReadOptions.fields() if f not in ("format", "side", "check_names"))
PARAM_FIELDS = ("still_range", "aa_range")
_CHOICES = {"sync": SYNC_MODES, "on_long_gap": LONG_GAP_POLICIES}
_UNITS = {"acc_unit": (ACC_UNITS, "an accelerometer"), "gyr_unit": (GYR_UNITS, "a gyroscope")}
_POSITIVE = ("rate_hz", "max_gap_s")


def check_unit(key: str, value: str) -> str:
    """``value`` if it spells a unit of ``key`` (acc_unit, gyr_unit); a BadRequest listing them otherwise."""
    table, kind = _UNITS[key]
    try:
        normalise_unit(value, table, kind, "")
    except InputError:
        raise BadRequest(f"{key}: '{str(value)[:40]}' is not {kind} unit kneetrack knows; use one of "
                         f"{', '.join(sorted(set(table)))}.") from None
    return value


def validate_reader_options(raw: Mapping[str, Any]) -> dict[str, Any]:
    """The reader options of ``raw`` (empty values dropped), typed and checked."""
    unknown = sorted(set(raw) - set(READER_OPTION_FIELDS))
    if unknown:
        raise BadRequest(f"Unknown reader option(s) {', '.join(str(k)[:40] for k in unknown[:10])}; "
                         f"use {', '.join(READER_OPTION_FIELDS)}.")
    out: dict[str, Any] = {}
    for key in READER_OPTION_FIELDS:
        value = raw.get(key)
        if value is None or value == "":
            continue
        if key in _POSITIVE:
            out[key] = _positive_number(key, value)
        elif key == "columns":
            if not (isinstance(value, str) or (isinstance(value, Mapping) and all(
                    isinstance(k, str) and isinstance(v, str) for k, v in value.items()))):
                raise BadRequest("columns must be a column mapping like 't=Time,acc_x=AX,...'.")
            out[key] = value
        elif not isinstance(value, str):
            raise BadRequest(f"{key} must be text, got {type(value).__name__}.")
        elif key in _UNITS:
            out[key] = check_unit(key, value)
        else:
            if value not in _CHOICES[key]:
                raise BadRequest(f"{key} must be one of {', '.join(_CHOICES[key])}, got '{value[:40]}'.")
            out[key] = value
    return out


def _positive_number(key: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise BadRequest(f"{key} must be a number, got '{str(value)[:40]}'.") from None
    if isinstance(value, bool) or not math.isfinite(number) or number <= 0:
        raise BadRequest(f"{key} must be a positive number, got '{str(value)[:40]}'.")
    return number


def parse_range(name: str, value: Any) -> list[float]:
    """'A:B' (seconds), or [A, B], -> [A, B]."""
    try:
        if isinstance(value, str):
            a, b = (float(x) for x in value.split(":"))
        else:
            a, b = (float(x) for x in value)
    except (TypeError, ValueError):
        raise BadRequest(f"{name} must look like 12.5:22.5 (start and end in seconds), got "
                         f"'{str(value)[:40]}'.") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise BadRequest(f"{name}: the start and the end must be finite numbers of seconds.")
    if not b > a:
        raise BadRequest(f"{name}: the end ({b:g} s) must come after the start ({a:g} s).")
    return [a, b]


def validate_params(raw: Mapping[str, Any], role: Role) -> dict[str, Any]:
    """The processing parameters of ``raw``: the still/AA segments of a continuous recording.
    Unknown keys are refused (422), not ignored."""
    unknown = sorted(set(raw) - set(PARAM_FIELDS))
    if unknown:
        raise Unprocessable(f"Unknown parameter(s) {', '.join(str(k)[:40] for k in unknown[:10])}; "
                            f"the parameters are {', '.join(PARAM_FIELDS)}.")
    params: dict[str, Any] = {}
    for key in PARAM_FIELDS:
        if raw.get(key) in (None, ""):
            continue
        if role != Role.CONTINUOUS:
            raise BadRequest(f"{key} marks a segment inside a continuous recording; use it with role 'continuous'.")
        params[key] = parse_range(key, raw[key])
    return params
