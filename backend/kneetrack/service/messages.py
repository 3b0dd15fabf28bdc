"""Messages as a coach sees them in the dashboard: the names the files were uploaded as, never the
server's storage paths; the upload form's and the dashboard's words, never command-line flags.

Every message from the core or the readers that reaches a person through the service (a failed
recording, a warning, a refused reference, an error answer, a live session's error) goes through
:func:`coach_message`."""

from __future__ import annotations

import re
from pathlib import Path

from kneetrack.errors import SensorChoiceError

# Longest first: a flag that begins another is replaced after it.
_CLI_TO_FORM = (
    ("kneetrack evaluate --column NAME, or --side", "name that column knee_flexion_deg, or set the session's leg"),
    ("name it: kneetrack evaluate --column NAME", "name it knee_flexion_deg"),
    ("--thigh THIGH_FILE --shank SHANK_FILE", "a thigh + shank pair (form fields 'thigh' and 'shank')"),
    ("--thigh FILE --shank FILE", "a thigh + shank pair (form fields 'thigh' and 'shank')"),
    (" If the names are misleading, pass --no-name-check.",
     " If the names are misleading, rename the files and upload them again."),
    ("--calibration auto", "role continuous"),
    *((f"process again with --side {o} (in the dashboard: the session's leg)",
       f"set the session's leg to {o} and process again") for o in ("left", "right")),
    ("--still-range", "still_range"), ("--aa-range", "aa_range"),
    ("--columns", "the columns option"), ("--acc-unit", "acc_unit"), ("--gyr-unit", "gyr_unit"),
    ("--format", "the format option"), ("--rate", "rate_hz"), ("--max-gap", "max_gap_s"),
    ("--on-long-gap", "on_long_gap"), ("--method", "method"), ("--side", "the session's leg"),
    ("--thigh", "'thigh'"), ("--shank", "'shank'"), ("--still", "a still recording"),
    ("--aa", "an AA recording"),
)
_ANY_FLAG = re.compile(r"(?<![\w-])--([a-z][a-z-]*)")
# an absolute path of two folders or more (a stored file: .../recordings/83/reference/001__g.bin),
# not a URL (https://...) nor a unit (m/s^2): its last part, without the store's "<role>__" prefix
_ABS_PATH = re.compile(r"(?<![\w.:/~-])/(?:[\w.+@-]+/){2,}([\w.+@-]+)")
_STORED_PREFIX = re.compile(r"^(?:\d{3}|[a-z]+)__(?=.)")


def _file_name(match: re.Match) -> str:
    return _STORED_PREFIX.sub("", match.group(1))


def coach_message(message: str, names: dict[Path, str] | None = None) -> str:
    """A core/reader message as the uploader sees it: the uploaded file names (``names``: stored
    path -> name) instead of the server's storage paths (any other absolute path: its file name),
    upload/reprocess options instead of command-line flags."""
    for path, original in (names or {}).items():
        message = message.replace(str(path), original)
    message = _ABS_PATH.sub(_file_name, message)
    for flag, field_name in _CLI_TO_FORM:
        message = message.replace(flag, field_name)
    return _ANY_FLAG.sub(r"\1", message)


def sensor_choice_message(exc: SensorChoiceError) -> str:
    """A file of several sensors, in the upload form's words (it offers the labels in two pickers)."""
    return (f"This file holds {len(exc.sensor_labels)} sensors ({', '.join(exc.sensor_labels)}). Choose which one "
            "was on the thigh and which on the shank, then try again.")
