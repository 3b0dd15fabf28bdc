"""``kneetrack process``: recordings in, ``t,knee_flexion_deg`` out.

Inputs follow the scheme shared by every command (see ``cli_convert``): ``TRIAL.csv`` or
``--thigh A --shank B``; calibration by ``--still``/``--aa`` (files or sensor pairs), by
``--calibration auto`` / ``--still-range`` / ``--aa-range`` (inside the trial), or, with
none of these, from the motion itself (estimators that need no calibration: fusion).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from kneetrack.errors import InputError


def register(sub: Any) -> None:
    from kneetrack import estimators
    from kneetrack.cli.convert import add_calibration_range_arguments, add_input_arguments
    from kneetrack.cli.process_bilateral import add_bilateral_arguments
    from kneetrack.vocab import Side

    p = sub.add_parser("process", help="compute the knee angle of a trial",
                       description="Compute the knee flexion angle (deg, flexion positive) of a trial.")
    p.add_argument("trial", nargs="?", metavar="TRIAL", help="trial recording (native CSV or a single-file format)")
    add_input_arguments(p)
    add_input_arguments(p, "still")
    add_input_arguments(p, "aa")
    p.add_argument("--calibration", choices=["auto"], default=None,
                   help="auto: find the still-standing and AA-rotation segments inside the trial. Without "
                        "this, --still/--aa or ranges, the fusion method calibrates from the motion itself")
    add_calibration_range_arguments(p)
    p.add_argument("--method", choices=estimators.names(), default=estimators.default(),
                   help=f"estimator (default {estimators.default()})")
    p.add_argument("--side", choices=Side.values(), default=Side.RIGHT.value,
                   help="which leg (default right); both: a bilateral recording (four sensors), output "
                        "t,knee_flexion_left_deg,knee_flexion_right_deg")
    add_bilateral_arguments(p)
    p.add_argument("--aa-axes", action="store_true",
                   help="fusion with still + AA: keep the AA-rotation's flexion axes as they are (by default they are "
                        "refined with the trial's own motion when its hinge fit agrees with them; docs/method.md)")
    p.add_argument("-o", "--output", required=True, help="output CSV with columns t,knee_flexion_deg")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from kneetrack.cli.convert import load_input, read_options
    from kneetrack.io.native_csv import write_angle_csv
    from kneetrack.pipeline import process

    out_dir = Path(args.output).resolve().parent
    if not out_dir.is_dir():  # before the work, not after it
        raise InputError(f"the output folder {out_dir} does not exist; create it or give -o another path.")
    from kneetrack.cli.process_bilateral import one_leg_of_bilateral, refuse_leg_files, run_bilateral

    if args.side == "both":
        return run_bilateral(args)
    refuse_leg_files(args)
    options = read_options(args)
    one_leg = one_leg_of_bilateral(args)  # one leg of a bilateral CSV
    if one_leg is not None:
        trial, still, aa, conversion = one_leg
        still = still if still is not None else load_input(args, "still", options)[0]
        aa = aa if aa is not None else load_input(args, "aa", options)[0]
    else:
        trial, conversion = load_input(args, "trial", options)
        still, _ = load_input(args, "still", options)
        aa, _ = load_input(args, "aa", options)
    params: dict[str, Any] = {}
    if args.calibration == "auto" or args.still_range or args.aa_range:
        if still is not None or aa is not None:
            raise InputError("use either calibration files (--still/--aa) or --calibration auto / "
                             "--still-range / --aa-range, not both.")
        params = {"calibration": "auto", "still_range": args.still_range, "aa_range": args.aa_range}
    if args.aa_axes:
        params["refine_axes"] = False
    result = process(trial, still, aa, method=args.method, params=params)
    write_angle_csv(result.t_s, result.knee_flexion_deg, args.output)
    return report_result(result, conversion, as_json=args.json)


def report_result(result: Any, conversion: dict | None, *, as_json: bool) -> int:
    """The warnings on stderr (so a --json summary on stdout stays machine-readable): the reader's
    (files named for the other leg, thigh and shank swapped, orientation-only exports, clocks) first,
    then the estimator's; with ``as_json`` the result's summary on stdout. One leg or both."""
    warnings = list((conversion or {}).get("warnings") or []) + list(result.warnings)
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    if as_json:
        summary = result.summary()
        summary["warnings"] = warnings
        summary["conversion"] = conversion
        json.dump(summary, sys.stdout, indent=2, default=str)
        print()
    return 0
