"""Bilateral recordings from files: the native bilateral CSV (``t, left_thigh_acc_x, ...,
right_shank_gyr_z``, SI units like the one-leg file) and four per-sensor logger files, all put
on one time base. See docs/formats.md, "Both legs".

Four files: each leg's thigh + shank pair is read and synchronised exactly as a one-leg pair
(:func:`kneetrack.io.loaders.read_recording`: the readers, the device clock or the hinge
constraint, gaps, resampling), so each leg is the recording one-leg processing would see. The
two legs are then put on one time base: by their device clock when the two thighs' clocks are
shared (Xsens Awinda's PacketCounter, synchronised DOTs or NilsPods), otherwise by the turns
both thighs make together (:mod:`kneetrack.io.legs_sync`), and failing those (a treadmill) by
their device times or first samples, with a warning. The right leg is taken on the left's samples (by index when the
grids coincide, as with a shared clock; else interpolated), and both are cut to the time both cover.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from kneetrack.bilateral import LEGS, BilateralRecording
from kneetrack.columns import BILATERAL_ANGLE_COLUMNS, BILATERAL_COLUMNS, leg_columns
from kneetrack.errors import FormatError, InputError
from kneetrack.io.legs_sync import legs_offset_from_turns
from kneetrack.io.native_csv import _read_table, _write_columns
from kneetrack.io.options import ReadOptions
from kneetrack.io.sync import clocks_shared
from kneetrack.jsonsafe import json_safe
from kneetrack.recording import Recording

SENSOR_ROLES = ("left_thigh", "left_shank", "right_thigh", "right_shank")
FILE_ROLE = "file"


# ------------------------------------------------------------------ the native bilateral CSV
def is_bilateral_csv(path: str | Path) -> bool:
    """Whether the file's first line holds all 25 names of the bilateral CSV."""
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as fh:
            first = fh.readline()
    except OSError:
        return False
    return set(BILATERAL_COLUMNS) <= {f.strip().strip('"') for f in first.split(",")}


def read_bilateral_csv(path: str | Path) -> BilateralRecording:
    """Read a native bilateral CSV into a validated :class:`BilateralRecording`."""
    import pandas as pd

    path = Path(path)
    df = _read_table(path)
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in BILATERAL_COLUMNS if c not in df.columns]
    if missing:
        shown = ", ".join(missing[:6]) + (f" and {len(missing) - 6} more" if len(missing) > 6 else "")
        raise FormatError(
            f"missing column(s) {shown}. A native bilateral kneetrack CSV has the columns t, then "
            "left_thigh_acc_x..z, left_thigh_gyr_x..z, left_shank_acc_x..z, left_shank_gyr_x..z and the same "
            "for right_ (docs/formats.md); a one-leg file is processed with --side left or right.", source=str(path))
    if len(df) == 0:
        raise FormatError("the file has a header but no samples.", source=str(path))
    bad = [c for c in BILATERAL_COLUMNS if not pd.api.types.is_numeric_dtype(df[c])]
    if bad:
        col = bad[0]
        wrong = pd.to_numeric(df[col], errors="coerce").isna() & df[col].notna()
        line = int(np.argmax(wrong.to_numpy())) + 2 if wrong.any() else "?"
        raise FormatError(f"column {col} is not numeric (line {line}).", source=str(path))
    t = df["t"].to_numpy(np.float64)
    sensors = {}
    for leg in LEGS:
        cols = leg_columns(leg)
        block = df[cols].to_numpy(np.float64)
        sensors[f"{leg}_thigh"] = (block[:, 0:3], block[:, 3:6])
        sensors[f"{leg}_shank"] = (block[:, 6:9], block[:, 9:12])
    return BilateralRecording.from_arrays(t, sensors, {"source": str(path), "format": "native_bilateral"})


def write_bilateral_csv(rec: BilateralRecording, path: str | Path) -> None:
    """Write ``rec`` as a native bilateral CSV, every value exactly."""
    data = [rec.t_s]
    for leg in LEGS:
        r = rec.leg(leg)
        data += [*r.thigh_acc_m_s2.T, *r.thigh_gyr_rad_s.T, *r.shank_acc_m_s2.T, *r.shank_gyr_rad_s.T]
    _write_columns(list(BILATERAL_COLUMNS), [np.ascontiguousarray(c, dtype=np.float64) for c in data], path)


