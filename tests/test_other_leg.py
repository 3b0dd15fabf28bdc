"""A reference of the other knee is told from this knee's: by its names, and in gait by its
timing (best match half a stride later); squats (both knees together) and a clock that is merely
off are not taken for the other leg."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.other_leg import name_side, other_leg_reason, stride_time_s, timing_check

STRIDE_S = 1.1


def _gait(t: np.ndarray, shift_s: float = 0.0) -> np.ndarray:
    ph = 2 * np.pi * (t - shift_s) / STRIDE_S
    return 10 + 25 * (1 - np.cos(ph)) + 5 * np.sin(2 * ph) + 20 * np.exp(-((np.mod(ph, 2 * np.pi) - 4.2) ** 2) / 0.3)


@pytest.fixture
def walk():
    t = np.arange(0, 20, 0.01)
    return t, _gait(t)


@pytest.mark.parametrize("name,side", [("LKneeFlexion", "left"), ("knee_angle_l", "left"), ("RKneeAngles_X", "right"),
                                       ("walk_left.csv", "left"), ("truth_R.csv", "right"), ("knee_flexion_deg", None),
                                       ("walking_truth.csv", None), ("Lumbar", None)])
def test_names_say_their_side(name, side):
    assert name_side(name) == side


def test_stride_time_from_the_estimate(walk):
    assert stride_time_s(*walk) == pytest.approx(STRIDE_S, abs=0.02)
    t = np.arange(0, 20, 0.01)
    assert stride_time_s(t, np.random.default_rng(0).normal(size=len(t))) is None  # not gait


def test_this_knee_is_this_knee(walk):
    t, est = walk
    ref = est + np.random.default_rng(1).normal(0, 2, len(t))
    check = timing_check(t, est, t[::2] + 0.03, ref[::2])  # another rate, a small clock offset
    assert not check["other_leg"] and check["r_same"] > 0.95
    assert other_leg_reason("right", ["walking_truth.csv", "knee_flexion_deg"], t, est, t, ref) is None


def test_other_knee_half_a_stride_later_is_found(walk):
    t, est = walk
    other = _gait(t, STRIDE_S / 2) + np.random.default_rng(2).normal(0, 2, len(t))
    check = timing_check(t, est, t, other)
    assert check["other_leg"] and abs(abs(check["best_lag_s"]) - STRIDE_S / 2) < 0.1 and check["r_same"] < 0.5
    reason = other_leg_reason("right", ["truth.csv", "knee_flexion_deg"], t, est, t, other)
    assert reason.startswith("it matches this knee best half a stride later (r 0.9")


@pytest.mark.parametrize("offset_s", [0.2, 0.9, 2.0])
def test_a_clock_that_is_off_is_not_the_other_leg(walk, offset_s):
    t, est = walk
    assert abs(np.mod(offset_s, STRIDE_S) - STRIDE_S / 2) > 0.15 * STRIDE_S  # not half a stride, modulo strides
    assert not timing_check(t, est, t, _gait(t, offset_s))["other_leg"]


def test_squats_say_nothing_by_timing_and_names_still_count():
    t = np.arange(0, 30, 0.01)
    squats = 45 * (1 - np.cos(2 * np.pi * t / 3.0))
    assert other_leg_reason("right", ["squat_truth.csv", "knee_flexion_deg"], t, squats, t, squats) is None
    assert other_leg_reason("right", ["squat_truth.csv", "LKneeFlexion"], t, squats, t, squats) == \
        "its name (LKneeFlexion) says left"


def test_a_reference_counting_flexion_negative_is_not_the_other_leg(walk):
    t, est = walk
    check = timing_check(t, est, t, -est)
    assert check["r_flipped"] > 0.99 and not check["other_leg"]
