"""``kneetrack process --side both``: a bilateral recording in, ``t,knee_flexion_left_deg,
knee_flexion_right_deg`` out (and with ``--json`` each leg's summary and the left-right symmetry).

Inputs: ``TRIAL.csv`` (a native bilateral CSV) or ``--left-thigh A --left-shank B --right-thigh C
--right-shank D`` (four sensor files, the usual readers and reading options); calibration by
``--still FILE --aa FILE`` (bilateral CSVs: one still standing for both legs, the AA of each leg in
turn in one file) or, without them, from each leg's motion.
"""

from __future__ import annotations

import argparse
from typing import Any

from kneetrack.errors import InputError

_LEG_FLAGS = ("left_thigh", "left_shank", "right_thigh", "right_shank")


def add_leg_file_arguments(p: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    """``--left-thigh A --left-shank B --right-thigh C --right-shank D`` (with ``--side both``)."""
    group = p.add_argument_group("both legs (--side both)")
    for role in _LEG_FLAGS:
        leg, seg = role.split("_")
        group.add_argument(f"--{leg}-{seg}", metavar="FILE", help=f"{leg} {seg} sensor export (with the other three)")
    return group


def add_bilateral_arguments(p: argparse.ArgumentParser) -> None:
    group = add_leg_file_arguments(p)
    group.add_argument("--symmetry-threshold", type=float, default=10.0, metavar="PCT",
                       help="flag a left-right difference whose symmetry index (Robinson et al. 1987) exceeds "
                            "this many percent (default 10)")


def refuse_leg_files(args: argparse.Namespace) -> None:
    """One-leg processing given four-sensor flags: say what to do instead."""
    given = [r for r in _LEG_FLAGS if getattr(args, r, None)]
    if given:
        flag = "--" + given[0].replace("_", "-")
        raise InputError(f"{flag} is for both legs: add --side both, or give one leg's pair as --thigh A --shank B.")


def load_bilateral_trial(args: argparse.Namespace):
    """The bilateral recording of parsed arguments and its conversion report: a native bilateral CSV,
    a multi-sensor file with ``--columns left_thigh=A,left_shank=B,right_thigh=C,right_shank=D``, or
    the four sensor files."""
    from kneetrack.cli.convert import read_options
    from kneetrack.io.bilateral import bilateral_files, is_bilateral_csv, load_bilateral, load_bilateral_multi

    if args.thigh or args.shank:
        raise InputError("--thigh/--shank are one leg's pair; for both legs give --left-thigh, --left-shank, "
                         "--right-thigh and --right-shank (or one bilateral CSV).")
    options = read_options(args).replace(side="left")
    if args.trial and not is_bilateral_csv(args.trial):
        if args.columns and "left_thigh=" in args.columns.replace(" ", ""):
            return load_bilateral_multi(args.trial, options)
        raise InputError(f"{args.trial} is not a bilateral recording (a native bilateral CSV with the columns "
                         "t, left_thigh_acc_x, ..., right_shank_gyr_z; docs/formats.md). For one leg, use --side "
                         "left or right; for four sensor files, --left-thigh ... --right-shank; for a file of "
                         "several sensors, --columns left_thigh=A,left_shank=B,right_thigh=C,right_shank=D.")
    files = bilateral_files(args.trial, {r: getattr(args, r) for r in _LEG_FLAGS})
    return load_bilateral(files, options)


def _bilateral_inputs(args: argparse.Namespace):
    from kneetrack.io.bilateral import read_bilateral_csv

    if args.calibration == "auto" or args.still_range or args.aa_range:
        raise InputError("--calibration auto and --still-range/--aa-range are for one leg; for both legs give the "
                         "calibration as --still FILE --aa FILE, or none to calibrate each leg from the motion.")
    for which in ("still", "aa"):
        if getattr(args, f"{which}_thigh") or getattr(args, f"{which}_shank"):
            raise InputError(f"for both legs, give --{which} as one bilateral CSV (convert four sensor files to one "
                             "with kneetrack convert --side both --left-thigh A ... -o FILE); "
                             f"--{which}-thigh/--{which}-shank are one leg's.")
    trial, conversion = load_bilateral_trial(args)
    still = read_bilateral_csv(args.still) if args.still else None
    aa = read_bilateral_csv(args.aa) if args.aa else None
    return trial, conversion, still, aa


def run_bilateral(args: argparse.Namespace) -> int:
    from kneetrack.bilateral_pipeline import process_bilateral
    from kneetrack.io.bilateral import write_bilateral_angle_csv
    from kneetrack.symmetry import SymmetryParams

    trial, conversion, still, aa = _bilateral_inputs(args)
    params: dict[str, Any] = {"refine_axes": False} if args.aa_axes else {}
    result = process_bilateral(trial, still, aa, method=args.method, params=params,
                               symmetry_params=SymmetryParams(threshold_pct=args.symmetry_threshold))
    write_bilateral_angle_csv(result.t_s, result.left.knee_flexion_deg, result.right.knee_flexion_deg, args.output)
    from kneetrack.cli.process import report_result

    return report_result(result, conversion, as_json=args.json)


def one_leg_of_bilateral(args: argparse.Namespace) -> tuple[Any, Any, Any, dict] | None:
    """``process BOTH.csv --side left`` (or right): that leg of a native bilateral CSV, and of bilateral
    ``--still``/``--aa`` files (the leg's own AA found in the AA recording); None for other inputs."""
    from kneetrack.bilateral import aa_of_leg
    from kneetrack.io.bilateral import is_bilateral_csv, read_bilateral_csv

    if not (args.trial and is_bilateral_csv(args.trial)):
        return None
    leg = args.side
    trial = read_bilateral_csv(args.trial).leg(leg)
    still = read_bilateral_csv(args.still).leg(leg) if args.still and is_bilateral_csv(args.still) else None
    aa = aa_of_leg(read_bilateral_csv(args.aa), leg) if args.aa and is_bilateral_csv(args.aa) else None
    conversion = {"format": "native_bilateral", "source": str(args.trial), "side": leg, "leg_of_bilateral": True,
                  "n_samples": len(trial), "rate_hz": trial.sampling_rate_hz, "duration_s": trial.duration_s,
                  "warnings": []}
    return trial, still, aa, conversion
