"""Known answers for the functional calibration (Jakob et al. 2013, section 2.2)."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kneetrack.calibration import Calibration, calibrate, calibrate_still, favre_beta
from kneetrack.errors import CalibrationError
from kneetrack.recording import Recording

FS = 200.0


def _still(R_seg_thigh, R_seg_shank, n=int(10 * FS), noise=0.002, seed=0):
    """Quiet standing: segment frames = world, sensors mounted with R_seg_sensor."""
    rng = np.random.default_rng(seed)
    g = np.array([0, 0, 9.81])
    return Recording(
        np.arange(n) / FS,
        np.tile(R_seg_thigh.T @ g, (n, 1)) + 0.02 * rng.standard_normal((n, 3)),
        noise * rng.standard_normal((n, 3)),
        np.tile(R_seg_shank.T @ g, (n, 1)) + 0.02 * rng.standard_normal((n, 3)),
        noise * rng.standard_normal((n, 3)),
    )


def _aa(R_seg_thigh, R_seg_shank, side="right", amp_deg=30, dur=20.0, knee_wobble_deg=0.0, swap=False):
    """Straight leg abducted about the antero-posterior axis (world Y) through the hip,
    starting with an abduction. Thigh sensor 0.2 m, shank sensor 0.6 m below the hip."""
    t = np.arange(int(dur * FS)) / FS
    a = np.radians(amp_deg) * 0.5 * (1 - np.cos(2 * np.pi * 0.5 * t))  # abduction angle >= 0
    sgn = -1.0 if side == "right" else 1.0
    rate = sgn * np.gradient(a, t)  # about +Y
    wob = np.radians(knee_wobble_deg) * np.sin(2 * np.pi * 1.7 * t)
    out = {}
    for seg, R_s, L in (("thigh", R_seg_thigh, 0.2), ("shank", R_seg_shank, 0.6)):
        R_world_seg = Rotation.from_rotvec(np.outer(sgn * a, [0, 1, 0])).as_matrix()
        w_world = np.outer(rate, [0, 1, 0])
        if seg == "shank" and knee_wobble_deg:
            w_world = w_world + np.outer(np.gradient(wob, t), [1, 0, 0])
        # position of the sensor on the leg: p = R (0, 0, -L); acceleration by differentiation
        p = R_world_seg @ np.array([0, 0, -L])
        acc_world = np.gradient(np.gradient(p, t, axis=0), t, axis=0) + [0, 0, 9.81]
        R_ws = R_world_seg @ R_s  # world <- sensor
        out[seg + "_gyr"] = np.einsum("nji,nj->ni", R_ws, w_world)
        out[seg + "_acc"] = np.einsum("nji,nj->ni", R_ws, acc_world)
    if swap:
        out = {k.replace("thigh", "X").replace("shank", "thigh").replace("X", "shank"): v for k, v in out.items()}
    return Recording(t, out["thigh_acc"], out["thigh_gyr"], out["shank_acc"], out["shank_gyr"], side=side)


MOUNT_T = Rotation.from_euler("xyz", [80, -15, 100], degrees=True).as_matrix()
MOUNT_S = Rotation.from_euler("xyz", [-70, 10, -40], degrees=True).as_matrix()


def test_still_maps_gravity_to_plus_z():
    sc = calibrate_still(_still(MOUNT_T, MOUNT_S))
    g_t = MOUNT_T.T @ [0, 0, 1]
    assert np.allclose(sc.R_Z_thigh @ g_t, [0, 0, 1], atol=5e-3)
    assert sc.quality["thigh_gyr_rms_deg_s"] < 1.0


def test_still_with_movement_is_refused():
    rec = _still(MOUNT_T, MOUNT_S, noise=0.3)
    with pytest.raises(CalibrationError, match="moved during still standing"):
        calibrate_still(rec)


def test_still_too_short_is_refused():
    with pytest.raises(CalibrationError, match="at least"):
        calibrate_still(_still(MOUNT_T, MOUNT_S, n=int(1 * FS)))


def test_favre_beta_recovers_signed_misalignment():
    rng = np.random.default_rng(0)
    w1 = rng.standard_normal((500, 2))
    for beta0 in (-2.9, -0.4, 0.0, 0.7, 3.05):
        c, s = np.cos(-beta0), np.sin(-beta0)
        w2 = w1 @ np.array([[c, -s], [s, c]]).T  # shank = thigh turned by -beta0
        beta, _, _ = favre_beta(w1, w2)
        assert np.angle(np.exp(1j * (beta - beta0))) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("side", ["right", "left"])
def test_full_calibration_recovers_known_mounting(side):
    cal = calibrate(_still(MOUNT_T, MOUNT_S), _aa(MOUNT_T, MOUNT_S, side=side), side=side)
    # sensor -> JCS must be the mounting (sensor -> segment) itself
    assert np.allclose(cal.R_jcs_thigh @ MOUNT_T.T, np.eye(3), atol=2e-2)
    assert np.allclose(cal.R_jcs_shank @ MOUNT_S.T, np.eye(3), atol=2e-2)
    assert cal.quality["aa"]["axis_consistency"] > 0.95


def test_aa_too_small_is_refused():
    with pytest.raises(CalibrationError, match="too small"):
        calibrate(_still(MOUNT_T, MOUNT_S), _aa(MOUNT_T, MOUNT_S, amp_deg=3))


def test_aa_too_short_is_refused():
    with pytest.raises(CalibrationError, match="lasts only"):
        calibrate(_still(MOUNT_T, MOUNT_S), _aa(MOUNT_T, MOUNT_S, dur=3.0))


def test_aa_with_bending_knee_is_refused():
    with pytest.raises(CalibrationError, match="together|one axis"):
        calibrate(_still(MOUNT_T, MOUNT_S), _aa(MOUNT_T, MOUNT_S, knee_wobble_deg=25))


def test_swapped_thigh_and_shank_are_detected():
    with pytest.raises(CalibrationError, match="swapped"):
        calibrate(_still(MOUNT_S, MOUNT_T), _aa(MOUNT_T, MOUNT_S, swap=True))


def test_calibration_roundtrips_through_dict():
    cal = calibrate(_still(MOUNT_T, MOUNT_S), _aa(MOUNT_T, MOUNT_S))
    import json

    from kneetrack.calibration import Calibration

    back = Calibration.from_dict(json.loads(json.dumps(cal.to_dict())))
    assert np.allclose(back.R_jcs_thigh, cal.R_jcs_thigh)
    assert back.side == cal.side


def test_what_code_decides_on_is_typed_and_the_report_keeps_its_keys():
    stored = {  # a calibration from the motion as stored before the typed fields existed
        "R_jcs_thigh": np.eye(3).tolist(), "R_jcs_shank": np.eye(3).tolist(), "side": "left", "source": "motion",
        "quality": {"source": "motion", "hinge_fit_relative": 0.4, "axis_sign_rule": "knee-centre acceleration",
                    "axis_sign_margin": 0.3, "sensor_roles_margin": 0.5, "axis_split_half_deg": None,
                    "standing_s": [1.0, 2.5], "on_leg_from_s": 0.5, "on_leg_until_s": 30.0, "confidence": 0.8,
                    "warnings": ["w"], "zero_deg": -2.0},
        "gyr_bias_thigh_rad_s": None, "gyr_bias_shank_rad_s": None,
    }
    cal = Calibration.from_dict(stored)
    assert (cal.confidence, cal.zero_deg, cal.standing_s, cal.warnings) == (0.8, -2.0, (1.0, 2.5), ("w",))
    assert (cal.on_leg_from_s, cal.on_leg_until_s, cal.hinge_fit_relative) == (0.5, 30.0, 0.4)
    assert cal.axis_split_half_deg is None and cal.segments is None
    assert cal.to_dict() == stored and list(cal.to_dict()["quality"]) == list(stored["quality"])
    turned = replace(cal, zero_deg=1.5, warnings=("w", "x"))
    assert turned.quality["zero_deg"] == 1.5 and turned.quality["warnings"] == ["w", "x"]
    assert stored["quality"]["zero_deg"] == -2.0 and cal.zero_deg == -2.0  # nobody's dict changed
    plain = Calibration(np.eye(3), np.eye(3), side="right", quality={"status": "ok"})
    assert plain.to_dict()["quality"] == {"status": "ok"} and plain.confidence is None and plain.warnings is None