def write_bilateral_angle_csv(t_s: np.ndarray, left_deg: np.ndarray, right_deg: np.ndarray, path: str | Path) -> None:
    """Write ``t,knee_flexion_left_deg,knee_flexion_right_deg`` (t to 1 us, angles to 1e-6 deg)."""
    cols = [np.ascontiguousarray(np.round(np.asarray(v, dtype=np.float64), 6)) for v in (t_s, left_deg, right_deg)]
    _write_columns(list(BILATERAL_ANGLE_COLUMNS), cols, path)


def read_bilateral_angle_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a ``t,knee_flexion_left_deg,knee_flexion_right_deg`` CSV (an estimate or a truth)."""
    df = _read_table(Path(path))
    df.columns = [str(c).strip() for c in df.columns]
    if not set(BILATERAL_ANGLE_COLUMNS) <= set(df.columns):
        raise FormatError(f"expected columns {','.join(BILATERAL_ANGLE_COLUMNS)}, found {','.join(df.columns)}.",
                          source=str(path))
    return tuple(df[c].to_numpy(np.float64) for c in BILATERAL_ANGLE_COLUMNS)  # type: ignore[return-value]


# ------------------------------------------------------------------ four sensor files
def load_bilateral(files: Mapping[str, str | Path], options: ReadOptions | None = None
                   ) -> tuple[BilateralRecording, dict]:
    """A bilateral recording and its JSON-safe conversion report, from ``{"file": PATH}`` (a native
    bilateral CSV) or the four sensor files ``{"left_thigh": A, "left_shank": B, "right_thigh": C,
    "right_shank": D}`` read with ``options`` (their ``side`` is ignored: each pair is its leg)."""
    unknown = sorted(set(files) - {FILE_ROLE, *SENSOR_ROLES})
    if unknown:
        raise InputError(f"unknown input file role(s) {', '.join(unknown)}; use file, or {', '.join(SENSOR_ROLES)}.")
    given = {k: v for k, v in files.items() if v is not None}
    if FILE_ROLE in given:
        if len(given) > 1:
            raise InputError("give either one bilateral recording file or the four sensor files "
                             "(--left-thigh --left-shank --right-thigh --right-shank), not both.")
        rec = read_bilateral_csv(given[FILE_ROLE])
        return rec, json_safe({"format": "native_bilateral", "source": str(given[FILE_ROLE]), "side": "both",
                               "n_samples": len(rec), "rate_hz": rec.sampling_rate_hz,
                               "duration_s": rec.duration_s, "warnings": []})
    missing = [r for r in SENSOR_ROLES if r not in given]
    if missing:
        flags = ", ".join("--" + r.replace("_", "-") for r in missing)
        raise InputError(f"both legs need four sensor files (--left-thigh --left-shank --right-thigh --right-shank); "
                         f"{flags} {'is' if len(missing) == 1 else 'are'} missing.")
    paths = [Path(given[r]).resolve() for r in SENSOR_ROLES]
    if len(set(paths)) < 4:
        raise InputError("two of the four sensor files are the same file; give each sensor's own export.")
    from kneetrack.io.loaders import load_recording

    o = options or ReadOptions()
    legs: dict[str, tuple[Recording, dict]] = {}
    for leg in LEGS:
        legs[leg] = load_recording({"thigh": given[f"{leg}_thigh"], "shank": given[f"{leg}_shank"]},
                                   o.replace(side=leg))
    legs = _at_one_rate(legs, o, lambda leg, opts: load_recording(
        {"thigh": given[f"{leg}_thigh"], "shank": given[f"{leg}_shank"]}, opts))
    return _join_legs(legs, o.sync)


def _at_one_rate(legs: dict[str, tuple[Recording, dict]], o: ReadOptions, load) -> dict[str, tuple[Recording, dict]]:
    """Legs read at different rates (no ``rate_hz`` asked): the slower leg read again at the faster
    leg's rate, so the right leg is never thinned out onto a coarser left grid."""
    rates = {leg: legs[leg][0].sampling_rate_hz for leg in LEGS}
    if o.rate_hz is not None or abs(rates["left"] - rates["right"]) <= 1e-6 * max(rates.values()):
        return legs
    slow = min(rates, key=rates.get)  # type: ignore[arg-type]
    fast_rate = float(legs["left" if slow == "right" else "right"][1]["rate_hz"])
    return dict(legs, **{slow: load(slow, o.replace(side=slow, rate_hz=fast_rate))})


