"""``kneetrack convert``: sensor exports -> one native kneetrack CSV, and the input
options other commands share (``add_input_arguments`` / ``load_input``).

Input scheme (the same in every command):

* ``TRIAL.csv`` positional, or ``--thigh A --shank B`` (one file per sensor);
* calibration motions: ``--still FILE`` or ``--still-thigh A --still-shank B``, and
  ``--aa FILE`` or ``--aa-thigh A --aa-shank B``;
* shared options: ``--format``, ``--columns``, ``--acc-unit``, ``--gyr-unit``, ``--rate``,
  ``--sync``, ``--max-gap``, ``--on-long-gap``, ``--no-name-check`` (``--side`` is the caller's).
* calibration inside the trial: ``--still-range A:B`` / ``--aa-range C:D`` (seconds), see
  :func:`kneetrack.segment_detect.resolve_calibration_segments`.

The reading options become one :class:`~kneetrack.io.options.ReadOptions` (:func:`read_options`),
the files a ``{"file": ...}`` / ``{"thigh": ..., "shank": ...}`` mapping (:func:`input_files`), and
:func:`kneetrack.io.loaders.load_recording` reads them.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from kneetrack.errors import InputError
from kneetrack.io.loaders import load_recording
from kneetrack.io.options import DEFAULT_MAX_GAP_S, LONG_GAP_POLICIES, SYNC_MODES, ReadOptions
from kneetrack.io.registry import format_names
from kneetrack.vocab import FileRole

if TYPE_CHECKING:
    from kneetrack.recording import Recording

_WHICH = ("trial", "still", "aa")


def add_input_arguments(parser: argparse.ArgumentParser, prefix: str = "") -> None:
    """Add input options. ``prefix=""`` adds ``--thigh/--shank`` and the shared reading options;
    ``prefix="still"`` / ``"aa"`` add ``--still FILE`` + ``--still-thigh/--still-shank`` (resp. ``--aa``...)."""
    if prefix:
        if prefix not in ("still", "aa"):
            raise ValueError(f"prefix must be '', 'still' or 'aa', got {prefix!r}")
        label = {"still": "still-standing calibration", "aa": "AA-rotation calibration"}[prefix]
        group = parser.add_argument_group(f"{label} input")
        group.add_argument(f"--{prefix}", metavar="FILE", help=f"{label} as one file (native CSV or multi-sensor)")
        group.add_argument(f"--{prefix}-thigh", metavar="FILE", help=f"{label}: thigh sensor file")
        group.add_argument(f"--{prefix}-shank", metavar="FILE", help=f"{label}: shank sensor file")
        return
    group = parser.add_argument_group("sensor files")
    group.add_argument("--thigh", metavar="FILE", help="thigh sensor export (with --shank), instead of one file")
    group.add_argument("--shank", metavar="FILE", help="shank sensor export (with --thigh)")
    group.add_argument("--format", default="auto", choices=("auto", *format_names()),
                       help="file format (default: detected from the content)")
    group.add_argument("--columns", metavar="MAP",
                       help="column mapping for generic/multi-sensor files, e.g. "
                            "'t=Time,acc_x=AX,...,gyr_z=GZ' or 'thigh=Upper,shank=Lower' (see docs/formats.md)")
    group.add_argument("--acc-unit", choices=("m/s2", "g", "mg"), help="accelerometer unit, if not the format's")
    group.add_argument("--gyr-unit", choices=("rad/s", "deg/s"), help="gyroscope unit, if not the format's")
    group.add_argument("--rate", type=float, metavar="HZ", help="output sampling rate (default: the sensors' rate)")
    group.add_argument("--sync", default="auto", choices=SYNC_MODES,
                       help="how to put two files on one time base (default auto: device clock if shared, "
                            "else gyroscope cross-correlation)")
    group.add_argument("--max-gap", type=float, default=DEFAULT_MAX_GAP_S, metavar="S",
                       help=f"longest gap (s) to interpolate (default {DEFAULT_MAX_GAP_S})")
    group.add_argument("--on-long-gap", default="error", choices=LONG_GAP_POLICIES,
                       help="longer gaps: refuse (default) or keep the longest stretch without them")
    group.add_argument("--no-name-check", action="store_true",
                       help="do not refuse files whose names/tags say they are the other segment")


def read_options(args: argparse.Namespace) -> ReadOptions:
    """The reading options of parsed arguments (those of :func:`add_input_arguments` and ``--side``)."""
    return ReadOptions(
        format=args.format or "auto", side=args.side or "right", columns=args.columns, acc_unit=args.acc_unit,
        gyr_unit=args.gyr_unit, rate_hz=args.rate, sync=args.sync or "auto",
        max_gap_s=args.max_gap or DEFAULT_MAX_GAP_S, on_long_gap=args.on_long_gap or "error",
        check_names=not args.no_name_check,
    )


def input_files(path: str | None, thigh: str | None, shank: str | None, which: str = "trial"
                ) -> dict[FileRole, str] | None:
    """``{"file": path}`` or ``{"thigh": A, "shank": B}`` for ``which`` ("trial", "still", "aa"), from
    its one file or its pair; None when nothing was given for "still"/"aa". InputError for a missing
    trial, both a file and a pair, or half a pair (the messages name the options)."""
    names = ("TRIAL", "--thigh", "--shank") if which == "trial" else (f"--{which}", f"--{which}-thigh",
                                                                      f"--{which}-shank")
    if path is None and thigh is None and shank is None:
        if which == "trial":
            raise InputError("no input: give a recording file (TRIAL.csv) or a sensor pair --thigh A --shank B.")
        return None
    if path is not None and (thigh or shank):
        raise InputError(f"give either {names[0]} or {names[1]}/{names[2]}, not both.")
    if path is None and not (thigh and shank):
        missing = names[2] if thigh else names[1]
        raise InputError(f"{names[1]} and {names[2]} go together; {missing} is missing.")
    return {FileRole.FILE: path} if path is not None else {FileRole.THIGH: thigh, FileRole.SHANK: shank}


def load_input(args: argparse.Namespace, which: str = "trial", options: ReadOptions | None = None
               ) -> tuple[Recording | None, dict | None]:
    """The recording for ``which`` ("trial", "still", "aa") from parsed arguments, with its conversion report
    (read by :func:`kneetrack.io.loaders.load_recording` with ``options``, by default :func:`read_options`).

    Returns ``(None, None)`` when no input was given for "still"/"aa"; raises InputError for a missing
    trial or an incomplete pair.
    """
    if which not in _WHICH:
        raise ValueError(f"which must be one of {_WHICH}, got {which!r}")
    if which == "trial":
        files = input_files(args.trial, args.thigh, args.shank)
    else:
        files = input_files(getattr(args, which), getattr(args, f"{which}_thigh"), getattr(args, f"{which}_shank"),
                            which)
    if files is None:
        return None, None
    return load_recording(files, options or read_options(args))


# ------------------------------------------------------------------ calibration ranges
def add_calibration_range_arguments(parser: argparse.ArgumentParser) -> None:
    """``--still-range A:B`` and ``--aa-range C:D`` (seconds of the trial's time axis)."""
    parser.add_argument("--still-range", metavar="A:B", type=parse_range,
                        help="still-standing segment inside the trial, seconds (overrides --calibration auto)")
    parser.add_argument("--aa-range", metavar="C:D", type=parse_range,
                        help="AA-rotation segment inside the trial, seconds (overrides --calibration auto)")


def parse_range(text: str) -> tuple[float, float]:
    """'12.5:20' -> (12.5, 20.0)."""
    try:
        a, b = (float(x) for x in str(text).split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a time range A:B in seconds (e.g. 2.5:10)") from None
    if not b > a:
        raise argparse.ArgumentTypeError(f"range {text!r}: the end must be after the start")
    return a, b


# ------------------------------------------------------------------ convert
def register(subparsers) -> None:
    p = subparsers.add_parser(
        "convert",
        help="convert sensor exports (one file or a thigh + shank pair) to a native kneetrack CSV",
        description="Read sensor exports (Xsens MT Manager, Xsens/Movella DOT, NilsPod, NGIMU, APDM, generic CSV), "
                    "put thigh and shank on one time base and write a native kneetrack CSV "
                    "(t, thigh_acc_x..z, thigh_gyr_x..z, shank_acc_x..z, shank_gyr_x..z; s, m/s^2, rad/s).",
    )
    p.add_argument("file", nargs="*", metavar="FILE", help="one recording file (or use --thigh/--shank)")
    add_input_arguments(p)
    p.add_argument("--side", default="right", choices=("left", "right", "both"),
                   help="measured leg (default right); both: four sensors (--left-thigh A --left-shank B "
                        "--right-thigh C --right-shank D, or one file of several sensors with --columns "
                        "left_thigh=A,...) into one native bilateral CSV")
    from kneetrack.cli.process_bilateral import add_leg_file_arguments

    add_leg_file_arguments(p)
    p.add_argument("-o", "--output", required=True, metavar="SESSION.csv", help="native CSV to write")
    p.add_argument("--json", action="store_true", help="print the conversion report as JSON")
    p.add_argument("--report", metavar="FILE", help="also write the conversion report as JSON to FILE")
    p.add_argument("--find-calibration", action="store_true",
                   help="also look for the still-standing and AA-rotation segments and report them")
    p.set_defaults(func=run_convert)


def run_convert(args: argparse.Namespace) -> int:
    files = list(args.file or [])
    if len(files) > 1:
        raise InputError(
            f"{len(files)} files given; a recording is one file, a sensor pair is --thigh A --shank B."
        )
    args.trial = files[0] if files else None
    if args.side == "both":
        return _convert_both(args)
    from kneetrack.cli.process_bilateral import refuse_leg_files

    refuse_leg_files(args)
    rec, report = load_input(args, "trial")
    if args.find_calibration:
        from kneetrack.errors import CalibrationError
        from kneetrack.segment_detect import find_calibration_segments

        try:
            report["calibration_segments"] = find_calibration_segments(rec)
        except CalibrationError as exc:
            report["calibration_segments"] = {"error": str(exc), **exc.quality}
    out = Path(args.output)
    from kneetrack.io.native_csv import write_native_csv

    write_native_csv(rec, out)
    return _report(args, report, out, format_summary)


def _report(args: argparse.Namespace, report: dict, out: Path, summary: Callable[[dict], str]) -> int:
    """The conversion report: to ``--report`` if given, on stdout as JSON or as readable lines."""
    report["output"] = str(out)
    if args.report:
        Path(args.report).write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2) if args.json else summary(report))
    return 0


