"""Public entry points of the readers: detect a file's format from its content,
read one sensor into a :class:`SensorStream`, or read a whole thigh + shank
:class:`~kneetrack.recording.Recording` (one file, or a pair synchronised by
:mod:`kneetrack.io.sync`) together with a JSON-safe conversion report
(:func:`load_recording` with :class:`ReadOptions`, or :func:`read_recording` with keywords).

No format is named here: each is a :class:`~kneetrack.io.reader.Reader` found through
:mod:`kneetrack.io.registry`."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from kneetrack.errors import FormatError, InputError
from kneetrack.io import registry
from kneetrack.io._text import norm_name
from kneetrack.io.cut_end import cut_end_warning, cut_in_notes
from kneetrack.io.generic import for_segment, parse_columns
from kneetrack.io.options import DEFAULT_MAX_GAP_S, ReadOptions
from kneetrack.io.reader import RAW_DATA_HINT, Files, SensorRequest
from kneetrack.io.registry import detect_format
from kneetrack.io.stream import SensorStream
from kneetrack.io.sync import synchronise
from kneetrack.io.timing import at_sample_times, declared_timing, with_timing
from kneetrack.io.xsens import REBUILT_NOTE
from kneetrack.jsonsafe import json_safe
from kneetrack.recording import Recording, check_acc_units, check_gyr_units
from kneetrack.units import ACC_UNITS, GYR_UNITS, normalise_unit
from kneetrack.vocab import LEGS, FileRole, Side

__all__ = ["SensorStream", "ReadOptions", "detect_format", "read_sensor_file", "read_recording", "load_recording"]


def check_declared_units(acc_unit: str | None, gyr_unit: str | None) -> None:
    """Refuse a declared unit kneetrack does not know, whatever the reader (a reader whose files
    state their units refuses any declared one)."""
    for flag, unit, table, kind in (("--acc-unit", acc_unit, ACC_UNITS, "accelerometer"),
                                    ("--gyr-unit", gyr_unit, GYR_UNITS, "gyroscope")):
        if unit is not None:
            try:
                normalise_unit(unit, table, kind, "")
            except FormatError as exc:
                raise InputError(f"{flag}: {exc}") from None


# ------------------------------------------------------------------ one sensor
def read_sensor_file(
    path: str | Path,
    format: str = "auto",
    *,
    columns: str | Mapping[str, str] | None = None,
    acc_unit: str | None = None,
    gyr_unit: str | None = None,
    sensor: str | None = None,
    segment: str | None = None,
) -> SensorStream:
    """Read one IMU from ``path``.

    ``sensor`` picks a sensor (label or id) in a multi-sensor file (APDM, .sto); ``segment``
    ("thigh"/"shank") picks one segment of a native CSV or of a generic file mapped with
    ``thigh_acc_x=...`` keys.
    """
    check_declared_units(acc_unit, gyr_unit)
    fmt = registry.canonical_format(format)
    if fmt == "auto":
        fmt = detect_format(path)
    mapping = parse_columns(columns)
    sensor = sensor or mapping.get("sensor") or (mapping.get(segment) if segment else None)
    request = SensorRequest(mapping, acc_unit=acc_unit, gyr_unit=gyr_unit, sensor=sensor, segment=segment)
    return registry.get(fmt).read(Path(path), request)


# ------------------------------------------------------------------ a recording
def load_recording(files: Mapping[str, str | Path], options: ReadOptions | None = None) -> tuple[Recording, dict]:
    """A thigh + shank recording and its JSON-safe conversion report, from its files and
    :class:`~kneetrack.io.options.ReadOptions` (the door the command line, the service and the
    ``stream`` command share). ``files`` is ``{"file": PATH}`` (one file holding both sensors) or
    ``{"thigh": A, "shank": B}`` (the keys of :class:`~kneetrack.vocab.FileRole`)."""
    unknown = sorted(set(files) - set(FileRole.values()))
    if unknown:
        raise InputError(f"unknown input file role(s) {', '.join(unknown)}; use {', '.join(FileRole.values())}.")
    o = options or ReadOptions()
    return read_recording(
        files.get(FileRole.FILE), thigh=files.get(FileRole.THIGH), shank=files.get(FileRole.SHANK),
        format=o.format, side=o.side, columns=o.columns, acc_unit=o.acc_unit, gyr_unit=o.gyr_unit,
        rate_hz=o.rate_hz, sync=o.sync, max_gap_s=o.max_gap_s, on_long_gap=o.on_long_gap, check_names=o.check_names,
    )


def read_recording(
    path: str | Path | None = None,
    *,
    thigh: str | Path | None = None,
    shank: str | Path | None = None,
    format: str = "auto",
    side: str = "right",
    columns: str | Mapping[str, str] | None = None,
    acc_unit: str | None = None,
    gyr_unit: str | None = None,
    rate_hz: float | None = None,
    sync: str = "auto",
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    on_long_gap: str = "error",
    check_names: bool = True,
) -> tuple[Recording, dict]:
    """Read a thigh + shank recording; returns it and a JSON-safe conversion report.

    Give either ``path`` (a native CSV, a multi-sensor file with ``columns="thigh=A,shank=B"``, or a
    generic CSV mapped with ``thigh_acc_x=...`` keys) or ``thigh`` and ``shank`` (one file per sensor;
    both may be the same multi-sensor file). See docs/formats.md.
    """
    if side not in LEGS:
        hint = (" Both legs' four sensors are read together as a bilateral recording, not as one leg's pair."
                if side == Side.BOTH else "")
        raise InputError(f"side must be 'left' or 'right', got {side!r}.{hint}")
    check_declared_units(acc_unit, gyr_unit)
    mapping = parse_columns(columns)
    if path is not None and (thigh is not None or shank is not None):
        raise InputError("give either one recording file or a --thigh/--shank pair, not both.")
    if path is None and (thigh is None or shank is None):
        missing = "--shank" if thigh is not None else "--thigh"
        raise InputError(f"a sensor pair needs both --thigh and --shank files; {missing} is missing.")
    fmt = registry.canonical_format(format)
    if path is not None:
        reader = registry.get(detect_format(path) if fmt == "auto" else fmt)
        if (reader.read_whole is not None and rate_hz is None and "timing" not in mapping
                and acc_unit is None and gyr_unit is None):  # declared units: the reader says if they apply
            return reader.read_whole(Path(path), side)
        if reader.files is Files.ONE_PER_SENSOR:
            raise FormatError(f"this is {reader.description} of a single sensor; give both sensors: "
                              "--thigh THIGH_FILE --shank SHANK_FILE.", source=str(path))
        thigh_s, shank_s = reader.read_pair(Path(path), SensorRequest(mapping, acc_unit=acc_unit, gyr_unit=gyr_unit))
    else:
        if Path(thigh).resolve() == Path(shank).resolve() and not (
            "thigh" in mapping and "shank" in mapping or any(k.startswith("thigh_") for k in mapping)
        ):
            raise InputError(
                f"--thigh and --shank name the same file ({thigh}). Give the thigh sensor's and the shank sensor's "
                "export, or for a multi-sensor file say which sensor is which with --columns thigh=LABEL,shank=LABEL."
            )
        thigh_s = read_sensor_file(thigh, fmt, columns=for_segment(mapping, "thigh"), acc_unit=acc_unit,
                                   gyr_unit=gyr_unit, segment="thigh")
        shank_s = read_sensor_file(shank, fmt, columns=for_segment(mapping, "shank"), acc_unit=acc_unit,
                                   gyr_unit=gyr_unit, segment="shank")
    for seg, s in (("thigh", thigh_s), ("shank", shank_s)):
        _require_inertial(s, seg)
    declared = declared_timing(mapping.get("timing"))
    if declared is not None:
        thigh_s, shank_s = with_timing(thigh_s, declared), with_timing(shank_s, declared)
    thigh_s, shank_s = at_sample_times(thigh_s), at_sample_times(shank_s)
    for seg, s in (("thigh", thigh_s), ("shank", shank_s)):
        check_acc_units(s.acc_m_s2, f"{seg} ({Path(s.source).name})", source=s.source)
        check_gyr_units(s.gyr_rad_s, f"{seg} ({Path(s.source).name})", source=s.source)
    name_warnings = _check_segment_names(thigh_s, shank_s, side, enforce=check_names)
    pair = synchronise(thigh_s, shank_s, rate_hz=rate_hz, mode=sync, max_gap_s=max_gap_s, on_long_gap=on_long_gap)
    physics_warnings = _physics_warnings(pair)
    report = {
        "format": thigh_s.meta.get("format") if thigh_s.meta.get("format") == shank_s.meta.get("format")
        else f"{thigh_s.meta.get('format')}+{shank_s.meta.get('format')}",
        "side": side,
        "inputs": {"thigh": _stream_summary(thigh_s), "shank": _stream_summary(shank_s)},
        **pair.report,
        "n_samples": int(len(pair.t_s)),
        "rate_hz": pair.report["resampling"]["rate_hz"],
        "duration_s": float(pair.t_s[-1] - pair.t_s[0]),
    }
    rebuilt = [f"{seg} ({Path(st.source).name}): {REBUILT_NOTE.format(what=st.meta['units']['rebuilt_from_orientation'])}"
               for seg, st in (("thigh", thigh_s), ("shank", shank_s))
               if (st.meta.get("units") or {}).get("rebuilt_from_orientation")]
    cut = [cut_end_warning(float(st.t_s[-1] - pair.report["t0_device_s"])) for st in (thigh_s, shank_s)
           if cut_in_notes(st.meta.get("cleaning") or [])][:1]  # the logger stopped mid-line: said once
    report["warnings"] = cut + name_warnings + rebuilt + pair.report["warnings"] + physics_warnings
    rec = Recording(
        t_s=pair.t_s, thigh_acc_m_s2=pair.thigh_acc_m_s2, thigh_gyr_rad_s=pair.thigh_gyr_rad_s,
        shank_acc_m_s2=pair.shank_acc_m_s2, shank_gyr_rad_s=pair.shank_gyr_rad_s, side=side,  # type: ignore[arg-type]
        meta={"source": thigh_s.source, "format": report["format"], "thigh_source": thigh_s.source,
              "shank_source": shank_s.source, "conversion": report},
    )
    return rec, json_safe(report)


def _require_inertial(s: SensorStream, seg: str) -> None:
    if s.has_inertial:
        return
    what = "orientations" if s.meta.get("orientation_only") or s.meta.get("has_orientation") else "no usable data"
    missing = [n for n, a in (("accelerometer", s.acc_m_s2), ("gyroscope", s.gyr_rad_s)) if a is None]
    fmt = str(s.meta.get("format"))
    hint = registry.get(fmt).hint if fmt in registry.format_names() else RAW_DATA_HINT
    extra = (" (FreeAcc is gravity-free: without the quaternion it cannot stand in for the accelerometer)"
             if s.meta.get("has_free_acc") else "")
    raise FormatError(
        f"the {seg} file has {what} but no raw {' or '.join(missing)}{extra}; kneetrack needs both. To fix: {hint}.",
        source=s.source,
    )


_THIGH_WORDS = ("thigh", "femur", "upleg", "upperleg", "oberschenkel")
_SHANK_WORDS = ("shank", "tibia", "lowleg", "lowerleg", "shin", "calf", "unterschenkel")


def _name_hints(s: SensorStream) -> str:
    parts = [str(s.meta.get(k) or "") for k in ("device_tag", "sensor_label")] + [Path(s.source).stem]
    return norm_name(" ".join(parts))


def segment_hint(s: SensorStream) -> str | None:
    """'thigh' / 'shank' when the file name, device tag or sensor label says so, else None."""
    h = _name_hints(s)
    is_thigh, is_shank = any(w in h for w in _THIGH_WORDS), any(w in h for w in _SHANK_WORDS)
    return "thigh" if is_thigh and not is_shank else "shank" if is_shank and not is_thigh else None


def _check_segment_names(thigh: SensorStream, shank: SensorStream, side: str, *, enforce: bool) -> list[str]:
    ht, hs = segment_hint(thigh), segment_hint(shank)
    problems = []
    if ht == "shank":
        problems.append(f"the --thigh file {Path(thigh.source).name} looks like a shank sensor")
    if hs == "thigh":
        problems.append(f"the --shank file {Path(shank.source).name} looks like a thigh sensor")
    if problems:
        msg = "; ".join(problems) + " (from its name/device tag). " + (
            "Swap --thigh and --shank." if ht == "shank" and hs == "thigh" else "Check which file is which."
        ) + " If the names are misleading, pass --no-name-check."
        if enforce:
            raise InputError(msg)
        return [msg]
    warnings = []
    for s in (thigh, shank):
        other = {"right": "left", "left": "right"}[side]
        raw = " ".join([str(s.meta.get("device_tag") or ""), Path(s.source).stem])
        if re.search(rf"(^|[^a-z]){other}([^a-z]|$)", raw, re.I) or re.search(
                rf"(^|[_\-\s]){other[0].upper()}(_?(?=[A-Z][a-z])|_(?=[a-z]))", raw):
            warnings.append(f"{Path(s.source).name} looks like a {other}-leg sensor but --side is {side}")
    return warnings


def _physics_warnings(pair) -> list[str]:
    gt = np.linalg.norm(pair.thigh_gyr_rad_s, axis=1)
    gs = np.linalg.norm(pair.shank_gyr_rad_s, axis=1)
    pt, ps = float(np.percentile(gt, 99)), float(np.percentile(gs, 99))
    if max(pt, ps) > 2.0 and pt > 1.3 * ps:
        return [
            f"the thigh sensor turns faster than the shank (99th percentile {pt:.1f} vs {ps:.1f} rad/s); in walking and "
            "running the shank turns faster, so check that --thigh and --shank are not swapped"
        ]
    return []


def _stream_summary(s: SensorStream) -> dict:
    keep = ("format", "source", "device_id", "device_tag", "sensor_label", "nominal_rate_hz", "rate_from", "clock",
            "units", "n_samples", "duration_s", "gaps", "cleaning", "sample_timing", "delimiter", "firmware",
            "sync_status")
    out = {k: s.meta[k] for k in keep if k in s.meta and s.meta[k] is not None}
    out["t_first_s"] = float(s.t_s[0])
    out["t_last_s"] = float(s.t_s[-1])
    out["acc_median_norm_m_s2"] = float(np.median(np.linalg.norm(s.acc_m_s2, axis=1)))
    out["gyr_p99_norm_rad_s"] = float(np.percentile(np.linalg.norm(s.gyr_rad_s, axis=1), 99))
    return out