def split_leg_columns(columns: str | Mapping[str, str] | None) -> tuple[dict[str, str], dict[str, str]]:
    """The four sensor labels (``left_thigh=A,...``) of a column mapping, and the rest of it."""
    if columns is None:
        return {}, {}
    items = dict(columns) if isinstance(columns, Mapping) else dict(
        (part.split("=", 1)[0].strip(), part.split("=", 1)[1].strip()) for part in str(columns).split(",")
        if "=" in part)
    legs = {k: items.pop(k) for k in SENSOR_ROLES if k in items}
    return legs, items


def load_bilateral_multi(path: str | Path, options: ReadOptions) -> tuple[BilateralRecording, dict]:
    """Both legs from one file of several labelled sensors (APDM, a multi-sensor generic or .sto
    table), named by ``options.columns = "left_thigh=A,left_shank=B,right_thigh=C,right_shank=D"``
    (other mapping keys apply to every sensor). Each leg is read as a one-leg pair of that file."""
    from kneetrack.io.loaders import load_recording

    labels, rest = split_leg_columns(options.columns)
    missing = [r for r in SENSOR_ROLES if r not in labels]
    if missing:
        raise InputError(f"a file of several sensors needs the label of each: --columns "
                         f"left_thigh=A,left_shank=B,right_thigh=C,right_shank=D ({', '.join(missing)} missing).")
    legs = {}
    for leg in LEGS:
        mapping = dict(rest, thigh=labels[f"{leg}_thigh"], shank=labels[f"{leg}_shank"])
        legs[leg] = load_recording({"file": path}, options.replace(side=leg, columns=mapping))

    def again(leg: str, opts: ReadOptions) -> tuple[Recording, dict]:
        return load_recording({"file": path}, opts.replace(columns=dict(rest, thigh=labels[f"{leg}_thigh"],
                                                                         shank=labels[f"{leg}_shank"])))
    return _join_legs(_at_one_rate(legs, options, again), options.sync)


def _clock_view(report: dict) -> SimpleNamespace:
    """What :func:`kneetrack.io.sync.clocks_shared` looks at, from a leg's conversion report."""
    thigh = report["inputs"]["thigh"]
    return SimpleNamespace(meta={"clock": thigh.get("clock") or {}, "source": thigh.get("source")},
                           t_s=np.array([thigh["t_first_s"], thigh["t_last_s"]]))


