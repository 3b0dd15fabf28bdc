"""Why the left-right difference of peak swing flexion misses the reference's on the near-ankle shank
sensors of the gaittoolbox S02 walk (and not on the mid-shank ones). Needs ../shared (not
redistributable).

    python benchmarks/bilateral_peak_diagnostics.py [--shared ../shared]

The stride windows are those of the bilateral run (``process_bilateral``, calibration from the motion,
what ``kneetrack process --side both`` does); every series is scored in them by one function,
``kneetrack.symmetry.window_metrics`` (the definition of kneetrack.strides). The difference of a
metric is right - left per stride pair, averaged over the pairs inside the reference's window; its
error is that of the estimate minus that of the reference.

1. Which peak, which leg: per leg the mean error (estimate - reference) of the swing and stance peaks,
   and the error of the left-right difference, for angles that do not share our estimator's parts:
   ours; the same hinge angle from the Xsens on-board (magnetometer-aided) filter's verticals with our
   axes; the reference's own definition of flexion (the dominant axis of the relative rotation) on the
   two IMUs (real_reference_diagnostics.py, check 5), which uses neither our filter nor our axes; and,
   near the ankle, ours with the ankle sensor's flexion axis carried over from the mid-shank sensor on
   the same shank (the rotation between the two found from their gyros), which removes the ankle
   sensor's own axis estimate.
2. Peak picking, pairing, time: the same error with each leg's own strides inside the reference's
   window (no pairing), with every swing peak of the continuous curves (no strides), and with the
   reference 2 samples later (the lag of the data README).
3. Gain: per leg the slope and offset of ours on the reference (IMU 2 samples later), and the error of
   the swing difference they predict at the mean reference peaks.
4. Rigid shank: two sensors on one rigid segment measure the same angular velocity (in their own
   frames: one constant rotation apart), wherever they sit. Per leg, the ankle sensor's rate against
   the mid-shank sensor's after the best rotation: the scale, the rms residual, and the shank rotation
   about the flexion axis the ankle sensor sees more than the mid-shank one from the start of each
   paired stride to its swing peak.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.integrate import cumulative_trapezoid
from scipy.signal import find_peaks

from kneetrack.bilateral import BilateralRecording
from kneetrack.bilateral_pipeline import process_bilateral
from kneetrack.calibration import Calibration
from kneetrack.io.loaders import read_recording
from kneetrack.pipeline import process
from kneetrack.symmetry import window_metrics

sys.path.insert(0, str(Path(__file__).parent))
from real_reference_diagnostics import onboard_angle_deg, reference_definition_angle_deg

THIGHS = {"left": "00B40C45", "right": "00B40C3C"}
SHANKS = {"mid-shank": {"left": "00B40BA5", "right": "00B40C35"},
          "near ankle": {"left": "00B40C44", "right": "00B40C47"}}
LEGS = ("left", "right")
SWING, STANCE = "peak_swing_flexion_deg", "peak_stance_flexion_deg"
LAG_S = 0.02  # the IMUs trail the reference by ~2 samples (data README)


def _file(d: Path, sensor: str) -> str:
    return str(d / f"S02-Trial-Walk-1-000_{sensor}.txt")


def _kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation R that best maps rows of ``a`` onto rows of ``b`` (b ~ a R^T)."""
    u, _, vt = np.linalg.svd(a.T @ b)
    return vt.T @ np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))]) @ u.T


def _windows(pairs: list[dict], leg: str) -> list[tuple[float, float]]:
    if leg == "left":
        return [(q["t_start_s"], q["left_t_end_s"]) for q in pairs]
    return [(q["right_t_start_s"], q["right_t_start_s"] + q["metrics"]["stride_time_s"]["right"]) for q in pairs]


def _leg_errors(t: np.ndarray, est: np.ndarray, t_ref: np.ndarray, ref: np.ndarray,
                windows: list[tuple[float, float]], shift_s: float = 0.0) -> dict[str, np.ndarray]:
    """Per window: estimate - reference of the swing and stance peaks (NaN where the reference ends)."""
    out = {SWING: [], STANCE: []}
    for t0, t1 in windows:
        me, mr = window_metrics(t, est, t0, t1), window_metrics(t_ref + shift_s, ref, t0, t1)
        for m in out:
            out[m].append(me[m] - mr[m] if me and mr else np.nan)
    return {m: np.array(v) for m, v in out.items()}


