"""Why the real walk (gaittoolbox S02) stays above 3 deg: what the gyroscopes allow at best.

    python benchmarks/real_reference_diagnostics.py [--shared ../shared]

Three checks, none of which uses our estimator:
1. Gyro scale and clock: the subject turns round once (walk straight and back). The heading
   change of every sensor from gyro integration (VQF 6-D) between the standing periods
   before and after must be ~180 deg; the Xsens on-board (magnetometer-aided) orientation
   gives the heading change independently.
2. The amplitude the reference implies: the reference is regressed on the running integrals
   of all six gyro components plus an offset and a linear drift. For a rigid hinge the two
   coefficient vectors are the flexion axes, of unit length; a norm below 1 means the
   reference moves less than the sensors turn.
3. The best any rigid-hinge gyro estimate can do: unit flexion axes fitted *to the
   reference* (the integrated relative rate about them, with offset and drift fitted too),
   scored like the accuracy benchmark (the paper's offset at the minima). An estimator that
   does not know the reference cannot expect to beat this floor.
4. Whether those fitted axes are hinge axes: the angle between them and the axes the hinge
   constraint itself gives (Seel 2012, our calibration from the motion), the hinge residual of
   both, and the amplitude (regression slope on the reference) of the same rigid-hinge model
   with each. A slope above 1 means the gyros see the knee turn more than the reference does.
5. Whether it is the definition of flexion: the reference's own (the dominant axis of the
   relative rotation) applied to the two IMUs' relative orientation.
6. Whether it is our orientation filter: the same hinge angle (our axes, docs/method.md
   step 2) from the verticals of the Xsens on-board filter (magnetometer-aided, the
   manufacturer's) instead of ours, its slope on the reference, and the RMSE left after
   fitting slope and offset to the reference (what no scale error explains).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.integrate import cumulative_trapezoid
from scipy.optimize import least_squares
from vqf import VQF

from kneetrack.calibration import Calibration
from kneetrack.estimators.fusion.motion_axes import segment_rotation
from kneetrack.estimators.fusion.motion_calibration import calibrate_from_motion
from kneetrack.evaluation import compare, offset_by_minima
from kneetrack.io.loaders import read_recording
from kneetrack.pipeline import process

PAIRS = (("right", "00B40C3C", "00B40C35", "mid-shank"), ("right", "00B40C3C", "00B40C47", "near ankle"),
         ("left", "00B40C45", "00B40BA5", "mid-shank"), ("left", "00B40C45", "00B40C44", "near ankle"))
SENSORS = ("00B40C3C", "00B40C47", "00B40C35", "00B40C45", "00B40C44", "00B40BA5")
FIRST_REF_ROW = 1119  # raw row of the reference's first sample (data README)
LAG = 2  # samples the IMUs trail the reference (data README)


def _sensor_to_world(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices of scalar-first unit quaternions (N, 4)."""
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def _axis_in_world(q: np.ndarray, axis: int) -> np.ndarray:
    return _sensor_to_world(q)[:, :, axis]


def heading_change_deg(q: np.ndarray) -> float:
    """Turn of the sensor's z axis (horizontal while standing: x is along the segment) about
    the vertical, first 10 s of standing to the last 1 s."""
    v = _axis_in_world(q, 2)
    az = np.degrees(np.unwrap(np.arctan2(v[:, 1], v[:, 0])))
    return float(az[-100:].mean() - az[:1000].mean())


