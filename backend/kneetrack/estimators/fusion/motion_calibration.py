"""Calibration from the motion itself, when no still/AA trials exist.

1. Flexion axis of each segment (in its sensor frame) from the hinge constraint
   |w_thigh x j_thigh| = |w_shank x j_shank| (Seel, Schauer & Raisch 2012), least squares
   (``motion_axes``).
2. The relative sign of the two axes: for a hinge, the world vertical, the axis and their
   cross product form one frame shared by both segments; the knee-centre acceleration seen
   from either sensor must be the same vector in it (linear least squares in the two lever
   arms, bounded to the leg: the knee below the thigh sensor and above the shank sensor). The
   wrong sign mirrors one segment and leaves a large residual (``sign_test``). The test runs on
   the signals low-passed at 10 Hz (``lowpass``): the segments' motion, without the soft-tissue
   ringing.
3. The zero: the vertical during a standing period (>= 1 s quiet, straight legs) when the
   recording has one; otherwise the trial's mean vertical, with the angle then shifted so
   its 1st percentile is 0 deg (and a warning says so).
4. The overall sign (which way is flexion): the knee flexes far more than it hyperextends.
All of it only over the span the sensors were on the leg (``on_leg``: not lying on a table
before they were strapped on or after they were taken off).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from kneetrack.calibration import Calibration
from kneetrack.errors import CalibrationError
from kneetrack.estimators.fusion.lowpass import low_passed, low_passed_gyros
from kneetrack.estimators.fusion.motion_axes import fit_motion_axes, planarity, segment_rotation, split_half_deg
from kneetrack.estimators.fusion.on_leg import on_leg_mask, on_leg_span, quiet_periods
from kneetrack.estimators.fusion.posture import mean_acc, straight_leg_standing
from kneetrack.estimators.fusion.sign_test import SWAPPED_ROLES_MARGIN, axis_sign_test, swapped_roles_warning
from kneetrack.recording import Recording
from kneetrack.rotations import unit

_MAX_FIT_SAMPLES = 4000
KNEE_MOTION_RAD_S = 0.5  # thigh + shank rate above which a sample counts as knee motion
_SIGN_MARGIN_DECISIVE = 0.3  # relative residual difference above which the acceleration test decides
# The sign test's rigid-body model (sensor = segment) holds for the segments' own motion, not for
# the skin and muscle ringing under a sensor after foot strikes (15-30 Hz), which its angular
# accelerations amplify; gait, squats and jumps move the bones below ~10 Hz.
SIGN_TEST_LOWPASS_HZ = 10.0
AXIS_FIT_LOWPASS_HZ = 6.0  # the axis fit's gyros: soft-tissue wobble and impacts are not hinge motion
PLANAR_SIGN_RULE = "range of motion (planar motion)"
_PLANAR_MOTION = 0.97  # share of both gyros' energy on the flexion axis above which a motion is planar
# The range-of-motion rule is clear-cut when one sign gives at least twice the other's range; then it
# also decides motions a little less planar (jumps under soft tissue: 0.88-0.97), but not gait
# (0.73-0.86 on the simulator, 0.38-0.69 on real walks), where it would choose wrong.
ROM_SIGN_CLEAR_CUT = 0.5
_NEARLY_PLANAR_MOTION = 0.87
_HINGE_REL_NONE = 0.75  # hinge-fit residual / the larger gyro's rate RMS at which the fit says nothing
_SIGN_MARGIN_FULL = 0.3  # sign-test margin from which the sign counts as certain
_MAX_HYPEREXTENSION_DEG = 15.0  # beyond the standing zero: the "standing" was not straight-legged


def knee_moving(rec: Recording) -> np.ndarray:
    """The samples with knee motion: thigh + shank rate above ``KNEE_MOTION_RAD_S``."""
    rate = np.linalg.norm(rec.thigh_gyr_rad_s, axis=1) + np.linalg.norm(rec.shank_gyr_rad_s, axis=1)
    return rate > KNEE_MOTION_RAD_S


def _verticals(rec: Recording, bias1: np.ndarray | None = None,
               bias2: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample world vertical in each sensor frame (VQF 6-D)."""
    from kneetrack.estimators.fusion.params import FusionParams
    from kneetrack.estimators.fusion.verticals import SensorVerticals

    f = SensorVerticals(rec.sampling_rate_hz, FusionParams(), bias1, bias2, bias_from_standing=True)
    g1, g2 = f.step(rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s)
    return f.thigh.to_sensor(g1), f.shank.to_sensor(g2)


