"""The contract every registered estimator passes (kneetrack.estimators): it follows the protocol,
runs on a short simulated session with an angle per sample, gives zero for a still, straight knee
and a known knee rotation's angle, and its parameters dataclass round-trips. A new estimator is
tested by registering it; nothing here names one. Then the registry itself."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kneetrack import estimators
from kneetrack.calibration import Calibration, calibrate
from kneetrack.errors import CalibrationError, InputError
from kneetrack.estimators import registry
from kneetrack.estimators.base import Estimator, EstimatorOutput, own_params
from kneetrack.pipeline import process
from kneetrack.recording import GRAVITY_M_S2, Recording
from kneetrack.rotations import rot_x
from kneetrack.simulate import random_athlete, simulate_trial

FS = 200.0
MOUNT_T = Rotation.from_euler("xyz", [80, -15, 100], degrees=True).as_matrix()  # sensor -> segment
MOUNT_S = Rotation.from_euler("xyz", [-70, 10, -40], degrees=True).as_matrix()
TRUE_CAL = Calibration(MOUNT_T, MOUNT_S, side="right", source="test")
ALL = [pytest.param(e, id=e.name) for e in estimators.registered()]


def knee_rotation(knee_deg: np.ndarray, seed: int = 0) -> Recording:
    """The thigh upright and still, the shank turning about the knee's flexion axis by ``knee_deg``
    (one per sample at FS), both sensors on the axis (gravity only), mounted MOUNT_T / MOUNT_S;
    exact signals plus a little white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(len(knee_deg)) / FS
    knee = np.radians(knee_deg)
    gravity = np.array([0.0, 0.0, GRAVITY_M_S2])
    R_shank_sensor = np.einsum("nij,jk->nik", np.array([rot_x(-k) for k in knee]), MOUNT_S)

    def noisy(a: np.ndarray, sd: float) -> np.ndarray:
        return a + sd * rng.standard_normal(a.shape)

    return Recording(t, noisy(np.tile(MOUNT_T.T @ gravity, (len(t), 1)), 0.01),
                     noisy(np.zeros((len(t), 3)), np.radians(0.05)),
                     noisy(np.einsum("nji,j->ni", R_shank_sensor, gravity), 0.01),
                     noisy(np.outer(-np.gradient(knee, t), MOUNT_S.T @ [1.0, 0.0, 0.0]), np.radians(0.05)),
                     side="right")


def flex_and_back(peak_deg: float = 60.0) -> np.ndarray:
    """2 s straight, flexion to ``peak_deg`` over 1 s, held 2 s, back over 1 s, 2 s straight (the
    gyro's mean is zero, as a trial-mean bias assumes)."""
    t = np.arange(int(8 * FS)) / FS

    def smooth(x):
        x = np.clip(x, 0.0, 1.0)
        return x * x * (3 - 2 * x)

    return peak_deg * (smooth(t - 2.0) - smooth(t - 5.0))


@pytest.fixture(scope="module")
def session():
    """A short simulated session: still, AA, 15 s of walking, and its still + AA calibration."""
    athlete = random_athlete(104)
    trials = {m: simulate_trial(m, d, sampling_rate_hz=FS, athlete=athlete, seed=104)
              for m, d in (("still", 10.0), ("aa", 20.0), ("walking", 15.0))}
    return trials, calibrate(trials["still"].recording, trials["aa"].recording, side="right")


@pytest.mark.parametrize("est", ALL)
def test_follows_the_protocol(est):
    assert isinstance(est, Estimator)
    assert estimators.get(est.name) is est and est.name in estimators.names()
    assert est.name == est.name.strip().lower() and " " not in est.name
    assert est.label.strip() and est.out_of_range_hint.strip()
    assert isinstance(est.needs_calibration, bool)


@pytest.mark.parametrize("est", ALL)
def test_runs_on_a_simulated_session_with_an_angle_per_sample(est, session):
    trials, cal = session
    walk = trials["walking"]
    out = est.run(walk.recording, cal, {})
    assert isinstance(out, EstimatorOutput)
    assert out.angle_deg.shape == (len(walk.recording),)
    assert np.isfinite(out.angle_deg).all()
    assert isinstance(out.health, dict) and all(isinstance(w, str) for w in out.warnings)
    ticks: list[float] = []
    res = process(walk.recording, method=est.name, calibration=cal, progress=ticks.append)
    assert res.method == est.name and len(res.knee_flexion_deg) == len(walk.recording)
    np.testing.assert_array_equal(res.knee_flexion_deg, out.angle_deg)  # watching progress changes nothing
    assert ticks[0] == 0.0 and ticks[-1] == 1.0 and ticks == sorted(ticks)
    err = res.knee_flexion_deg - walk.knee_flexion_deg
    assert np.sqrt(np.mean(err[int(2 * FS):] ** 2)) < 8.0  # fusion ~1 deg, paper ~5 deg here