def _join_legs(legs: dict[str, tuple[Recording, dict]], sync: str) -> tuple[BilateralRecording, dict]:
    (left, rep_l), (right, rep_r) = legs["left"], legs["right"]
    warnings = [f"{leg} leg: {w}" for leg in LEGS for w in legs[leg][1].get("warnings") or []]
    shared, why = clocks_shared(_clock_view(rep_l), _clock_view(rep_r))
    t0_l, t0_r = float(rep_l.get("t0_device_s") or 0.0), float(rep_r.get("t0_device_s") or 0.0)
    turns = None
    if sync == "clock" or (sync == "auto" and shared):
        method, offset = "device_clock", t0_r - t0_l  # the right leg's first sample on the left's time
    elif sync == "start":
        method, offset = "aligned_starts", 0.0
    else:  # no shared clock (or --sync xcorr): the turns both thighs make together
        same_kind = (_clock_view(rep_l).meta["clock"].get("kind") == _clock_view(rep_r).meta["clock"].get("kind"))
        base = t0_r - t0_l if same_kind else 0.0  # comparable device times, or the files' starts
        turns = legs_offset_from_turns(left.t_s, left.thigh_acc_m_s2, left.thigh_gyr_rad_s, right.t_s + base,
                                       right.thigh_acc_m_s2, right.thigh_gyr_rad_s)
        if turns["ok"]:
            method, offset = "heading_turns", base + turns["offset_s"]
        else:
            method, offset = ("device_times" if same_kind else "aligned_starts"), base
            warnings.append(
                f"the two legs' sensors do not share a clock ({why}) and {turns['reason']}; the legs were aligned "
                f"by {'their device times' if same_kind else 'their first samples'}, which is only right if all four "
                "loggers started together. Each knee's angle is unaffected, but the pairing of left and right "
                "strides may be off: use sensors on one clock (e.g. one Awinda station or synchronised DOTs), or "
                "walk a turn (a figure of eight, walking there and back) in the recording.")
    t_right = right.t_s + offset
    lo, hi = max(left.t_s[0], t_right[0]), min(left.t_s[-1], t_right[-1])
    if hi - lo <= 0:
        raise FormatError("the left and right legs' files do not overlap in time; were they recorded in the same "
                          "session?", source=str(right.meta.get("source")))
    keep = (left.t_s >= lo - 1e-9) & (left.t_s <= hi + 1e-9)
    left_c = left.take(keep)
    k = np.rint((left_c.t_s - offset - right.t_s[0]) * right.sampling_rate_hz).astype(int)
    by_index = (abs(left.sampling_rate_hz - right.sampling_rate_hz) < 1e-6 * left.sampling_rate_hz
                and k.min() >= 0 and k.max() < len(right)
                and np.allclose(right.t_s[np.clip(k, 0, len(right) - 1)] + offset, left_c.t_s, atol=1e-6))
    if by_index:  # the same samples, stamped with the left leg's times (equal to within 1 us)
        def at(x: np.ndarray) -> np.ndarray:
            return x[k]
    else:
        def at(x: np.ndarray) -> np.ndarray:
            return np.column_stack([np.interp(left_c.t_s, t_right, x[:, j]) for j in range(3)])
    right_c = Recording(left_c.t_s, at(right.thigh_acc_m_s2), at(right.thigh_gyr_rad_s),
                        at(right.shank_acc_m_s2), at(right.shank_gyr_rad_s), side="right",
                        meta=right.meta, check_units=False)
    t0 = float(left_c.t_s[0])
    left_c = _shifted(left_c, t0)
    right_c = _shifted(right_c, t0)
    report = {
        "format": rep_l.get("format") if rep_l.get("format") == rep_r.get("format") else
        f"{rep_l.get('format')}+{rep_r.get('format')}",
        "side": "both",
        "legs": {"left": rep_l, "right": rep_r},
        "legs_sync": {"method": method, "clock_shared": shared, "clock_reason": why, "turns": turns,
                      "right_offset_s": float(offset), "right_on_left_samples": "by index" if by_index else "interpolated",
                      "trimmed_start_s": t0},
        "n_samples": len(left_c), "rate_hz": left_c.sampling_rate_hz,
        "duration_s": left_c.duration_s, "warnings": warnings,
    }
    meta = {"source": left.meta.get("source"), "format": report["format"], "conversion": report}
    return BilateralRecording(left_c, right_c, meta), json_safe(report)


def _shifted(rec: Recording, t0: float) -> Recording:
    return Recording(rec.t_s - t0, rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2,
                     rec.shank_gyr_rad_s, side=rec.side, meta=rec.meta, check_units=False)


def bilateral_files(file: str | None, sensors: Mapping[str, str | None]) -> dict[str, Any]:
    """``{"file": F}`` or the four sensor roles, for :func:`load_bilateral` (InputError when mixed)."""
    given = {r: v for r, v in sensors.items() if v}
    if file and given:
        raise InputError("give either one bilateral recording file or the four sensor files, not both.")
    if not file and not given:
        raise InputError("no input: give a bilateral recording (TRIAL.csv) or the four sensor files "
                         "--left-thigh A --left-shank B --right-thigh C --right-shank D.")
    return {FILE_ROLE: file} if file else dict(given)