def _sph(a: float, b: float) -> np.ndarray:
    return np.array([np.cos(a) * np.cos(b), np.cos(a) * np.sin(b), np.sin(a)])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(Path(__file__).resolve().parents[2] / "shared"))
    d = Path(ap.parse_args().shared) / "data" / "real" / "gaittoolbox-S02-walk"
    if not d.is_dir():
        sys.exit(f"{d} not found: this benchmark needs the (non-redistributable) validation data.")
    ref = pd.read_csv(d / "reference.csv")

    print("1. Heading change over the walk (one turn), deg: gyro (VQF 6-D) vs Xsens on-board 9-D\n")
    print("| sensor | gyro | on-board |\n|---|---|---|")
    for sid in SENSORS:
        df = pd.read_csv(d / f"S02-Trial-Walk-1-000_{sid}.txt", comment="/")
        gyr = np.ascontiguousarray(df[["Gyr_X", "Gyr_Y", "Gyr_Z"]].to_numpy())
        acc = np.ascontiguousarray(df[["Acc_X", "Acc_Y", "Acc_Z"]].to_numpy())
        q6 = VQF(0.01).updateBatch(np.ascontiguousarray(gyr - gyr[:1000].mean(0)), acc)["quat6D"]
        q9 = df[["Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"]].to_numpy()
        print(f"| {sid} | {heading_change_deg(q6):.1f} | {heading_change_deg(q9):.1f} |")

    print("\n2.-3. Per pair: coefficient norms of the free regression (rigid hinge: 1), and the floor of a\n"
          "rigid-hinge gyro estimate with unit axes fitted to the reference (offset at the minima, deg)\n")
    print("| leg | shank sensor | thigh coef. norm | shank coef. norm | floor RMSE° | floor with a free scale° (scale) |")
    print("|---|---|---|---|---|---|")
    hinge_rows, definition_rows, filter_rows = [], [], []
    for side, th, sh, where in PAIRS:
        rec, _ = read_recording(thigh=str(d / f"S02-Trial-Walk-1-000_{th}.txt"),
                                shank=str(d / f"S02-Trial-Walk-1-000_{sh}.txt"), side=side)
        r = ref[f"knee_flexion_{side}_deg"].to_numpy()
        n, i0, dt = len(r), FIRST_REF_ROW + LAG, 1.0 / rec.sampling_rate_hz
        # the rates are at their time stamps (kneetrack.io.timing): integrated by the trapezoid rule
        I1, I2 = (np.degrees(cumulative_trapezoid(g[i0:i0 + n], dx=dt, axis=0, initial=0.0))
                  for g in (rec.thigh_gyr_rad_s, rec.shank_gyr_rad_s))
        t = np.arange(n) * dt
        A = np.c_[I1, I2, np.ones(n), t]
        c = np.linalg.lstsq(A, r, rcond=None)[0]
        base = np.c_[np.ones(n), t]

        def fitted(p: np.ndarray, scale: float = 1.0) -> np.ndarray:
            e = scale * (I1 @ _sph(p[0], p[1]) - I2 @ _sph(p[2], p[3]))
            return e + base @ np.linalg.lstsq(base, r - e, rcond=None)[0]

        rng = np.random.default_rng(0)
        best = min((least_squares(lambda p: fitted(p) - r, rng.uniform(-np.pi, np.pi, 4)) for _ in range(20)),
                   key=lambda o: o.cost)
        free = least_squares(lambda p: fitted(p[:4], p[4]) - r, np.r_[best.x, 1.0])
        e1, e2 = fitted(best.x), fitted(free.x[:4], free.x[4])
        rm1 = np.sqrt(np.mean((e1 - offset_by_minima(e1, r, 100.0) - r) ** 2))
        rm2 = np.sqrt(np.mean((e2 - offset_by_minima(e2, r, 100.0) - r) ** 2))
        print(f"| {side} | {where} | {np.linalg.norm(c[:3]):.3f} | {np.linalg.norm(c[3:6]):.3f} | {rm1:.2f} | "
              f"{rm2:.2f} ({free.x[4]:.3f}) |")

        cal = calibrate_from_motion(rec)  # our axes, as `kneetrack process` finds them
        hinge_rows.append(_axis_check(rec, cal, r, ref, side, where, _sph(*best.x[:2]), _sph(*best.x[2:]), e1, rm1,
                                      I1, I2, base))
        definition_rows.append(_reference_definition(rec, cal, r, ref, side, where))
        filter_rows.append(_onboard_filter(d, rec, th, sh, r, ref, side, where))

    print("\n4. Hinge-constraint axes (h, our calibration from the motion) vs the axes fitted to the reference (f):\n"
          "angle between them (thigh / shank); the shank's principal rate axis perpendicular to the standing vertical\n"
          "(p, another IMU-only estimate): its angle to h and to f; hinge residual, amplitude (slope on the reference)\n"
          "and RMSE of the rigid-hinge gyro model with h and f; and our estimator (kneetrack's pipeline) run with h and f,\n"
          "its RMSE and slope on the reference\n")
    print("| leg | shank sensor | angle h-f thigh / shank ° | shank p-h / p-f ° | hinge residual h / f °/s | "
          "gyro model slope h / f | gyro model RMSE h / f ° | kneetrack RMSE h / f ° | kneetrack slope h / f |")
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(hinge_rows))
    print("\n5. The reference's own definition of flexion on the IMUs: the relative rotation of the two sensors\n"
          "(VQF 6-D each, heading aligned through our flexion axes, 2 s smoothing), its rotation vector from the\n"
          "standing posture, projected on its dominant axis over the walk (as the reference does with Vicon)\n")
    print("| leg | shank sensor | slope on the reference | offset-aligned RMSE° | r |")
    print("|---|---|---|---|---|")
    print("\n".join(definition_rows))
    print("\n6. Our orientation filter or the sensors? The hinge angle with our axes from our filters' verticals\n"
          "(kneetrack process) and from the Xsens on-board filter's (9-D, magnetometer-aided): offset-aligned RMSE,\n"
          "slope on the reference, and the RMSE left after fitting slope and offset to the reference\n")
    print("| leg | shank sensor | ours RMSE° | ours slope | ours affine-fit RMSE° | on-board RMSE° | on-board slope | "
          "on-board affine-fit RMSE° |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(filter_rows))


def onboard_angle_deg(d: Path, rec, th: str, sh: str, res) -> np.ndarray:
    """The hinge angle (deg) with the axes of ``res`` (a ``kneetrack.pipeline.process`` result) from the
    verticals of the Xsens on-board filter (9-D, magnetometer-aided) of sensors ``th`` and ``sh``."""
    from kneetrack.estimators.fusion.estimator import flexion_from_sensor_verticals

    cal = res.calibration
    ups = []  # the world's up in each sensor frame: the third row of the sensor -> world matrix
    for sid in (th, sh):
        q = pd.read_csv(d / f"S02-Trial-Walk-1-000_{sid}.txt", comment="/")[["Quat_q0", "Quat_q1", "Quat_q2",
                                                                                 "Quat_q3"]].to_numpy()
        ups.append(_sensor_to_world(q)[:, 2, :])
    onboard = np.degrees(flexion_from_sensor_verticals(ups[0], ups[1], np.asarray(cal.R_jcs_thigh),
                                                       np.asarray(cal.R_jcs_shank))[0])
    return np.sign(np.corrcoef(onboard, res.knee_flexion_deg)[0, 1]) * onboard  # the same sign as ours


def _onboard_filter(d: Path, rec, th: str, sh: str, r: np.ndarray, ref: pd.DataFrame, side: str, where: str) -> str:
    res = process(rec)
    onboard = onboard_angle_deg(d, rec, th, sh, res)
    cells = []
    for est in (res.knee_flexion_deg, onboard):
        m = compare(res.t_s, est, ref["t_s"].to_numpy(), r)
        lagged = est[FIRST_REF_ROW + LAG: FIRST_REF_ROW + LAG + len(r)]
        A = np.c_[r, np.ones(len(r))]
        coef = np.linalg.lstsq(A, lagged, rcond=None)[0]
        cells.append(f"{m['rmse_offset_aligned_deg']:.2f} | {coef[0]:.3f} | "
                     f"{np.sqrt(np.mean((A @ coef - lagged) ** 2)):.2f}")
    return f"| {side} | {where} | " + " | ".join(cells) + " |"


def reference_definition_angle_deg(rec, cal: Calibration, r: np.ndarray) -> np.ndarray:
    """Check 5's angle (deg, on the IMU time base): the reference's definition of flexion (the dominant
    axis of the relative rotation over the reference's window ``r``) on the two IMUs' relative rotation
    (offline, whole-walk statistics: a diagnostic only)."""
    from scipy.ndimage import uniform_filter1d
    from scipy.spatial.transform import Rotation

    rots, axes = [], []
    for seg, j in (("thigh", cal.R_jcs_thigh[0]), ("shank", cal.R_jcs_shank[0])):
        f = VQF(1.0 / rec.sampling_rate_hz)
        f.setBiasEstimate(np.ascontiguousarray(getattr(cal, f"gyr_bias_{seg}_rad_s")), 0.2)
        q = f.updateBatch(np.ascontiguousarray(rec.gyr(seg)), np.ascontiguousarray(rec.acc(seg)))["quat6D"]
        rots.append(Rotation.from_quat(q[:, [1, 2, 3, 0]]))
        axes.append(rots[-1].apply(j))  # the flexion axis in the (drifting-heading) world frame
    (a1, a2), weight = axes, np.hypot(axes[0][:, 0], axes[0][:, 1]) * np.hypot(axes[1][:, 0], axes[1][:, 1])
    d = np.arctan2(a1[:, 1], a1[:, 0]) - np.arctan2(a2[:, 1], a2[:, 0])  # heading offset: the axes coincide
    d = np.arctan2(uniform_filter1d(np.sin(d) * weight, 200), uniform_filter1d(np.cos(d) * weight, 200))
    rel = rots[0].inv() * (Rotation.from_euler("z", d[:, None]) * rots[1])
    rv = (rel * rel[200:1000].mean().inv()).as_rotvec()  # from the standing posture
    walk = slice(FIRST_REF_ROW, FIRST_REF_ROW + len(r))
    flex = np.degrees(rv @ np.linalg.svd(rv[walk], full_matrices=False)[2][0])
    return flex * np.sign(np.corrcoef(flex[walk], r)[0, 1])


def _reference_definition(rec, cal: Calibration, r: np.ndarray, ref: pd.DataFrame, side: str, where: str) -> str:
    """Check 5 for one pair: a row of the table."""
    flex = reference_definition_angle_deg(rec, cal, r)
    m = compare(rec.t_s, flex, ref["t_s"].to_numpy(), r)
    lagged = flex[FIRST_REF_ROW + LAG: FIRST_REF_ROW + LAG + len(r)]
    return (f"| {side} | {where} | {np.polyfit(r, lagged, 1)[0]:.3f} | {m['rmse_offset_aligned_deg']:.2f} | "
            f"{m['pearson_r']:.4f} |")


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(a @ b)))))


