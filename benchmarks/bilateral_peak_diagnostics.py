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
   and the error of the left-right difference, for angles that share fewer and fewer of our estimator's parts:
   ours; the same hinge angle from the Xsens on-board (magnetometer-aided) filter's verticals with our
   axes; the reference's own definition of flexion (the dominant axis of the relative rotation) on the
   two IMUs (real_reference_diagnostics.py, check 5), which projects on its own axis (ours only align the
   headings); ours with each accelerometer moved to the knee centre by the rigid-body lever-arm terms
   (the lever arms the calibration from the motion fits); and, near the ankle, ours with the ankle sensor's flexion axis
   carried over from the mid-shank sensor on the same shank (the rotation between the two found from
   their gyros), which removes the ankle sensor's own axis estimate.
2. Peak picking, pairing, time: the same error with each leg's own strides inside the reference's
   window (no pairing), with every swing peak of the continuous curves (no strides), and with the
   reference 2 samples later (the lag of the data README).
3. Gain: per leg the slope and offset of ours on the reference (IMU 2 samples later), and the error of
   the swing difference they predict at the mean reference peaks.
4. Rigid shank: two sensors on one rigid segment measure the same angular velocity (in their own
   frames: one constant rotation apart), wherever they sit. Per leg, the ankle sensor's rate against
   the mid-shank sensor's after the best rotation (below 6 Hz): the scale and the rms residual; then,
   over the walk, the ankle pair's angle minus the mid-shank pair's against what the two shank gyros
   alone integrate differently about the flexion axis (a one-axis integral: it ignores the other axes).
5. The lever arms of table 1's knee-centre accelerations, and what they do to each leg's RMSE.
6. Accelerometers or gyros: the ankle-minus-mid-shank angle with VQF's accelerometer time constant at
   1, 3 and 10 s (a pull of the accelerometers grows as the constant shrinks; an error of the
   integrated rotation lasts longer as it grows), and the relative rotation of the two shank sensors
   integrated from their gyros alone (zero on a rigid shank, whatever the motion).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.integrate import cumulative_trapezoid
from scipy.signal import butter, filtfilt, find_peaks
from scipy.spatial.transform import Rotation

from kneetrack.bilateral import BilateralRecording
from kneetrack.bilateral_pipeline import process_bilateral
from kneetrack.calibration import Calibration
from kneetrack.estimators.fusion.motion_axes import segment_rotation
from kneetrack.evaluation import compare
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
SPANS_S = ((0, 10), (11, 13), (13, 15), (15, 17), (17, 19), (19, 21), (22.5, 25))  # standing, the walk, standing


def _lowpass(x: np.ndarray, rate_hz: float = 100.0, cutoff_hz: float = 6.0) -> np.ndarray:
    b, a = butter(2, cutoff_hz / (rate_hz / 2))
    return filtfilt(b, a, x, axis=0)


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


def _carried_axis_calibration(rec, mid_cal: Calibration, own_cal: Calibration, rot: np.ndarray) -> Calibration:
    """The ankle pair's calibration with the shank's flexion axis carried over from the mid-shank sensor
    (``rot`` maps mid-shank sensor coordinates to the ankle sensor's); the rest built as the calibration from
    the motion builds it (the segment frame from the axis and the standing vertical)."""
    j = rot @ np.asarray(mid_cal.flexion_axis_shank, float)
    own_r = np.asarray(own_cal.R_jcs_shank)
    r2 = segment_rotation(np.sign(j @ own_r[0]) * j, rec.shank_acc_m_s2[:1000].mean(0))
    r2 = np.diag([np.sign(r2[1] @ own_r[1])] * 2 + [1.0]) @ r2
    return Calibration(np.asarray(own_cal.R_jcs_thigh), r2, side=own_cal.side, quality=dict(own_cal.quality),
                       source="motion", gyr_bias_thigh_rad_s=own_cal.gyr_bias_thigh_rad_s,
                       gyr_bias_shank_rad_s=own_cal.gyr_bias_shank_rad_s)


