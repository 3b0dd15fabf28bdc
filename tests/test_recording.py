"""The recording model refuses bad input with messages that say how to fix it."""

import numpy as np
import pytest

from kneetrack.errors import InputError
from kneetrack.recording import Recording


def make(n=200, acc_scale=1.0, gyr_scale=1.0, **over):
    rng = np.random.default_rng(1)
    acc = np.tile([0.0, 0.0, 9.81], (n, 1)) + 0.05 * rng.standard_normal((n, 3))
    gyr = 0.5 * rng.standard_normal((n, 3))
    kw = dict(t_s=np.arange(n) / 100.0, thigh_acc_m_s2=acc * acc_scale, thigh_gyr_rad_s=gyr * gyr_scale,
              shank_acc_m_s2=acc.copy(), shank_gyr_rad_s=gyr.copy())
    kw.update(over)
    return Recording(**kw)


def test_valid_recording_is_immutable_and_copied():
    acc = np.tile([0.0, 0.0, 9.81], (10, 1))
    rec = Recording(np.arange(10) / 100, acc, np.zeros((10, 3)), acc, np.zeros((10, 3)))
    acc[0, 0] = 99.0
    assert rec.thigh_acc_m_s2[0, 0] == 0.0
    with pytest.raises(ValueError):
        rec.thigh_acc_m_s2[0, 0] = 1.0
    assert rec.sampling_rate_hz == pytest.approx(100.0)


def test_acc_in_g_is_refused():
    with pytest.raises(InputError, match="units of g"):
        make(acc_scale=1 / 9.81)


def test_gyro_in_deg_s_is_refused():
    with pytest.raises(InputError, match="deg/s"):
        make(gyr_scale=180 / np.pi * 10)


@pytest.mark.parametrize("scale, says", [(1000.0, "milliseconds: divide it by 1000"),
                                         (1e6, "microseconds: divide it by 1e6"),
                                         (1 / 3600.0, "minutes or hours")])
def test_time_not_in_seconds_is_refused(scale, says):
    with pytest.raises(InputError, match=says):
        make(t_s=np.arange(200) / 100.0 * scale)


@pytest.mark.parametrize("rate_hz", [10.0, 60.0, 2000.0])
def test_plausible_rates_are_accepted(rate_hz):
    assert make(t_s=np.arange(200) / rate_hz).sampling_rate_hz == pytest.approx(rate_hz)


def test_a_long_recording_is_not_taken_for_milliseconds():
    """3 h at 100 Hz: the time check uses the sample interval, not that of a subsample."""
    n = 1_100_000
    still = np.broadcast_to(np.array([0.0, 0.0, 9.81]), (n, 3))
    rest = np.broadcast_to(np.zeros(3), (n, 3))
    rec = Recording(np.arange(n) / 100.0, still, rest, still, rest)
    assert rec.sampling_rate_hz == pytest.approx(100.0)


def test_swapped_acc_and_gyro_are_refused_as_swapped():
    rng = np.random.default_rng(2)
    acc = np.tile([0.0, 0.0, 9.81], (200, 1)) + 0.05 * rng.standard_normal((200, 3))
    gyr = 0.5 * rng.standard_normal((200, 3))
    with pytest.raises(InputError, match="look swapped"):
        make(thigh_acc_m_s2=gyr, thigh_gyr_rad_s=acc)


def test_free_acceleration_is_refused():
    n = 100
    with pytest.raises(InputError, match="gravity"):
        make(thigh_acc_m_s2=np.full((n, 3), 0.1), n=n)


def test_nan_is_refused_with_position():
    acc = np.tile([0.0, 0.0, 9.81], (50, 1))
    acc[17, 1] = np.nan
    with pytest.raises(InputError, match="sample 17"):
        make(n=50, shank_acc_m_s2=acc)


@pytest.mark.parametrize("bad", [np.inf, -np.inf, np.nan])
def test_every_non_finite_value_is_refused_in_every_channel(bad):
    for name in ("thigh_acc_m_s2", "thigh_gyr_rad_s", "shank_acc_m_s2", "shank_gyr_rad_s"):
        arr = getattr(make(n=60), name).copy()
        arr[41, 2] = bad
        with pytest.raises(InputError, match=f"{name} has 1 non-finite samples.*sample 41"):
            make(n=60, **{name: arr})


def test_huge_finite_values_are_not_called_non_finite():
    gyr = np.zeros((60, 3))
    gyr[10:12, 0] = 1e308  # their sum overflows; still finite samples
    rec = Recording(np.arange(60) / 100.0, np.tile([0.0, 0.0, 9.81], (60, 1)), gyr,
                    np.tile([0.0, 0.0, 9.81], (60, 1)), np.zeros((60, 3)), check_units=False)
    assert rec.thigh_gyr_rad_s[10, 0] == 1e308


def test_non_monotonic_time_is_refused():
    t = np.arange(50) / 100.0
    t[30] = t[29]
    with pytest.raises(InputError, match="strictly increasing"):
        make(n=50, t_s=t)


def test_unequal_lengths_are_refused():
    with pytest.raises(InputError, match="samples but t has"):
        make(n=50, shank_gyr_rad_s=np.zeros((49, 3)))


def test_wrong_shape_is_refused():
    with pytest.raises(InputError, match="shape"):
        make(n=50, shank_gyr_rad_s=np.zeros((50, 2)))