_BIAS_TRIM_S = 0.3  # the ends of a quiet period left out of the bias (the motion starts or settles there)


def standing_bias(coarse: Recording, periods: list[tuple[float, float]] | None = None,
                  ) -> tuple[tuple[float, float] | None, np.ndarray | None, np.ndarray | None]:
    """The first standing period, and the two gyros' mean (their bias) over every quiet period
    of the recording without its first and last ``_BIAS_TRIM_S`` (a quiet period is as still on a
    table or a chair as standing). Over the first period alone, as detected, the mean carried the
    start of the motion: 0.8 deg/s off on average on the simulator, 0.44 with the trimmed periods
    (docs/method.md, "Calibration from the motion"). ``periods``: ``quiet_periods(coarse)``, if
    already computed."""
    periods = quiet_periods(coarse) if periods is None else periods
    if not periods:
        return None, None, None
    m = np.zeros(len(coarse), bool)
    for a, b in periods:
        if b - a > 2 * _BIAS_TRIM_S:
            m |= (coarse.t_s >= a + _BIAS_TRIM_S) & (coarse.t_s <= b - _BIAS_TRIM_S)
    if not m.any():  # quiet periods too short to trim: the first one as it is
        m = (coarse.t_s >= periods[0][0]) & (coarse.t_s <= periods[0][1])
    return periods[0], coarse.thigh_gyr_rad_s[m].mean(0), coarse.shank_gyr_rad_s[m].mean(0)


