"""Public entry points of the readers: detect a file's format from its content,
read one sensor into a :class:`SensorStream`, or read a whole thigh + shank
:class:`~kneetrack.recording.Recording` (one file, or a pair synchronised by
:mod:`kneetrack.io.sync`) together with a JSON-safe conversion report."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from kneetrack.columns import NATIVE_COLUMNS
from kneetrack.errors import FormatError, InputError
from kneetrack.io import _text
from kneetrack.io.apdm import read_apdm
from kneetrack.io.axivity import looks_like_cwa, read_axivity
from kneetrack.io.generic import parse_columns, read_generic, read_ngimu, read_table_file, stream_from_table
from kneetrack.io.native_csv import read_native_csv
from kneetrack.io.nilspod import looks_like_nilspod, read_nilspod
from kneetrack.io.opensense import read_opensense_sto
from kneetrack.io.stream import SensorStream
from kneetrack.io.sync import DEFAULT_MAX_GAP_S, synchronise
from kneetrack.io.timing import at_sample_times, declared_timing, with_timing
from kneetrack.io.xsens import REBUILT_NOTE, _is_xsens_header, looks_like_dot, norm_name, read_mtmanager, read_xsens_dot
from kneetrack.recording import Recording, check_acc_units, check_gyr_units

__all__ = [
    "FORMATS", "SensorStream", "detect_format", "read_sensor_file", "read_recording", "MULTI_SENSOR_FORMATS",
]

from kneetrack.io.formats import FORMATS
from kneetrack.jsonsafe import json_safe as _json_safe

MULTI_SENSOR_FORMATS = ("native", "apdm", "opensense_sto")
_FORMAT_ALIASES = {"auto": "auto", "dot": "xsens_dot", "movella_dot": "xsens_dot", "xsens": "mtmanager",
                   "mt": "mtmanager", "mtw": "mtmanager", "sto": "opensense_sto", "opensense": "opensense_sto",
                   "csv": "generic", "xio": "ngimu", "bin": "nilspod", "cwa": "axivity",
                   "ax6": "axivity"}


def _canonical_format(fmt: str | None) -> str:
    f = (fmt or "auto").strip().lower().replace("-", "_")
    f = _FORMAT_ALIASES.get(f, f)
    if f != "auto" and f not in FORMATS:
        raise InputError(f"unknown format {fmt!r}; use auto or one of {', '.join(FORMATS)}.")
    return f


# ------------------------------------------------------------------ detection
def detect_format(path: str | Path) -> str:
    """The format of ``path`` judged from its content (never from its name)."""
    src = str(path)
    data = _text.read_bytes(path)
    head = data[:65536]
    if head[:2] not in (b"\xff\xfe", b"\xfe\xff") and b"\x00" in head[:4096]:
        if looks_like_cwa(head):
            return "axivity"
        if looks_like_nilspod(path):
            return "nilspod"
        raise FormatError(
            "binary file of an unknown format. kneetrack reads NilsPod .bin and Axivity AX6 .cwa files and text exports "
            "(CSV/TXT); "
            "export the recording as text from the sensor's app.",
            source=src,
        )
    text = _text.decode_text(head, src)
    lines = text.splitlines()
    if len(data) > len(head) and lines:
        lines = lines[:-1]  # the cut may split the last line
    low = [ln.strip().lower() for ln in lines[:200]]
    if "endheader" in low:
        return "opensense_sto"
    if low and low[0].startswith("format=") or (
        any(ln.startswith("test name:") for ln in low[:5]) and any("/acceleration/" in ln for ln in low[:10])
    ) or any(ln.startswith("time,") and "/angular velocity/" in ln for ln in low[:10]):
        return "apdm"
    first = next((ln for ln in lines if ln.strip()), "")
    if set(NATIVE_COLUMNS) <= {f.strip().strip('"') for f in first.split(",")}:
        return "native"
    if any("gyroscope x (deg/s)" in ln and "accelerometer x (g)" in ln for ln in low[:5]):
        return "ngimu"
    idx = _text.find_header(lines, _is_xsens_header, None)
    if idx is not None and _followed_by_numbers(lines, idx):
        dot = looks_like_dot(lines[: idx + 1])
        if dot is None:
            dot = _stf_step_says_dot(lines, idx)
        return "xsens_dot" if dot else "mtmanager"
    return "generic"


def _followed_by_numbers(lines: list[str], idx: int) -> bool:
    delim = _text.guess_delimiter(lines[idx], lines[idx + 1 : idx + 21])
    nxt = next((ln for ln in lines[idx + 1 : idx + 6] if ln.strip()), None)
    if nxt is None:
        return True  # a header without data: let the reader say the file is truncated
    vals = [v for v in _text.split_fields(nxt, delim) if v]
    return bool(vals) and sum(_text.is_number(v.replace(",", ".")) or v.lower() == "nan" for v in vals) >= 0.5 * len(vals)


def _stf_step_says_dot(lines: list[str], idx: int) -> bool:
    """DOT SampleTimeFine counts microseconds (steps >= 1000 at <= 1 kHz); MT Manager counts 10 kHz ticks."""
    delim = _text.guess_delimiter(lines[idx], lines[idx + 1 : idx + 21])
    names = [norm_name(c) for c in _text.split_fields(lines[idx], delim)]
    if "sampletimefine" not in names:
        return False
    j = names.index("sampletimefine")
    vals = []
    for ln in lines[idx + 1 : idx + 40]:
        f = _text.split_fields(ln, delim)
        if j < len(f) and _text.is_number(f[j]):
            vals.append(float(f[j]))
    if len(vals) < 3:
        return False
    return float(np.median(np.diff(vals))) >= 1000.0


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
    src = str(path)
    fmt = _canonical_format(format)
    if fmt == "auto":
        fmt = detect_format(path)
    mapping = parse_columns(columns)
    sensor = sensor or mapping.get("sensor") or (mapping.get(segment) if segment else None)
    if fmt == "mtmanager":
        return read_mtmanager(path, acc_unit=acc_unit, gyr_unit=gyr_unit)
    if fmt == "xsens_dot":
        return read_xsens_dot(path, acc_unit=acc_unit, gyr_unit=gyr_unit)
    if fmt == "nilspod":
        return read_nilspod(path, acc_unit=acc_unit, gyr_unit=gyr_unit)
    if fmt == "axivity":
        return read_axivity(path, acc_unit=acc_unit, gyr_unit=gyr_unit)
    if fmt == "ngimu":
        return read_ngimu(path, acc_unit=acc_unit, gyr_unit=gyr_unit)
    if fmt == "apdm":
        return read_apdm(path, sensor=sensor, acc_unit=acc_unit, gyr_unit=gyr_unit)
    if fmt == "opensense_sto":
        return read_opensense_sto(path, sensor=sensor)
    if fmt == "native":
        if segment not in ("thigh", "shank"):
            raise FormatError(
                "this is a native kneetrack CSV holding both segments; load it as the recording, not as one sensor.",
                source=src,
            )
        rec = read_native_csv(path)
        return SensorStream(rec.t_s, rec.acc(segment), rec.gyr(segment), {
            "format": "native", "source": src, "nominal_rate_hz": rec.sampling_rate_hz,
            "clock": {"kind": "native_time", "shared": True}, "gaps": [], "cleaning": [],
            "n_samples": len(rec), "units": {"acc": "m/s2", "gyr": "rad/s"}})
    return read_generic(path, columns=mapping, acc_unit=acc_unit, gyr_unit=gyr_unit, segment=segment)


# ------------------------------------------------------------------ a recording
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
    if side not in ("left", "right"):
        raise InputError(f"side must be 'left' or 'right', got {side!r}.")
    mapping = parse_columns(columns)
    if path is not None and (thigh is not None or shank is not None):
        raise InputError("give either one recording file or a --thigh/--shank pair, not both.")
    if path is None and (thigh is None or shank is None):
        missing = "--shank" if thigh is not None else "--thigh"
        raise InputError(f"a sensor pair needs both --thigh and --shank files; {missing} is missing.")
    fmt = _canonical_format(format)
    if path is not None:
        fmt = detect_format(path) if fmt == "auto" else fmt
        if fmt == "native":
            rec = read_native_csv(path, side=side)  # type: ignore[arg-type]
            report = {"format": "native", "source": str(path), "side": side, "n_samples": len(rec),
                      "rate_hz": rec.sampling_rate_hz, "duration_s": rec.duration_s, "warnings": []}
            if rate_hz is None and "timing" not in mapping:
                return rec, report
            thigh_s = read_sensor_file(path, "native", segment="thigh")
            shank_s = read_sensor_file(path, "native", segment="shank")
        else:
            thigh_s, shank_s = _streams_from_one_file(path, fmt, mapping, acc_unit, gyr_unit)
    else:
        if Path(thigh).resolve() == Path(shank).resolve() and not (
            "thigh" in mapping and "shank" in mapping or any(k.startswith("thigh_") for k in mapping)
        ):
            raise InputError(
                f"--thigh and --shank name the same file ({thigh}). Give the thigh sensor's and the shank sensor's "
                "export, or for a multi-sensor file say which sensor is which with --columns thigh=LABEL,shank=LABEL."
            )
        thigh_s = read_sensor_file(thigh, fmt, columns=_for_segment(mapping, "thigh"), acc_unit=acc_unit,
                                   gyr_unit=gyr_unit, segment="thigh")
        shank_s = read_sensor_file(shank, fmt, columns=_for_segment(mapping, "shank"), acc_unit=acc_unit,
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
    report["warnings"] = name_warnings + rebuilt + pair.report["warnings"] + physics_warnings
    rec = Recording(
        t_s=pair.t_s, thigh_acc_m_s2=pair.thigh_acc_m_s2, thigh_gyr_rad_s=pair.thigh_gyr_rad_s,
        shank_acc_m_s2=pair.shank_acc_m_s2, shank_gyr_rad_s=pair.shank_gyr_rad_s, side=side,  # type: ignore[arg-type]
        meta={"source": thigh_s.source, "format": report["format"], "thigh_source": thigh_s.source,
              "shank_source": shank_s.source, "conversion": report},
    )
    return rec, _json_safe(report)


def _for_segment(mapping: dict, segment: str) -> dict:
    """The mapping one sensor file sees: generic keys, its own ``<segment>_*`` keys, and its sensor label."""
    out = {k: v for k, v in mapping.items() if not k.startswith(("thigh", "shank"))}
    out.update({k: v for k, v in mapping.items() if k.startswith(f"{segment}_")})
    if segment in mapping:
        out["sensor"] = mapping[segment]
    return out


def _streams_from_one_file(path, fmt, mapping, acc_unit, gyr_unit) -> tuple[SensorStream, SensorStream]:
    src = str(path)
    if fmt in ("apdm", "opensense_sto"):
        if "thigh" not in mapping or "shank" not in mapping:
            raise FormatError(
                f"this {fmt} file holds several sensors; say which is the thigh and which the shank with "
                "--columns thigh=LABEL,shank=LABEL (labels are listed in the conversion error below or in "
                "docs/formats.md).",
                source=src,
            )
        return (read_sensor_file(path, fmt, sensor=mapping["thigh"], acc_unit=acc_unit, gyr_unit=gyr_unit),
                read_sensor_file(path, fmt, sensor=mapping["shank"], acc_unit=acc_unit, gyr_unit=gyr_unit))
    if fmt == "generic":
        if not any(k.startswith(("thigh_", "shank_")) for k in mapping):
            raise FormatError(
                "a single generic CSV must say which columns belong to which segment: --columns "
                "'t=Time,thigh_acc_x=...,thigh_gyr_z=...,shank_acc_x=...,shank_gyr_z=...'. For one file per "
                "sensor use --thigh FILE --shank FILE.",
                source=src,
            )
        table = read_table_file(path)
        return (stream_from_table(table, _for_segment(mapping, "thigh"), acc_unit=acc_unit, gyr_unit=gyr_unit,
                                  segment="thigh"),
                stream_from_table(table, _for_segment(mapping, "shank"), acc_unit=acc_unit, gyr_unit=gyr_unit,
                                  segment="shank"))
    names = {"xsens_dot": "an Xsens DOT export", "mtmanager": "an MT Manager export", "nilspod": "a NilsPod file",
             "ngimu": "an NGIMU export", "axivity": "an Axivity .cwa file"}
    raise FormatError(
        f"this is {names.get(fmt, fmt)} of a single sensor; give both sensors: --thigh THIGH_FILE --shank SHANK_FILE.",
        source=src,
    )


def _require_inertial(s: SensorStream, seg: str) -> None:
    if s.has_inertial:
        return
    what = "orientations" if s.meta.get("orientation_only") or s.meta.get("has_orientation") else "no usable data"
    missing = [n for n, a in (("accelerometer", s.acc_m_s2), ("gyroscope", s.gyr_rad_s)) if a is None]
    hint = {
        "xsens_dot": "record in an 'Inertial data' / 'Rate quantities' measurement mode (or export with Acc and Gyr "
                     "ticked) in the Xsens/Movella DOT app; an export with the quaternion (Quat) ticked is rebuilt "
                     "from it",
        "mtmanager": "export again from MT Manager with 'Acceleration' and 'Rate of Turn' ticked (or with the "
                     "quaternion, from which they are rebuilt)",
        "opensense_sto": "use the raw sensor exports the orientations were computed from",
    }.get(str(s.meta.get("format")), "export the raw accelerometer and gyroscope channels")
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