def _at_knee_centre(rec, cal: Calibration):
    """The recording with each accelerometer moved to the knee centre, as a rigid segment would have it:
    f_knee = f_sensor + alpha x r + omega x (omega x r), r the lever arm the calibration from the motion
    fitted (along the standing vertical: docs/method.md, the sign test), alpha by central differences."""
    arms = cal.quality["knee_lever_arm_m"]
    new = {}
    for seg, arm in zip(("thigh", "shank"), arms):
        acc, gyr = rec.acc(seg), rec.gyr(seg)
        up = acc[:1000].mean(0)
        r_m = arm * up / np.linalg.norm(up)
        alpha = np.gradient(gyr, rec.t_s, axis=0)
        new[f"{seg}_acc_m_s2"] = acc + np.cross(alpha, r_m) + np.cross(gyr, np.cross(gyr, r_m))
    return dataclasses.replace(rec, **new)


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
    rots = {}  # mid-shank sensor -> ankle sensor coordinates, from their rates below 6 Hz
    for leg in LEGS:
        low = [_lowpass(recs[w][leg].shank_gyr_rad_s) for w in SHANKS]
        moving = np.linalg.norm(low[0], axis=1) > 0.5
        rots[leg] = _kabsch(low[0][moving], low[1][moving])

    rows1, rows2, rows3, rows5 = [], [], [], []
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
        moved = {leg: _at_knee_centre(recs[where][leg], res.leg(leg).calibration) for leg in LEGS}
        at_knee = process_bilateral(BilateralRecording(moved["left"], moved["right"]), analysis="none")
        sources["ours, accelerometers moved to the knee centre"] = {leg: at_knee.leg(leg).knee_flexion_deg
                                                                    for leg in LEGS}
        for leg in LEGS:
            rows5.append((where, leg, res.leg(leg).calibration.quality["knee_lever_arm_m"],
                          *(compare(t, a, t_ref, r[leg])["rmse_offset_aligned_deg"]
                            for a in (res.leg(leg).knee_flexion_deg, at_knee.leg(leg).knee_flexion_deg))))
        if where == "near ankle":
            sources["ours, ankle sensor's axis from the mid-shank sensor"] = {
                leg: process(recs[where][leg], calibration=_carried_axis_calibration(
                    recs[where][leg], runs["mid-shank"].leg(leg).calibration, res.leg(leg).calibration,
                    rots[leg])).knee_flexion_deg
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
    _rigid_shank(recs, runs, rots)
    print("\n5. The accelerometers moved to the knee centre: the lever arms (thigh, shank; knee centre from the "
          "sensor along its standing vertical) and each leg's offset-aligned RMSE against the reference\n")
    print("| shank sensors | leg | lever arms m | RMSE as is° | RMSE at the knee centre° |\n|---|---|---|---|---|")
    for where, leg, arms, a, b in rows5:
        print(f"| {where} | {leg} | {arms[0]:+.2f}, {arms[1]:+.2f} | {a:.2f} | {b:.2f} |")
    _time_constant_and_rotation(recs, runs, rots)


def _rigid_shank(recs: dict, runs: dict, rots: dict) -> None:
    print("\n4. Two sensors on one shank, below 6 Hz: the angle between the ankle sensor's flexion axis and the "
          "mid-shank sensor's carried over; the ankle sensor's rate against the mid-shank sensor's after the "
          "best rotation (scale, rms residual, its part about each mid-shank sensor axis, x along the shank), and "
          "over the walk the ankle pair's angle minus the mid-shank pair's (ours) against the shank's rotation about "
          "the flexion axis the ankle sensor's gyro integrates more than the mid-shank's (the gyros alone)\n")
    print("| leg | own vs carried axis ° | scale | rms residual °/s (x, y, z) | rms rate °/s | " + " | ".join(
        f"{a:g}-{b:g} s angle / gyros°" for a, b in SPANS_S) + " |")
    print("|---|---|---|---|---|" + "---|" * len(SPANS_S))
    for leg in LEGS:
        wm, wa = (_lowpass(recs[w][leg].shank_gyr_rad_s - recs[w][leg].shank_gyr_rad_s[:1000].mean(0)) for w in SHANKS)
        moving = np.linalg.norm(wm, axis=1) > 0.5
        wm_a = wm @ rots[leg].T
        scale = np.sum(wa[moving] * wm_a[moving]) / np.sum(wm_a[moving] ** 2)
        resid = np.degrees(np.sqrt(np.mean((wa[moving] @ rots[leg] - wm[moving]) ** 2, axis=0)))
        rms = np.degrees(np.sqrt(np.mean(np.sum(wm[moving] ** 2, axis=1))))
        j = np.asarray(runs["mid-shank"].leg(leg).calibration.flexion_axis_shank, float)
        t = runs["mid-shank"].t_s
        raw = {w: recs[w][leg].shank_gyr_rad_s - recs[w][leg].shank_gyr_rad_s[:1000].mean(0) for w in SHANKS}
        gyros = np.degrees(cumulative_trapezoid(raw["near ankle"] @ (rots[leg] @ j) - raw["mid-shank"] @ j, t,
                                                initial=0.0))
        angle = runs["near ankle"].leg(leg).knee_flexion_deg - runs["mid-shank"].leg(leg).knee_flexion_deg
        cells = []
        for a, b in SPANS_S:
            m = (t >= a) & (t < b)
            cells.append(f"{angle[m].mean():+.2f} / {gyros[m].mean():+.2f}")
        own = np.asarray(runs["near ankle"].leg(leg).calibration.flexion_axis_shank, float)
        apart = np.degrees(np.arccos(min(1.0, abs(own @ (rots[leg] @ j)))))
        print(f"| {leg} | {apart:.1f} | {scale:.3f} | {np.linalg.norm(resid):.0f} ({resid[0]:.0f}, {resid[1]:.0f}, {resid[2]:.0f}) | "
              f"{rms:.0f} | " + " | ".join(cells) + " |")


def _relative_rotation_deg(w_mid: np.ndarray, w_ankle_in_mid: np.ndarray, dt_s: float) -> np.ndarray:
    """Rotation vectors (deg, mid-shank sensor frame) of the ankle sensor's gyro-integrated orientation
    relative to the mid-shank sensor's, both from the first sample (a rigid shank: zero throughout)."""
    out = np.zeros((len(w_mid), 3))
    rm = ra = Rotation.identity()
    for k in range(1, len(w_mid)):  # a diagnostic, not a product loop
        rm = rm * Rotation.from_rotvec(0.5 * (w_mid[k - 1] + w_mid[k]) * dt_s)
        ra = ra * Rotation.from_rotvec(0.5 * (w_ankle_in_mid[k - 1] + w_ankle_in_mid[k]) * dt_s)
        out[k] = (rm.inv() * ra).as_rotvec()
    return np.degrees(out)


def _time_constant_and_rotation(recs: dict, runs: dict, rots: dict) -> None:
    print("\n6. Accelerometers or gyros? The ankle pair's angle minus the mid-shank pair's (ours) with VQF's "
          "accelerometer time constant at 1, 3 (ours) and 10 s; and the two shank sensors' orientations integrated "
          "from their gyros alone (biases of the first standing removed, the ankle sensor's rates turned into the "
          "mid-shank sensor's frame): their relative rotation, about the shank's long axis / the flexion axis, "
          "which a rigid shank keeps at zero\n")
    print("| leg | angle or rotation | " + " | ".join(f"{a:g}-{b:g} s°" for a, b in SPANS_S[1:]) + " |")
    print("|---|---|" + "---|" * (len(SPANS_S) - 1))
    for leg in LEGS:
        t = runs["mid-shank"].t_s
        spans = [(t >= a) & (t < b) for a, b in SPANS_S[1:]]
        for tau in (1.0, 3.0, 10.0):
            p = {"fusion": {"tau_acc_s": tau}}
            diff = (process(recs["near ankle"][leg], params=p).knee_flexion_deg
                    - process(recs["mid-shank"][leg], params=p).knee_flexion_deg)
            print(f"| {leg} | angle, time constant {tau:g} s | " + " | ".join(f"{diff[m].mean():+.2f}" for m in spans) + " |")
        w = {k: recs[k][leg].shank_gyr_rad_s - recs[k][leg].shank_gyr_rad_s[:1000].mean(0) for k in SHANKS}
        e = _relative_rotation_deg(w["mid-shank"], w["near ankle"] @ rots[leg], float(np.median(np.diff(t))))
        j = np.asarray(runs["mid-shank"].leg(leg).calibration.flexion_axis_shank, float)
        x = recs["mid-shank"][leg].shank_acc_m_s2[:1000].mean(0)
        x = x - (x @ j) * j
        x /= np.linalg.norm(x)
        print(f"| {leg} | gyros, about the long axis / the flexion axis | " + " | ".join(
            f"{e[m].mean(0) @ x:+.1f} / {e[m].mean(0) @ j:+.1f}" for m in spans) + " |")


if __name__ == "__main__":
    main()