def block_average(rec: Recording, target_hz: float = 100.0) -> Recording:
    """The recording averaged over blocks of samples down to about ``target_hz`` (the axis and
    sign estimates need no more; it makes calibrating a 10-minute 1000 Hz trial ~10x cheaper)."""
    k = int(rec.sampling_rate_hz / target_hz + 1e-6)  # 999.9999 Hz (from float time stamps) is 1000
    if k <= 1:
        return rec
    n = (len(rec) // k) * k

    starts = np.arange(0, n, k)

    def avg(x: np.ndarray) -> np.ndarray:
        out = np.add.reduceat(x[:n], starts, axis=0)
        out /= k
        return out

    return Recording(avg(rec.t_s), avg(rec.thigh_acc_m_s2), avg(rec.thigh_gyr_rad_s), avg(rec.shank_acc_m_s2),
                     avg(rec.shank_gyr_rad_s), side=rec.side, meta=rec.meta, check_units=False)


def calibrate_from_motion(rec: Recording, verticals: tuple[np.ndarray, np.ndarray] | None = None,
                          coarse: Recording | None = None, split_half: bool = False,
                          _posture: bool = True) -> Calibration:
    """A Calibration (source "motion") estimated from the trial itself.

    ``coarse``: ``block_average(rec)``, if already computed; ``verticals``: the world vertical in
    each sensor frame at the samples of ``coarse`` (e.g. the full-rate filters' at the block
    centres), if already computed; ``split_half``: also fit each half of the motion, for
    ``quality["axis_split_half_deg"]`` (how precise the axes are; two more fits).
    """
    rec = coarse if coarse is not None else block_average(rec)
    periods = quiet_periods(rec)
    _, bias1, bias2 = standing_bias(rec, periods)  # a sensor's bias, wherever it lay still
    w1, w2 = rec.thigh_gyr_rad_s, rec.shank_gyr_rad_s
    moving = knee_moving(rec)
    min_moving = max(200, 2.0 * rec.sampling_rate_hz)
    if moving.sum() < min_moving:
        raise CalibrationError(
            "the recording has too little knee motion to find the flexion axis from the motion itself "
            f"({moving.sum()} moving samples). Record the still-standing and AA-rotation calibration "
            "trials, or a trial with at least a few strides or squats."
        )
    g1, g2 = _verticals(rec, bias1, bias2) if verticals is None else verticals
    span = on_leg_span(rec, periods, g1, g2, moving)
    standing, t_on, t_off = span.standing, span.t_on, span.fit_until
    warnings: list[str] = []
    if _posture:  # a seated start is not the zero (posture.py); _posture=False: the first quiet period, as before
        standing, posture_warning = straight_leg_standing(rec, g1, g2, periods, standing,
                                                          motion_vertical=unit(g1[moving].mean(0)))
        if posture_warning:
            warnings.append(posture_warning)
    switched = standing != span.standing
    if span.before:
        warnings.append(
            f"the sensors were still at {', '.join(f'{a:.1f}-{b:.1f} s' for a, b in span.before)} in a posture "
            f"unlike any in the motion (sitting or lying, or not yet strapped on, e.g. on a table): that is not the "
            f"zero, and the axes come from the motion after {t_on:.1f} s (if the sensors were put on only then, "
            f"the angles before it mean nothing).")
    if span.after:
        warnings.append(
            f"the sensors were still at {', '.join(f'{a:.1f}-{b:.1f} s' for a, b in span.after)} in a posture "
            f"unlike any in the motion (e.g. taken off and put on a table): the axes come from the motion before "
            f"{t_off:.1f} s, and the angles after it mean nothing.")
    if span.before or span.after:
        inside = moving & span.mask(rec.t_s, t_off)
        if inside.sum() >= min_moving:
            moving = inside
    idx = np.flatnonzero(moving)
    if len(idx) > _MAX_FIT_SAMPLES:
        idx = idx[np.linspace(0, len(idx) - 1, _MAX_FIT_SAMPLES).astype(int)]
    if standing is not None:
        v1, v2 = mean_acc(rec, "thigh", standing), mean_acc(rec, "shank", standing)
    else:
        v1, v2 = g1.mean(0), g2.mean(0)
    # the sign test and the planarity see the segments' own motion: below SIGN_TEST_LOWPASS_HZ
    bones = low_passed(rec, SIGN_TEST_LOWPASS_HZ)
    f1, f2 = low_passed_gyros(rec, AXIS_FIT_LOWPASS_HZ)
    fit = fit_motion_axes(f1[idx], f2[idx], unit(g1[idx]), unit(g2[idx]),
                          (v1, v2) if standing is not None else None)
    j1, j2 = fit.j1, fit.j2
    # how well the knee is a hinge, on the gyros as recorded (the confidence's scales were set on those)
    rms = float(np.sqrt(np.mean((np.linalg.norm(np.cross(w1[idx], j1), axis=1)
                                 - np.linalg.norm(np.cross(w2[idx], j2), axis=1)) ** 2)))
    split = split_half_deg(f1, f2, g1, g2, idx, **fit.kwargs((v1, v2))) if split_half else None
    sel = idx[:: max(1, len(idx) // 5000)]
    sel = sel[(sel > 0) & (sel < len(rec) - 1)]
    sign_test = axis_sign_test(bones, j1, j2, g1[sel], g2[sel], sel, long_axes=(v1, v2))
    res_pos, res_neg = sign_test.res_pos, sign_test.res_neg
    if standing is None:
        warnings.append("no standing period found: the angle's zero was set to its 1st percentile "
                        "(record 1-2 s of quiet standing at the start for an absolute zero). Which way is flexion "
                        "then rests on the knee spending most of the time near extension, as in gait: for a "
                        "recording that starts seated and only extends, check the sign.")
    from kneetrack.estimators.fusion.estimator import flexion_from_sensor_verticals

    R1 = segment_rotation(j1, v1)
    candidates = {s: segment_rotation(s * j2, v2) for s in (1.0, -1.0)}
    on_leg = span.mask(rec.t_s, t_off)
    etas = {s: np.degrees(flexion_from_sensor_verticals(g1[on_leg], g2[on_leg], R1, R2)[0])
            for s, R2 in candidates.items()}
    rom = {s: float(np.percentile(e, 99) - np.percentile(e, 1)) for s, e in etas.items()}
    planar = min(planarity(bones.thigh_gyr_rad_s[idx], j1), planarity(bones.shank_gyr_rad_s[idx], j2))
    acc_margin = abs(res_pos - res_neg) / max(res_pos, res_neg, 1e-9)
    rom_margin = abs(rom[1.0] - rom[-1.0]) / max(rom[1.0], rom[-1.0], 1e-9)
    rom_decides = planar >= _PLANAR_MOTION or (planar >= _NEARLY_PLANAR_MOTION and rom_margin >= ROM_SIGN_CLEAR_CUT)
    if acc_margin < _SIGN_MARGIN_DECISIVE and rom_decides:
        # Squats, jumps: (nearly) all rotation about the flexion axis, and the acceleration test undecided.
        # With the feet on the ground thigh and shank incline in opposite directions as the knee
        # bends: the right relative sign adds their inclinations, the wrong one nearly cancels them.
        sign_rule = PLANAR_SIGN_RULE
        s2 = max(rom, key=rom.get)
        sign_margin = rom_margin
    else:
        sign_rule = "knee-centre acceleration"
        s2 = 1.0 if res_pos <= res_neg else -1.0
        sign_margin = acc_margin
    R2, eta = candidates[s2], etas[s2]
    ref = 0.0 if standing is not None else np.median(eta)
    flip = np.percentile(eta, 99) - ref < ref - np.percentile(eta, 1)
    beyond = np.percentile(eta, 99) if flip else -np.percentile(eta, 1)  # extension beyond the standing
    if standing is not None and beyond > _MAX_HYPEREXTENSION_DEG:
        # no knee extends that far beyond straight-leg standing: the quiet period was sitting or a bent
        # knee, and is neither the zero nor the reference for which way is flexion
        if switched:  # the higher posture is no straight-leg standing either: the first quiet period, as before
            return calibrate_from_motion(rec, verticals=(g1, g2), coarse=rec, split_half=split_half, _posture=False)
        warnings.append(_bent_standing_warning(standing, beyond))
        standing, ref = None, np.median(eta)
        flip = np.percentile(eta, 99) - ref < ref - np.percentile(eta, 1)
    if flip:
        R1 = np.diag([-1.0, -1.0, 1.0]) @ R1
        R2 = np.diag([-1.0, -1.0, 1.0]) @ R2
    w_rms = float(np.sqrt(max(np.mean(np.sum(w1[idx] ** 2, 1)), np.mean(np.sum(w2[idx] ** 2, 1)))))  # the larger
    rel = rms / max(w_rms, 1e-9)
    # Scales set on real recordings (docs/method.md): walks with both sensors on one leg fit the
    # hinge to rel 0.37-0.40 with sign margins 0.2-0.35; a thigh paired with the other leg's shank
    # gives rel 0.50 and margins 0.04-0.05; two shanks rel 0.67; two sensors on one shank 0.19.
    confidence = float(np.clip((_HINGE_REL_NONE - rel) / 0.4, 0.0, 1.0)
                       * np.clip(sign_margin / _SIGN_MARGIN_FULL, 0.0, 1.0))
    if sign_rule != "knee-centre acceleration":
        confidence = min(confidence, 0.6)  # rests on the feet being on the ground
    if fit.prior != "every sample":
        confidence = min(confidence, 0.6)  # the hip tilts the axis: fitted with less to hold it (jumping jacks)
    if confidence < 0.3:
        warnings.append(
            f"the calibration from the motion is uncertain (confidence {confidence:.2f}): the direction of the "
            "flexion axis could not be told apart reliably (a motion that stays in one plane, such as squats, "
            "is ambiguous). Record 10 s of still standing and a 20 s AA-rotation for a reliable calibration.")
    roles_margin = sign_test.roles_margin
    if roles_margin <= -SWAPPED_ROLES_MARGIN:
        warnings.append(swapped_roles_warning(roles_margin) + " The angle from the motion does not depend on it, "
                        "but a still + AA calibration does: check which sensor is on which segment.")
    quality = {
        "source": "motion",
        "hinge_fit_rms_deg_s": float(np.degrees(rms)),
        "hinge_fit_relative": rel,
        "axis_horizontal_prior": fit.prior,  # "every sample", "standing" (the motion tilts the axis) or "none"
        "axis_tilt_deg": fit.tilt_deg,  # RMS tilt of the per-sample prior's axes over the motion
        "axis_sign_residual_m_s2": [res_pos, res_neg] if res_pos <= res_neg else [res_neg, res_pos],
        "axis_sign_rule": sign_rule,
        "axis_sign_margin": sign_margin,
        "planarity": planar,
        "axis_sign_rom_deg": [rom[s2], rom[-s2]],  # the angle's 1-99 % range with the chosen sign, and the other
        "knee_lever_arm_m": list(sign_test.lever_arms_m[s2]),  # knee centre along the thigh's, the shank's long axis from its sensor
        # > 0: the accelerations put the knee below the thigh sensor and above the shank sensor, as labelled;
        # < 0: the other way round (the files swapped)
        "sensor_roles_margin": roles_margin,
        "axis_split_half_deg": split,
        "standing_s": list(standing) if standing else None,
        "on_leg_from_s": t_on,
        "on_leg_until_s": t_off,
        "confidence": confidence,
        "confidence_label": "high" if confidence > 0.6 else "medium" if confidence > 0.3 else "low",
        "warnings": warnings,
        "flexion_axis_thigh_sensor": (R1[0]).tolist(),
        "flexion_axis_shank_sensor": (R2[0]).tolist(),
    }
    return Calibration(R1, R2, side=rec.side, quality=quality, source="motion",
                       gyr_bias_thigh_rad_s=bias1, gyr_bias_shank_rad_s=bias2)


def motion_zero_deg(rec: Recording, angle_deg: np.ndarray, cal: Calibration) -> tuple[float, list[str]]:
    """The angle (deg) to subtract for the zero, and any warning about it. Without a standing
    period: the 1st percentile is 0 deg. With one, the standing posture is 0 deg, unless the knee
    then "hyperextends" beyond it by more than a knee can (1st percentile below -15 deg): the quiet
    period was then not straight-leg standing (sitting, a bent knee), and the zero moves to the 1st
    percentile."""
    on = on_leg_mask(rec.t_s, cal.on_leg_from_s, cal.on_leg_until_s)
    p1 = float(np.percentile(angle_deg[on] if on.any() else angle_deg, 1))
    standing = cal.standing_s
    if standing is None:
        return p1, []
    if p1 < -_MAX_HYPEREXTENSION_DEG:
        return p1, [_bent_standing_warning(standing, -p1)]
    return 0.0, []


def _bent_standing_warning(standing: tuple[float, float], beyond_deg: float) -> str:
    return (f"the quiet period at {standing[0]:.1f}-{standing[1]:.1f} s does not look like standing with straight "
            f"legs (the knee would then extend {beyond_deg:.0f} deg beyond it): the angle's zero was set to its 1st "
            "percentile instead, and which way is flexion rests on the knee spending most of the time near "
            "extension (check the sign if the recording starts seated and only extends). Start the recording "
            "with 1-2 s of quiet standing, legs straight, for an absolute zero and a sure sign.")


def finalize_motion_angle(rec: Recording, angle_deg: np.ndarray, cal: Calibration) -> tuple[np.ndarray, list[str]]:
    """The angle with its zero (``motion_zero_deg``) applied, and any warning about it. A calibration
    whose zero is already built in (``with_zero``, as a live calibration from the first seconds of
    motion) is left as it is."""
    if cal.zero_deg is not None:
        return angle_deg, []
    zero, warnings = motion_zero_deg(rec, angle_deg, cal)
    return (angle_deg - zero if zero else angle_deg), warnings


def with_zero(cal: Calibration, zero_deg: float, warnings: list[str] | None = None) -> Calibration:
    """The calibration with the zero built in: the shank's segment frame turned about the flexion
    axis so that every angle it gives is ``zero_deg`` smaller (``cal.zero_deg`` records it,
    and ``finalize_motion_angle`` then leaves the angle alone)."""
    c, s = np.cos(np.radians(zero_deg)), np.sin(np.radians(zero_deg))
    turn = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
    return replace(cal, R_jcs_shank=turn @ np.asarray(cal.R_jcs_shank), zero_deg=float(zero_deg),
                   warnings=(*(cal.warnings or ()), *(warnings or ())))
