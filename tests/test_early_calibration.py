"""Calibration from the first seconds of motion (live without still/AA): it waits for enough
motion, then matches the calibration from the whole trial; its zero is built in and decided once."""

import numpy as np
import pytest

from kneetrack.estimators.fusion import StreamingKneeEstimator
from kneetrack.estimators.fusion.early_calibration import EarlyCalibrationLimits, try_early_calibration
from kneetrack.estimators.fusion.motion_calibration import with_zero
from kneetrack.pipeline import process
from kneetrack.simulate import simulate_trial


@pytest.fixture(scope="module")
def walk():
    return simulate_trial("walking", 30.0, 200.0, seed=7)


def test_an_unstable_or_flipped_axis_is_not_accepted(walk):
    from dataclasses import replace

    rec = walk.recording
    first = try_early_calibration(rec.take(rec.t_s <= 10.0))
    flipped = replace(first, fit=replace(first.fit, R_jcs_shank=np.diag([-1.0, -1.0, 1.0]) @ first.fit.R_jcs_shank))
    assert try_early_calibration(rec.take(rec.t_s <= 12.0), previous=flipped).calibration is None
    again = try_early_calibration(rec.take(rec.t_s <= 12.0), previous=first)
    assert again.calibration is not None and again.axis_change_deg < 5.0
    same_motion = try_early_calibration(rec.take(rec.t_s <= 10.0), previous=first)
    assert same_motion.calibration is None  # compared only across >= 1 s of new motion


def test_with_zero_shifts_every_angle_by_exactly_the_zero(walk):
    first = try_early_calibration(walk.recording).fit
    base = StreamingKneeEstimator(first, 200.0).batch(walk.recording)
    shifted = StreamingKneeEstimator(with_zero(first, 7.5), 200.0).batch(walk.recording)
    np.testing.assert_allclose(shifted, base - 7.5, atol=1e-9)


def test_waits_for_motion_then_matches_the_whole_trial_calibration(walk):
    rec, truth = walk.recording, walk.knee_flexion_deg
    limits = EarlyCalibrationLimits()
    early, previous = None, None
    for t_end in np.arange(1.0, 15.0, 1.0):
        status = try_early_calibration(rec.take(rec.t_s <= t_end), limits, previous)
        if status.calibration is None:
            assert status.message and not status.give_up
        else:
            early = status
            break
        previous = status.reference_for_next(previous, limits)
    assert early is not None and early.moving_s >= limits.min_motion_s and t_end <= 10.0
    assert early.axis_change_deg <= limits.max_axis_change_deg
    live = process(rec, calibration=early.calibration).knee_flexion_deg
    whole = process(rec).knee_flexion_deg
    rmse = lambda e: float(np.sqrt(np.mean(e ** 2)))
    assert rmse(live - truth) < rmse(whole - truth) + 0.3  # absolute error: the zero from the standing start
    assert rmse(live - truth) < 2.0


def test_without_standing_the_zero_is_the_first_percentile_so_far(walk):
    rec = walk.recording
    moving = rec.take(rec.t_s >= 2.0)  # the stream starts mid-walk: no standing to take the zero from
    first = try_early_calibration(moving.take(moving.t_s <= 10.0))
    assert first.calibration is None and first.fit is not None  # nothing to compare with yet
    status = try_early_calibration(moving.take(moving.t_s <= 12.0), previous=first)
    cal = status.calibration
    assert cal is not None and cal.quality["standing_s"] is None
    window = moving.take(moving.t_s <= 12.0)
    angle = StreamingKneeEstimator(cal, window.sampling_rate_hz).batch(window)
    assert np.percentile(angle, 1) == pytest.approx(0.0, abs=1e-6)
    assert any("1st percentile" in w for w in cal.quality["warnings"])
    later = process(moving, calibration=cal)  # offline with it: the zero is not decided again
    np.testing.assert_allclose(later.knee_flexion_deg, StreamingKneeEstimator(cal, moving.sampling_rate_hz).batch(moving),
                               atol=1e-9)


def test_standing_gives_up_after_the_limit():
    rec = simulate_trial("still", 30.0, 50.0, seed=1).recording
    status = try_early_calibration(rec, EarlyCalibrationLimits(give_up_after_s=20.0))
    assert status.calibration is None and status.give_up and status.moving_s < 0.5
    assert not try_early_calibration(rec.take(rec.t_s <= 10.0), EarlyCalibrationLimits(give_up_after_s=20.0)).give_up


def test_sensors_strapped_on_after_the_request():
    """The coach asks for the calibration while the sensors still lie on the table: the table and
    the strapping-on are left out, as offline."""
    from kneetrack.simulate import with_table_start

    out = with_table_start(simulate_trial("walking", 30.0, 200.0, seed=2), 4.0, 2.0, seed=2)
    rec, previous, limits = out.recording, None, EarlyCalibrationLimits()
    for t_end in np.arange(1.0, 25.0, 1.0):
        status = try_early_calibration(rec.take(rec.t_s <= t_end), limits, previous)
        if status.calibration is not None:
            break
        previous = status.reference_for_next(previous, limits)
    assert status.calibration is not None and status.calibration.quality["standing_s"][0] >= 5.9
    on = ~np.isnan(out.knee_flexion_deg)
    err = process(rec, calibration=status.calibration).knee_flexion_deg[on] - out.knee_flexion_deg[on]
    assert np.sqrt(np.mean(err ** 2)) < 2.0
