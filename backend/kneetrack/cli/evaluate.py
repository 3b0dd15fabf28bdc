"""``kneetrack evaluate EST.csv REF.csv``: RMSE (raw and offset-aligned), Pearson r, time offset,
and the agreement statistics (bias and limits of agreement, gain, range and peak errors)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser("evaluate", help="score an estimated knee angle against a reference",
                       description="Compare two t,knee_flexion_deg CSV files (the reference at any rate).")
    p.add_argument("estimate", help="estimated angle CSV (t,knee_flexion_deg)")
    p.add_argument("reference", help="reference angle: CSV t,knee_flexion_deg (any rate, e.g. 200 Hz motion capture), "
                                     "a CSV with a time column and --column, or an OpenSim .mot/.sto")
    p.add_argument("--column", default=None, help="the reference's knee-angle column (deg; default knee_flexion_deg, "
                                                  "or an OpenSim file's knee_angle_r/_l)")
    p.add_argument("--side", choices=("left", "right"), default=None,
                   help="which knee of a file with both: an OpenSim file (knee_angle_l / knee_angle_r), or an "
                        "estimate or truth of both knees (t,knee_flexion_left_deg,knee_flexion_right_deg)")
    p.add_argument("--no-time-align", action="store_true", help="do not estimate and remove a time offset")
    p.add_argument("--max-lag", type=float, default=0.5, help="largest time offset searched, s (default 0.5)")
    p.add_argument("--window", type=float, default=None, help="also score consecutive windows of this length (s)")
    p.add_argument("--max-gap", type=float, default=None,
                   help="longest gap in the reference (s) still interpolated; longer ones (occlusions) are left out "
                        "(default: three reference samples)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def _read_estimate(path: str, side: str | None):
    """``t,knee_flexion_deg``, or one knee of ``t,knee_flexion_left_deg,knee_flexion_right_deg``."""
    from kneetrack.columns import BILATERAL_ANGLE_COLUMNS
    from kneetrack.errors import InputError
    from kneetrack.io.native_csv import read_angle_csv
    from kneetrack.io.reference import read_reference

    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        header = {c.strip() for c in fh.readline().split(",")}
    if not set(BILATERAL_ANGLE_COLUMNS) <= header:
        return read_angle_csv(path)
    if side is None:
        raise InputError(f"{path} holds both knees; say which to score with --side left or --side right.")
    t, a, _ = read_reference(path, column=f"knee_flexion_{side}_deg")
    return t, a


def run(args: argparse.Namespace) -> int:
    from kneetrack.evaluation import compare, windowed
    from kneetrack.io.reference import read_reference

    t_e, e = _read_estimate(args.estimate, args.side)
    t_r, r, _ = read_reference(args.reference, column=args.column, side=args.side)
    kw = {"align_time": not args.no_time_align, "max_lag_s": args.max_lag, "max_gap_s": args.max_gap}
    res = compare(t_e, e, t_r, r, **kw)
    if args.window:
        wins = windowed(t_e, e, t_r, r, window_s=args.window, **kw)
        res["windows"] = wins
    for w in res["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"RMSE (raw)             {res['rmse_deg']:8.2f} deg")
    print(f"RMSE (offset-aligned)  {res['rmse_offset_aligned_deg']:8.2f} deg   (offset {res['offset_deg']:+.2f} deg)")
    print(f"Pearson r              {res['pearson_r']:8.4f}")
    print(f"time offset            {res['time_offset_s'] * 1000:8.1f} ms")
    lo, hi = res["limits_of_agreement_deg"]
    print(f"bias (est - ref)       {res['bias_deg']:+8.2f} deg   (limits of agreement {lo:+.2f} to {hi:+.2f} deg)")
    print(f"RMSE (bias removed)    {res['rmse_bias_removed_deg']:8.2f} deg")
    print(f"gain (est on ref)      {res['gain']:8.3f}       (range {res['range_est_deg']:.1f} vs {res['range_ref_deg']:.1f} deg)")
    print(f"peak flexion error     {res['peak_error_deg']:+8.2f} deg   (mean |error| {res['peak_abs_error_deg']:.2f} deg, "
          f"{res['n_peaks']} peaks)")
    print(f"samples compared       {res['n']:8d}")
    g = res["reference_gaps"]
    if g["count"]:
        print(f"reference gaps         {g['count']:8d}       ({g['total_s']:.2f} s in all, each longer than "
              f"{1000 * g['max_gap_s']:.0f} ms): left out, not interpolated")
    for i, w in enumerate(res.get("windows", [])):
        print(f"  window {i}: {w['t_start_s']:.1f}-{w['t_end_s']:.1f} s  RMSE {w['rmse_deg']:.2f}  "
              f"aligned {w['rmse_offset_aligned_deg']:.2f}  r {w['pearson_r']:.4f}")
    return 0