def _lr(err: dict[str, dict[str, np.ndarray]], m: str) -> float:
    ok = np.isfinite(err["left"][m]) & np.isfinite(err["right"][m])
    return float(np.mean(err["right"][m][ok] - err["left"][m][ok]))


def _carried_axis_calibration(mid_cal: Calibration, own_cal: Calibration, rot: np.ndarray) -> Calibration:
    """The ankle pair's calibration with its shank frame taken from the mid-shank sensor's: v_mid = R^T v_ankle."""
    return Calibration(np.asarray(own_cal.R_jcs_thigh), np.asarray(mid_cal.R_jcs_shank) @ rot.T, side=own_cal.side,
                       quality=dict(own_cal.quality), source="motion", gyr_bias_thigh_rad_s=own_cal.gyr_bias_thigh_rad_s,
                       gyr_bias_shank_rad_s=own_cal.gyr_bias_shank_rad_s)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(Path(__file__).resolve().parents[2] / "shared"))
    d = Path(ap.parse_args().shared) / "data" / "real" / "gaittoolbox-S02-walk"
    if not d.is_dir():
        sys.exit(f"{d} not found: this benchmark needs the (non-redistributable) validation data.")
    ref = pd.read_csv(d / "reference.csv")
    t_ref = ref["t_s"].to_numpy()
    r = {leg: ref[f"knee_flexion_{leg}_deg"].to_numpy() for leg in LEGS}
    runs, recs = {}, {}
    for where, shanks in SHANKS.items():
        recs[where] = {leg: read_recording(thigh=_file(d, THIGHS[leg]), shank=_file(d, shanks[leg]), side=leg)[0]
                       for leg in LEGS}
        runs[where] = process_bilateral(BilateralRecording(recs[where]["left"], recs[where]["right"]))
    rots = {leg: _kabsch(*(recs[w][leg].shank_gyr_rad_s[np.linalg.norm(recs["mid-shank"][leg].shank_gyr_rad_s, axis=1)
                                                         > 0.5] for w in SHANKS)) for leg in LEGS}

    rows1, rows2, rows3 = [], [], []
    for where, res in runs.items():
        t = res.t_s
        win = {leg: _windows(res.symmetry["pairs"], leg) for leg in LEGS}
        sources = {"ours": {leg: res.leg(leg).knee_flexion_deg for leg in LEGS},
                   "Xsens on-board filter, our axes": {
                       leg: onboard_angle_deg(d, recs[where][leg], THIGHS[leg], SHANKS[where][leg], res.leg(leg))
                       for leg in LEGS},
                   "reference's definition on the IMUs": {
                       leg: reference_definition_angle_deg(recs[where][leg], res.leg(leg).calibration, r[leg])
                       for leg in LEGS}}
        if where == "near ankle":
            sources["ours, ankle sensor's axis from the mid-shank sensor"] = {
                leg: process(recs[where][leg], calibration=_carried_axis_calibration(
                    runs["mid-shank"].leg(leg).calibration, res.leg(leg).calibration, rots[leg])).knee_flexion_deg
                for leg in LEGS}
        for name, angles in sources.items():
            err = {leg: _leg_errors(t, angles[leg], t_ref, r[leg], win[leg]) for leg in LEGS}
            rows1.append((where, name, *(np.nanmean(err[leg][SWING]) for leg in LEGS), _lr(err, SWING),
                          *(np.nanmean(err[leg][STANCE]) for leg in LEGS), _lr(err, STANCE)))
        ours = sources["ours"]
        # 2. definitions
        defs = {"stride pairs (the benchmark's)": _lr({leg: _leg_errors(t, ours[leg], t_ref, r[leg], win[leg])
                                                        for leg in LEGS}, SWING)}
        own = {}
        for leg in LEGS:
            w = [(s["t_start_s"], s["t_end_s"]) for s in res.strides[leg]["items"]]
            own[leg] = np.nanmean(_leg_errors(t, ours[leg], t_ref, r[leg], w)[SWING])
        defs["each leg's own strides (not paired)"] = own["right"] - own["left"]
        peaks = {}
        for leg in LEGS:
            e = np.interp(t_ref, t, ours[leg])
            pr, _ = find_peaks(r[leg], height=35.0, distance=80)
            pe, _ = find_peaks(e, height=35.0, distance=80)
            matched = [e[pe[np.argmin(np.abs(pe - i))]] - r[leg][i] for i in pr
                       if len(pe) and np.min(np.abs(pe - i)) <= 10]
            peaks[leg] = (float(np.mean(matched)), len(matched))
        defs[f"every swing peak, no strides ({peaks['left'][1]} left, {peaks['right'][1]} right)"] = \
            peaks["right"][0] - peaks["left"][0]
        defs["stride pairs, reference 2 samples later"] = _lr(
            {leg: _leg_errors(t, ours[leg], t_ref, r[leg], win[leg], LAG_S) for leg in LEGS}, SWING)
        rows2 += [(where, k, v) for k, v in defs.items()]
        # 3. gain
        fit, predicted = {}, 0.0
        for leg, sign in (("left", -1.0), ("right", 1.0)):
            e = np.interp(t_ref + LAG_S, t, ours[leg])
            g, o = np.polyfit(r[leg], e, 1)
            p = np.mean([window_metrics(t_ref, r[leg], *w)[SWING] for w in win[leg] if window_metrics(t_ref, r[leg], *w)])
            fit[leg] = (g, o, p)
            predicted += sign * ((g - 1.0) * p + o)
        rows3.append((where, fit, predicted, rows1[-len(sources)][4]))

    print("1. Error (estimate - reference) of the peaks in the stride pairs inside the reference, per leg, and of "
          "the left-right difference (right - left), deg\n")
    print("| shank sensors | angle | swing left° | swing right° | swing difference° | stance left° | stance right° | "
          "stance difference° |")
    print("|---|---|---|---|---|---|---|---|")
    for row in rows1:
        print(f"| {row[0]} | {row[1]} | " + " | ".join(f"{v:+.2f}" for v in row[2:]) + " |")
    print("\n2. The error of the swing difference (ours) with other definitions of the difference\n")
    print("| shank sensors | definition | error of the swing difference° |\n|---|---|---|")
    for where, k, v in rows2:
        print(f"| {where} | {k} | {v:+.2f} |")
    print("\n3. Gain: slope and offset of ours on the reference, per leg, and the swing-difference error they predict "
          "at the mean reference swing peak of the pairs\n")
    print("| shank sensors | left slope | left offset° | right slope | right offset° | predicted error° | measured° |")
    print("|---|---|---|---|---|---|---|")
    for where, fit, predicted, measured in rows3:
        print(f"| {where} | {fit['left'][0]:.3f} | {fit['left'][1]:+.2f} | {fit['right'][0]:.3f} | "
              f"{fit['right'][1]:+.2f} | {predicted:+.2f} | {measured:+.2f} |")
    print("\n4. Two sensors on one shank: the ankle sensor's rate against the mid-shank sensor's (best rotation)\n")
    print("| leg | scale | rms residual °/s | rms rate °/s | ankle minus mid-shank rotation, stride start to swing peak° |")
    print("|---|---|---|---|---|")
    for leg in LEGS:
        wm, wa = recs["mid-shank"][leg].shank_gyr_rad_s, recs["near ankle"][leg].shank_gyr_rad_s
        moving = np.linalg.norm(wm, axis=1) > 0.5
        wm_a = wm @ rots[leg].T
        scale = np.sum(wa[moving] * wm_a[moving]) / np.sum(wm_a[moving] ** 2)
        resid = np.degrees(np.sqrt(np.mean(np.sum((wa[moving] - wm_a[moving]) ** 2, axis=1))))
        rms = np.degrees(np.sqrt(np.mean(np.sum(wm[moving] ** 2, axis=1))))
        j = np.asarray(runs["mid-shank"].leg(leg).calibration.flexion_axis_shank, float)
        t = runs["mid-shank"].t_s
        extra = np.degrees(cumulative_trapezoid(wa @ (rots[leg] @ j) - wm @ j, t, initial=0.0))
        res = runs["near ankle"]
        cells = []
        for t0, t1 in _windows(res.symmetry["pairs"], leg):
            i0, i1 = np.searchsorted(t, [t0, t1])
            k = i0 + (i1 - i0) * 40 // 100
            ip = k + int(np.argmax(res.leg(leg).knee_flexion_deg[k:i1 + 1]))
            cells.append(f"{extra[ip] - extra[i0]:+.1f}")
        print(f"| {leg} | {scale:.3f} | {resid:.0f} | {rms:.0f} | {', '.join(cells)} |")


if __name__ == "__main__":
    main()