def _axis_check(rec, cal: Calibration, r: np.ndarray, ref: pd.DataFrame, side: str, where: str, f1: np.ndarray,
                f2: np.ndarray, e_f: np.ndarray, rm_f: float, I1: np.ndarray, I2: np.ndarray,
                base: np.ndarray) -> str:
    """Check 4 for one pair: a row of the table."""
    h1, h2 = cal.R_jcs_thigh[0], cal.R_jcs_shank[0]
    e_h = I1 @ h1 - I2 @ h2
    e_h = np.sign(np.corrcoef(e_h, r)[0, 1]) * e_h
    e_h = e_h + base @ np.linalg.lstsq(base, r - e_h, rcond=None)[0]
    rm_h = np.sqrt(np.mean((e_h - offset_by_minima(e_h, r, 100.0) - r) ** 2))
    w1, w2 = rec.thigh_gyr_rad_s, rec.shank_gyr_rad_s
    mv = (np.linalg.norm(w1, axis=1) + np.linalg.norm(w2, axis=1)) > 0.5

    def hinge_rms_deg_s(a: np.ndarray, b: np.ndarray) -> float:
        res = np.linalg.norm(np.cross(w1[mv], a), axis=1) - np.linalg.norm(np.cross(w2[mv], b), axis=1)
        return float(np.degrees(np.sqrt(np.mean(res**2))))

    v2 = rec.shank_acc_m_s2[:1000].mean(0)
    v2 /= np.linalg.norm(v2)
    w2h = w2[mv] @ (np.eye(3) - np.outer(v2, v2))
    p2 = np.linalg.eigh(w2h.T @ w2h)[1][:, -1]

    def ours_with(j1: np.ndarray, j2: np.ndarray) -> float:  # the pipeline, the axes swapped in
        v1 = rec.thigh_acc_m_s2[:1000].mean(0)
        R1 = segment_rotation(np.sign(j1 @ h1) * j1, v1)
        R2 = segment_rotation(np.sign(j2 @ h2) * j2, rec.shank_acc_m_s2[:1000].mean(0))
        R1, R2 = (np.diag([s, s, 1.0]) @ R for s, R in ((np.sign(R1[1] @ cal.R_jcs_thigh[1]), R1),
                                                         (np.sign(R2[1] @ cal.R_jcs_shank[1]), R2)))
        c = Calibration(R1, R2, side=side, quality=dict(cal.quality), source="motion",
                        gyr_bias_thigh_rad_s=cal.gyr_bias_thigh_rad_s, gyr_bias_shank_rad_s=cal.gyr_bias_shank_rad_s)
        res = process(rec, calibration=c)
        m = compare(res.t_s, res.knee_flexion_deg, ref["t_s"].to_numpy(), r)
        lagged = res.knee_flexion_deg[FIRST_REF_ROW + LAG: FIRST_REF_ROW + LAG + len(r)]
        return m["rmse_offset_aligned_deg"], np.polyfit(r, lagged, 1)[0]

    ours_h, ours_f = ours_with(h1, h2), ours_with(f1, f2)
    return (f"| {side} | {where} | {_angle_deg(f1, h1):.0f} / {_angle_deg(f2, h2):.0f} | "
            f"{_angle_deg(p2, h2):.0f} / {_angle_deg(p2, f2):.0f} | "
            f"{hinge_rms_deg_s(h1, h2):.1f} / {hinge_rms_deg_s(f1, f2):.1f} | "
            f"{np.polyfit(r, e_h, 1)[0]:.3f} / {np.polyfit(r, e_f, 1)[0]:.3f} | {rm_h:.2f} / {rm_f:.2f} | "
            f"{ours_h[0]:.2f} / {ours_f[0]:.2f} | {ours_h[1]:.3f} / {ours_f[1]:.3f} |")


if __name__ == "__main__":
    main()
