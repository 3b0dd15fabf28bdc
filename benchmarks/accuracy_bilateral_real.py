"""Both knees at once on the real walk ../shared/data/real/gaittoolbox-S02-walk (Xsens MTw on both
legs, 100 Hz, Vicon reference for both knees over 9.5 s). Not redistributable: run where
../shared is present.

    python benchmarks/accuracy_bilateral_real.py [--shared ../shared]

For each shank placement (mid-shank, near the ankle) ``kneetrack process --side both`` runs on the
four sensor files as a user would (calibration from the motion), and each leg is compared with
``kneetrack process --thigh --shank --side LEG`` on that leg's pair: the angles must be the same,
and so their scores against the reference (``kneetrack.evaluation.compare``). Then the left-right
symmetry: for every stride pair the bilateral run found (``symmetry.pairs``), the peak swing and
stance flexion and the range of motion of the estimate and of the reference in the same stride
windows (the left stride's for the left knee, the right stride's for the right), both by one function,
``kneetrack.symmetry.window_metrics`` (the definition of kneetrack.strides; it is checked to give the
estimate's values of the symmetry output). The difference of a metric is right - left per stride pair;
the table gives its mean over the pairs inside the reference's window (the symmetry's recording-level
``difference`` over those pairs) for the estimate and the reference, and the error of the estimate's
(the issue's target: within 2 deg). Why the near-ankle pair misses: bilateral_peak_diagnostics.py.
Last, the legs as if their loggers shared no clock (the right leg's clock 3.21 s ahead): the offset
the turn of the walk gives (kneetrack.io.legs_sync) against the shared clock's.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from kneetrack.evaluation import compare
from kneetrack.io.legs_sync import legs_offset_from_turns
from kneetrack.io.loaders import read_recording
from kneetrack.symmetry import window_metrics

THIGHS = {"left": "00B40C45", "right": "00B40C3C"}
SHANKS = {"mid-shank": {"left": "00B40BA5", "right": "00B40C35"},
          "near ankle": {"left": "00B40C44", "right": "00B40C47"}}
DEFINITION = ("per stride pair, right - left of each knee's metric over its own stride (peak swing: the "
              "maximum from 40 % of the stride resampled to 0-100 %; peak stance: the largest local maximum "
              "up to 40 %; range of motion: max - min), averaged over the pairs inside the reference's window; "
              "the estimate and the reference by the same function (kneetrack.symmetry.window_metrics)")


def _file(d: Path, sensor: str) -> str:
    return str(d / f"S02-Trial-Walk-1-000_{sensor}.txt")


def _run(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "kneetrack.cli", "process", *args], check=True,
                          capture_output=True, text=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    here = Path(__file__).resolve().parents[1]
    ap.add_argument("--shared", default=str(here.parent / "shared"))
    d = Path(ap.parse_args().shared) / "data" / "real" / "gaittoolbox-S02-walk"
    if not d.is_dir():
        sys.exit(f"{d} not found: this benchmark needs the (non-redistributable) validation data.")
    ref = pd.read_csv(d / "reference.csv")
    t_ref = ref["t_s"].to_numpy()
    tmp = Path(tempfile.mkdtemp(prefix="kt-bilateral-"))
    acc_rows, sym_rows, pair_rows, turn_rows = [], [], [], []
    deviation = 0.0  # largest difference between window_metrics on the written angle and the symmetry's values
    for where, shanks in SHANKS.items():
        out = tmp / f"both_{where.replace(' ', '_')}.csv"
        proc = _run(["--side", "both", "--left-thigh", _file(d, THIGHS["left"]), "--left-shank", _file(d, shanks["left"]),
                     "--right-thigh", _file(d, THIGHS["right"]), "--right-shank", _file(d, shanks["right"]),
                     "-o", str(out), "--json"])
        summary = json.loads(proc.stdout)
        both = pd.read_csv(out)
        for leg in ("left", "right"):
            one_out = tmp / f"{leg}_{where.replace(' ', '_')}.csv"
            _run(["--thigh", _file(d, THIGHS[leg]), "--shank", _file(d, shanks[leg]), "--side", leg, "-o", str(one_out)])
            one = pd.read_csv(one_out)
            a_both = both[f"knee_flexion_{leg}_deg"].to_numpy()
            a_ref = ref[f"knee_flexion_{leg}_deg"].to_numpy()
            m_both = compare(both["t"].to_numpy(), a_both, t_ref, a_ref)
            m_one = compare(one["t"].to_numpy(), one["knee_flexion_deg"].to_numpy(), t_ref, a_ref)
            same = len(one) == len(both) and np.allclose(one["t"].to_numpy(), both["t"].to_numpy())
            max_diff = float(np.max(np.abs(one["knee_flexion_deg"].to_numpy() - a_both))) if same else float("nan")
            acc_rows.append((where, leg, m_one, m_both, max_diff))
        t_est = both["t"].to_numpy()
        diffs: dict[str, list[tuple[float, float]]] = {}
        for q in summary["symmetry"]["pairs"]:
            lw = (q["t_start_s"], q["left_t_end_s"])
            rw = (q["right_t_start_s"], q["right_t_start_s"] + q["metrics"]["stride_time_s"]["right"])
            est_l = window_metrics(t_est, both["knee_flexion_left_deg"].to_numpy(), *lw)
            est_r = window_metrics(t_est, both["knee_flexion_right_deg"].to_numpy(), *rw)
            for leg, est in (("left", est_l), ("right", est_r)):  # the symmetry output's own values
                deviation = max(deviation, *(abs(est[m] - q["metrics"][m][leg]) for m in est))
            ref_l = window_metrics(t_ref, ref["knee_flexion_left_deg"].to_numpy(), *lw)
            ref_r = window_metrics(t_ref, ref["knee_flexion_right_deg"].to_numpy(), *rw)
            if ref_l is None or ref_r is None:
                continue
            md = {m: (est_r[m] - est_l[m], ref_r[m] - ref_l[m]) for m in ref_l}
            for m, v in md.items():
                diffs.setdefault(m, []).append(v)
            pair_rows.append((where, lw, rw, md))
        sym_rows.append((where, summary["symmetry"]["strides"], diffs))
        legs = {leg: read_recording(thigh=_file(d, THIGHS[leg]), shank=_file(d, shanks[leg]), side=leg)[0]
                for leg in ("left", "right")}
        lr, rr = legs["left"], legs["right"]
        turn = legs_offset_from_turns(lr.t_s, lr.thigh_acc_m_s2, lr.thigh_gyr_rad_s, rr.t_s + 3.21,
                                      rr.thigh_acc_m_s2, rr.thigh_gyr_rad_s)
        turn_rows.append((where, turn))

    print("Both knees, real walk (gaittoolbox S02, Xsens MTw 100 Hz on both legs, Vicon reference for both knees, "
          "9.5 s), calibration from the motion.\n")
    print("| shank sensors | leg | one-leg RMSE° | bilateral RMSE° | one-leg offset-aligned° | bilateral offset-aligned° "
          "| one-leg r | bilateral r | largest angle difference° |")
    print("|---|---|---|---|---|---|---|---|---|")
    for where, leg, a, b, md in acc_rows:
        print(f"| {where} | {leg} | {a['rmse_deg']:.2f} | {b['rmse_deg']:.2f} | {a['rmse_offset_aligned_deg']:.2f} | "
              f"{b['rmse_offset_aligned_deg']:.2f} | {a['pearson_r']:.4f} | {b['pearson_r']:.4f} | {md:.2g} |")
    print("\nLeft-right differences (right - left) in the stride pairs inside the reference's window: the estimate "
          "against the reference, in the same stride windows (target: within 2 deg). The difference: "
          f"{DEFINITION}; on the estimate it gives the symmetry output's values within {deviation:.1g} deg.\n")
    print("| shank sensors | strides L/R (paired) | metric | pairs | mean diff est° | mean diff ref° | error of the "
          "mean diff° | largest per-pair error° |")
    print("|---|---|---|---|---|---|---|---|")
    for where, n, diffs in sym_rows:
        for m, v in diffs.items():
            arr = np.array(v)
            err = arr[:, 0] - arr[:, 1]
            print(f"| {where} | {n['left']}/{n['right']} ({n['paired']}) | {m} | {len(arr)} | {arr[:, 0].mean():+.2f} | "
                  f"{arr[:, 1].mean():+.2f} | {err.mean():+.2f} | {np.max(np.abs(err)):.2f} |")
    print("\nLegs as if on separate clocks (right clock 3.21 s ahead), aligned by the walk's turn:\n")
    print("| shank sensors | offset error ms | correlation r | peak turn rate rad/s |")
    print("|---|---|---|---|")
    for where, turn in turn_rows:
        print(f"| {where} | {1000 * (turn['offset_s'] + 3.21):+.0f} | {turn['r']:.3f} | {turn['peak_turn_rate_rad_s']:.2f} |")
    print("\nPer pair (right - left, estimate / reference):\n")
    for where, lw, rw, md in pair_rows:
        cells = ", ".join(f"{m.replace('_flexion_deg', '').replace('_deg', '')} {e:+.1f}/{r:+.1f}"
                          for m, (e, r) in md.items())
        print(f"- {where}: left {lw[0]:.2f}-{lw[1]:.2f} s, right {rw[0]:.2f}-{rw[1]:.2f} s: {cells}")


if __name__ == "__main__":
    main()
