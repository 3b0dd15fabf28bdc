"""A bilateral session's uploads: which file fields a recording of both legs may have, and the
stored files read back as one :class:`~kneetrack.bilateral.BilateralRecording` (the engine's
readers and clock synchronisation, :mod:`kneetrack.io.bilateral`). No HTTP, no database."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from kneetrack.bilateral import BilateralRecording, aa_of_leg
from kneetrack.columns import BILATERAL_COLUMNS
from kneetrack.errors import InputError
from kneetrack.io.bilateral import load_bilateral, load_bilateral_multi
from kneetrack.io.options import ReadOptions
from kneetrack.jsonsafe import json_safe
from kneetrack.service.errors import BadRequest
from kneetrack.vocab import BILATERAL_FILE_ROLES, FileRole

_FOUR = ", ".join(f"'{r}'" for r in BILATERAL_FILE_ROLES)


def check_bilateral_files(fields: set[str]) -> None:
    """A recording of both legs is one file ('file': a native bilateral CSV, or a file of several
    labelled sensors) or the four sensor files; BadRequest in the coach's words otherwise."""
    four = set(BILATERAL_FILE_ROLES)
    if not fields:
        raise BadRequest(f"No file received. This session is of both legs: send one bilateral recording as 'file', "
                         f"or the four sensor files as {_FOUR}.")
    if fields & {FileRole.THIGH, FileRole.SHANK}:
        raise BadRequest(f"This session is of both legs: send the four sensor files as {_FOUR} (not 'thigh' and "
                         "'shank', which are one leg's pair), or one bilateral recording as 'file'.")
    if FileRole.FILE in fields and fields & four:
        raise BadRequest(f"Send either one bilateral recording ('file') or the four sensor files ({_FOUR}), not both.")
    if FileRole.FILE not in fields and fields != four:
        missing = ", ".join(str(r).replace("_", " ") for r in BILATERAL_FILE_ROLES if r not in fields)
        raise BadRequest(f"Both legs need four sensor files; the {missing} "
                         f"{'file is' if len(four - fields) == 1 else 'files are'} missing.")


def is_bilateral_csv(path: Path, head_bytes: int = 1 << 16) -> bool:
    """Whether a stored file is a native bilateral CSV: its first line (within ``head_bytes``, so a
    large binary logger file is never read whole) holds the 25 column names."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(head_bytes).decode("utf-8-sig", errors="replace")
    except OSError:
        return False
    return set(BILATERAL_COLUMNS) <= {f.strip().strip('"') for f in head.splitlines()[0].split(",")} if head else False


def read_options(fmt: str, reader_options: Mapping[str, Any]) -> ReadOptions:
    """The reading options of a stored recording (its ``side`` is each leg's, set by the reader)."""
    return ReadOptions.from_dict({**dict(reader_options or {}), "format": fmt, "side": "left"})


def load_stored(files: Mapping[FileRole, Path], fmt: str, reader_options: Mapping[str, Any]
                ) -> tuple[BilateralRecording, dict[str, Any]]:
    """The bilateral recording of a stored upload and its conversion report (JSON-safe)."""
    options = read_options(fmt, reader_options)
    single = files.get(FileRole.FILE)
    if single is not None:
        if is_bilateral_csv(single):
            rec, report = load_bilateral({"file": single}, options)
        elif options.columns and "left_thigh" in str(options.columns):
            rec, report = load_bilateral_multi(single, options)
        else:
            raise InputError(
                f"{Path(single).name} is not a recording of both legs. Upload a native bilateral CSV (columns t, "
                "left_thigh_acc_x, ..., right_shank_gyr_z), the four sensor files, or a file of several sensors "
                "with the column mapping left_thigh=A,left_shank=B,right_thigh=C,right_shank=D.")
    else:
        rec, report = load_bilateral({str(r): files[r] for r in BILATERAL_FILE_ROLES}, options)
    return rec, json_safe(report or {})


def one_leg_of_stored(files: Mapping[FileRole, Path], fmt: str, reader_options: Mapping[str, Any], side: str,
                      aa: bool = False) -> tuple[Any, dict[str, Any]] | None:
    """A recording of both legs stored in a session of one leg (a native bilateral CSV uploaded there, or
    the four files of a session whose leg was changed from both): that leg's recording, the leg's own AA
    found in an AA recording (``aa``); None for one leg's files (read as one leg's)."""
    single = files.get(FileRole.FILE)
    four = all(r in files for r in BILATERAL_FILE_ROLES)
    if not four and not (single is not None and is_bilateral_csv(single)):
        return None
    rec, report = load_stored(files, fmt, reader_options)
    leg = rec.leg(side)
    if aa:
        leg = aa_of_leg(rec, side)
    return leg, report | {"side": side, "leg_of_bilateral": True}