def _convert_both(args: argparse.Namespace) -> int:
    """Four sensors -> one native bilateral CSV (docs/formats.md, "Both legs")."""
    from kneetrack.cli.process_bilateral import load_bilateral_trial
    from kneetrack.io.bilateral import write_bilateral_csv

    if args.find_calibration:
        raise InputError("--find-calibration is for one leg; for both legs record the still standing and each leg's "
                         "AA as their own files.")
    rec, report = load_bilateral_trial(args)
    out = Path(args.output)
    write_bilateral_csv(rec, out)
    return _report(args, report, out, _both_summary)


def _both_summary(report: dict) -> str:
    sync = report.get("legs_sync") or {}
    lines = [f"legs: {sync.get('method')} ({sync.get('clock_reason')})",
             f"output: {report['output']}: {report.get('n_samples')} samples at {report.get('rate_hz', 0):g} Hz, "
             f"{report.get('duration_s', 0):.2f} s, both legs"]
    return "\n".join(lines + [f"warning: {w}" for w in report.get("warnings") or []])


def format_summary(report: dict) -> str:
    """A few readable lines saying what the conversion did."""
    lines = []
    for seg, s in (report.get("inputs") or {}).items():
        dev = f", device {s['device_id']}" if s.get("device_id") else ""
        lines.append(f"{seg}: {s.get('source')} ({s.get('format')}, {s.get('nominal_rate_hz', 0):g} Hz, "
                     f"{s.get('n_samples')} samples{dev})")
        for note in s.get("cleaning") or []:
            lines.append(f"  {seg}: {note}")
        if s.get("gaps"):
            lines.append(f"  {seg}: {len(s['gaps'])} gap(s) in the device time stamps")
    if not report.get("inputs"):
        lines.append(f"input: {report.get('source')} ({report.get('format')})")
    sync = report.get("sync")
    if sync:
        extra = ""
        if sync.get("method") == "device_clock" and sync.get("check_residual_lag_s") is not None:
            extra = f"; cross-check lag {sync['check_residual_lag_s']:+.3f} s (r = {sync.get('check_r')})"
        elif sync.get("method", "").startswith("xcorr"):
            extra = f"; shank offset {sync['offset_s']:+.3f} s (" + (
                f"hinge residual {sync['hinge_residual']:.3f}" if sync.get("hinge_residual") is not None
                else f"r = {sync.get('refined_r', sync.get('coarse_r'))}") + ")"
        lines.append(f"sync: {sync.get('method')} ({sync.get('clock_reason')}){extra}")
        drift = sync.get("drift")
        if drift and drift.get("applied"):
            lines.append(f"sync: clock drift {drift['drift_ppm']:+.0f} ppm corrected")
    gaps = report.get("gaps") or {}
    n_interp = sum(len(v) for v in (gaps.get("interpolated") or {}).values())
    if n_interp:
        lines.append(f"gaps: {n_interp} short gap(s) interpolated (<= {gaps.get('max_interpolated_s')} s)")
    if gaps.get("action"):
        lines.append(f"gaps: {gaps['action']}")
    trimmed = report.get("trimmed_s") or {}
    cut = {k: v for k, v in trimmed.items() if v and v > 1e-6}
    if cut:
        lines.append("trimmed to the common time: " + ", ".join(f"{k} {v:.3f} s" for k, v in cut.items()))
    cal = report.get("calibration_segments")
    if cal:
        if "error" in cal:
            lines.append(f"calibration: {cal['error']}")
        else:
            lines.append(f"calibration: still {cal['still'][0]:.2f}-{cal['still'][1]:.2f} s, "
                         f"AA {cal['aa'][0]:.2f}-{cal['aa'][1]:.2f} s")
    lines.append(f"output: {report.get('output')}: {report.get('n_samples')} samples at "
                 f"{report.get('rate_hz', 0):g} Hz, {report.get('duration_s', 0):.2f} s, side {report.get('side')}")
    for w in report.get("warnings") or []:
        lines.append(f"warning: {w}")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    from kneetrack.cli import main

    sys.exit(main(["convert", *sys.argv[1:]]))
