"""Reference knee angles from motion capture, for scoring an estimate (``kneetrack evaluate``,
a recording's reference in the service).

Read: kneetrack's own ``t,knee_flexion_deg`` CSV; any CSV with a time column (``t``, ``time``,
``t_s``, ``time_s``) and an angle column in degrees, named, or the one with "knee" and "flex"
in its name (the leg's, when there is one per leg); OpenSim motion files (``.mot``,
``.sto``: a header ending in ``endheader``, a ``time`` column, ``knee_angle_r`` /
``knee_angle_l``, in degrees or, with ``inDegrees=no``, radians). Which knee column: the one
named, else the leg's (``side``), else the only one. The sign stays as written: some OpenSim
models count knee flexion negative, and the comparison says so when it sees it.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io import _text

TIME_COLUMNS = ("t", "time", "t_s", "time_s")
OPENSIM_KNEE = {"right": "knee_angle_r", "left": "knee_angle_l"}


def read_reference(path: str | Path, *, column: str | None = None, side: str | None = None
                   ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """(t in s, knee angle in deg, what was read: format, column, unit). Rows with a missing
    value are dropped (the comparison treats them as gaps); time must increase."""
    src = str(path)
    text = _text.decode_text(_text.read_bytes(path, "a reference angle (t,knee_flexion_deg)"), src)
    lines = text.splitlines()
    end = next((i for i, ln in enumerate(lines[:200]) if ln.strip().lower() == "endheader"), None)
    if end is not None:
        header_idx = next((i for i in range(end + 1, len(lines)) if lines[i].strip()), None)
        if header_idx is None:
            raise FormatError("the OpenSim file has a header but no column line or data; it is truncated.", source=src)
        table = _text.parse_table(text, src, header_idx, "\t")
        pre = _text.preamble_values([ln.replace("=", ":", 1) for ln in lines[:end]])
        fmt = "opensim"
        knee = [c for c in table.columns if c.lower().startswith("knee_angle")]
        name = column or (OPENSIM_KNEE[side] if side in OPENSIM_KNEE and OPENSIM_KNEE[side] in table.columns else None)
        if name is None:
            if len(knee) != 1:
                raise FormatError(
                    f"this OpenSim file holds {', '.join(knee) if knee else 'no knee_angle column'}; say which "
                    "column is the knee angle (kneetrack evaluate --column NAME, or --side).", source=src)
            name = knee[0]
        radians = pre.get("indegrees", "yes").strip().lower() == "no"
    else:
        delim = _text.guess_delimiter(lines[0], lines[1:21]) if lines else ","
        table = _text.parse_table(text, src, 0, delim)
        fmt = "csv"
        name = column or ("knee_flexion_deg" if "knee_flexion_deg" in table.columns else _knee_column(table.columns, side))
        radians = False
    if name not in table.columns:
        raise FormatError(f"no column {name!r}; the file has {', '.join(table.columns)}. Rename the knee angle's "
                          "column to knee_flexion_deg (degrees), or name it: kneetrack evaluate --column NAME.",
                          source=src)
    t_name = next((c for c in table.columns if c.strip().lower() in TIME_COLUMNS), None)
    if t_name is None:
        raise FormatError(f"no time column ({', '.join(TIME_COLUMNS)}, seconds); the file has "
                          f"{', '.join(table.columns)}.", source=src)
    t, angle = table.numeric(t_name), table.numeric(name)
    ok = np.isfinite(t) & np.isfinite(angle)
    if ok.sum() < 2:
        raise FormatError(f"fewer than 2 numeric rows of {t_name},{name}.", source=src)
    t, angle = t[ok], angle[ok]
    if (np.diff(t) <= 0).any():
        raise FormatError(f"the time column {t_name!r} is not strictly increasing; sort the rows.", source=src)
    if radians:
        angle = np.degrees(angle)
    return t, angle, {"format": fmt, "column": name, "unit": "rad" if radians else "deg",
                      "rows_without_value": int((~ok).sum())}


def _knee_column(columns: list[str], side: str | None) -> str:
    """The one column named like a knee flexion angle ("knee" and "flex" in it, e.g.
    RKneeFlexion, knee_flex_l; else Plug-in Gait's LKneeAngles X), the leg's when there is one per
    leg; else knee_flexion_deg (absent: the caller says what the file has)."""
    knee = [c for c in columns if "knee" in c.lower() and "flex" in c.lower()]
    if not knee:  # Plug-in Gait (Vicon Nexus): KneeAngles X is flexion, positive in flexion
        knee = [c for c in columns if re.fullmatch(r"[lr]?kneeangles?[\W_]*x", c.strip().lower())]
    if len(knee) > 1 and side in ("left", "right"):
        first = side[0]
        mine = [c for c in knee if side in c.lower() or c.lower().startswith(first)
                or c.lower().removesuffix("_deg").endswith(("_" + first, "." + first))]
        knee = mine if len(mine) == 1 else knee
    return knee[0] if len(knee) == 1 else "knee_flexion_deg"