@pytest.mark.parametrize("est", ALL)
def test_without_a_calibration_it_calibrates_from_the_motion_or_says_what_it_needs(est, session):
    walk = session[0]["walking"]
    if est.needs_calibration:
        with pytest.raises(CalibrationError, match="still-standing and AA-rotation"):
            process(walk.recording, method=est.name)
        return
    res = process(walk.recording, method=est.name)
    assert res.calibration.source == "motion"
    err = res.knee_flexion_deg - walk.knee_flexion_deg
    assert np.sqrt(np.mean(err[int(2 * FS):] ** 2)) < 5.0


@pytest.mark.parametrize("est", ALL)
def test_zero_motion_gives_zero_angle(est):
    still = knee_rotation(np.zeros(int(5 * FS)), seed=1)
    res = process(still, method=est.name, calibration=TRUE_CAL, params={"knee_motion_expected": False})
    assert np.abs(res.knee_flexion_deg).max() < 1.0


@pytest.mark.parametrize("est", ALL)
def test_a_known_knee_rotation_gives_that_angle(est):
    truth = flex_and_back(60.0)
    rec = knee_rotation(truth)
    res = process(rec, method=est.name, calibration=TRUE_CAL)
    held = (rec.t_s > 3.2) & (rec.t_s < 4.8)
    assert np.abs(res.knee_flexion_deg[held] - 60.0).max() < 1.0
    assert np.abs(res.knee_flexion_deg - truth).max() < 2.0


@pytest.mark.parametrize("est", ALL)
def test_params_dataclass_round_trips(est):
    defaults = est.params_type()  # every field has a default
    assert fields(defaults)
    as_json = json.loads(json.dumps(asdict(defaults)))
    assert est.params_type(**as_json) == defaults
    assert own_params(est, {est.name: as_json}) == defaults
    assert own_params(est, {est.name: defaults}) is defaults
    assert own_params(est, {}) == defaults and own_params(est, None) == defaults
    rec = knee_rotation(flex_and_back(30.0), seed=2)
    plain = process(rec, method=est.name, calibration=TRUE_CAL)
    spelled_out = process(rec, method=est.name, calibration=TRUE_CAL, params={est.name: as_json})
    np.testing.assert_array_equal(plain.knee_flexion_deg, spelled_out.knee_flexion_deg)


# ------------------------------------------------------------------ the registry
def test_the_default_is_registered_and_needs_no_calibration():
    assert estimators.default() in estimators.names()
    assert estimators.registered()[0].name == estimators.default()
    assert not estimators.get(estimators.default()).needs_calibration


def test_an_unknown_method_lists_the_known_ones():
    with pytest.raises(InputError) as info:
        estimators.get("magic")
    message = str(info.value)
    assert "'magic'" in message and all(f"'{n}'" in message for n in estimators.names())
    assert f"'{estimators.default()}' (default)" in message
    with pytest.raises(InputError, match="unknown method 'magic'"):
        process(knee_rotation(np.zeros(400)), method="magic")


@dataclass(frozen=True)
class ConstantParams:
    angle_deg: float = 12.0


class _Constant:
    """An estimator in a few lines: the angle is a parameter."""

    name = "constant"
    label = "Constant (test)"
    params_type = ConstantParams
    needs_calibration = False
    out_of_range_hint = "it is a test."

    def run(self, trial, calibration, params, progress=None):
        angle = np.full(len(trial), own_params(self, params).angle_deg)
        return EstimatorOutput(angle, calibration or TRUE_CAL, {"constant": True})


def test_a_registered_estimator_is_offered_and_dispatched(monkeypatch):
    monkeypatch.setattr(registry, "_registered", dict(registry._registered))  # undone after the test
    registry.register(_Constant())
    assert "constant" in estimators.names() and "'constant'" in estimators.choices_text()
    res = process(knee_rotation(flex_and_back(30.0)), method="constant", params={"constant": {"angle_deg": 7.0}})
    assert res.method == "constant" and np.all(res.knee_flexion_deg == 7.0) and res.health == {"constant": True}


def test_register_refuses_what_is_not_an_estimator(monkeypatch):
    monkeypatch.setattr(registry, "_registered", dict(registry._registered))
    with pytest.raises(TypeError, match="not an Estimator"):
        registry.register(object())
    other = type("Other", (_Constant,), {"name": estimators.default()})()
    with pytest.raises(ValueError, match="already registered"):
        registry.register(other)
