"""``kneetrack process``: recordings in, ``t,knee_flexion_deg`` out."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from kneetrack.errors import InputError


def _parse_range(text: str | None, what: str) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"{what} must look like START:END in seconds (e.g. 2.5:12.5), got {text!r}.") from None
    if b <= a:
        raise InputError(f"{what} {text!r}: END must be after START.")
    return a, b


def load_recording(path: str | None = None, *, thigh: str | None = None, shank: str | None = None,
                   side: str = "right", fmt: str = "auto", columns: str | None = None,
                   acc_unit: str | None = None, gyr_unit: str | None = None):
    """A Recording from one file or a thigh+shank pair, through the format readers."""
    if path is None and (thigh is None or shank is None):
        raise InputError("give a recording file, or both --thigh and --shank files.")
    try:
        from kneetrack.io.loaders import read_recording
    except ImportError:  # readers not installed: native CSV only
        if path is None:
            raise InputError("per-sensor files need the format readers (kneetrack.io.loaders).") from None
        from kneetrack.io.native_csv import read_native_csv

        return read_native_csv(path, side=side)
    rec, _report = read_recording(path, thigh=thigh, shank=shank, format=fmt, side=side, columns=columns,
                                  acc_unit=acc_unit, gyr_unit=gyr_unit)
    return rec


def add_reader_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--format", default="auto", help="input format (default: detect from content)")
    p.add_argument("--columns", default=None, help="column mapping for generic CSV files (see docs/formats.md)")
    p.add_argument("--acc-unit", default=None, choices=["g", "m/s2"], help="accelerometer unit of a generic CSV")
    p.add_argument("--gyr-unit", default=None, choices=["deg/s", "rad/s"], help="gyroscope unit of a generic CSV")


def register(sub: Any) -> None:
    p = sub.add_parser("process", help="compute the knee angle of a trial",
                       description="Compute the knee flexion angle (deg, flexion positive) of a trial.")
    p.add_argument("trial", nargs="?", help="trial recording (native CSV or a single-file format)")
    p.add_argument("--thigh", help="thigh sensor file (per-sensor formats)")
    p.add_argument("--shank", help="shank sensor file (per-sensor formats)")
    p.add_argument("--still", help="still-standing calibration trial (native CSV / single file)")
    p.add_argument("--still-thigh", help="still-standing trial, thigh sensor file")
    p.add_argument("--still-shank", help="still-standing trial, shank sensor file")
    p.add_argument("--aa", help="AA-rotation calibration trial")
    p.add_argument("--aa-thigh", help="AA-rotation trial, thigh sensor file")
    p.add_argument("--aa-shank", help="AA-rotation trial, shank sensor file")
    p.add_argument("--calibration", choices=["files", "auto", "motion"], default=None,
                   help="auto: find the still and AA segments inside the trial; motion: calibrate from the "
                        "motion itself (default when no calibration files are given)")
    p.add_argument("--still-range", help="START:END (s) of the still standing inside the trial")
    p.add_argument("--aa-range", help="START:END (s) of the AA-rotation inside the trial")
    p.add_argument("--method", choices=["fusion", "paper"], default="fusion", help="estimator (default fusion)")
    p.add_argument("--side", choices=["left", "right"], default="right", help="which leg (default right)")
    p.add_argument("-o", "--output", required=True, help="output CSV with columns t,knee_flexion_deg")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    add_reader_options(p)
    p.set_defaults(func=run)


def _load_optional(args: argparse.Namespace, name: str):
    path = getattr(args, name)
    thigh, shank = getattr(args, f"{name}_thigh"), getattr(args, f"{name}_shank")
    if path is None and thigh is None and shank is None:
        return None
    if path is None and (thigh is None or shank is None):
        raise InputError(f"--{name}-thigh and --{name}-shank must be given together.")
    return load_recording(path, thigh=thigh, shank=shank, side=args.side, fmt=args.format, columns=args.columns,
                          acc_unit=args.acc_unit, gyr_unit=args.gyr_unit)


def run(args: argparse.Namespace) -> int:
    from kneetrack.io.native_csv import write_angle_csv
    from kneetrack.pipeline import process

    trial = load_recording(args.trial, thigh=args.thigh, shank=args.shank, side=args.side, fmt=args.format,
                           columns=args.columns, acc_unit=args.acc_unit, gyr_unit=args.gyr_unit)
    still, aa = _load_optional(args, "still"), _load_optional(args, "aa")
    still_range, aa_range = _parse_range(args.still_range, "--still-range"), _parse_range(args.aa_range, "--aa-range")
    extra: dict[str, Any] = {}
    if args.calibration == "auto" or still_range or aa_range:
        if still is not None or aa is not None:
            raise InputError("use either calibration files (--still/--aa) or --calibration auto / ranges, not both.")
        still, aa, extra = _segments_from_trial(trial, still_range, aa_range)
    result = process(trial, still, aa, method=args.method)
    write_angle_csv(result.t_s, result.knee_flexion_deg, args.output)
    if args.json:
        summary = result.summary()
        summary.update(extra)
        json.dump(summary, sys.stdout, indent=2)
        print()
    return 0


def _segments_from_trial(trial, still_range, aa_range):
    if still_range is None or aa_range is None:
        from kneetrack.segment_detect import find_calibration_segments

        found = find_calibration_segments(trial)
        still_range = still_range or tuple(found["still"])
        aa_range = aa_range or tuple(found["aa"])
        extra = {"calibration_segments": found}
    else:
        extra = {"calibration_segments": {"still": list(still_range), "aa": list(aa_range), "source": "given"}}
    return trial.slice_time(*still_range), trial.slice_time(*aa_range), extra
