"""The gateway's core (no I/O): device clocks on one time base, resampling, packets, holes."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.gateway.aligner import Aligner
from kneetrack.gateway.clock import ClockLine, ClockMap


def test_clock_line_round_trip():
    line = ClockLine(offset_s=-1000.0, drift=-2e-4, ref_device_s=1500.0)
    d = np.array([1000.0, 1500.0, 2100.5])
    np.testing.assert_allclose(line.to_device(line.to_gateway(d)), d, rtol=0, atol=1e-9)
    assert line.to_gateway(1500.0) == 500.0  # at the reference: device + offset


def test_clock_map_finds_offset_and_drift_under_jitter():
    rng = np.random.default_rng(0)
    cm = ClockMap()
    t = np.arange(0, 30, 0.01)  # the gateway's (true) time of each measurement
    d = 5000.0 + t * (1 + 200e-6)  # a device clock 200 ppm fast, 5000 s ahead
    arrival = t + 0.003 + rng.exponential(0.004, len(t))  # latency >= 3 ms, mostly more
    for di, ai in zip(d, arrival):
        cm.add(di, ai)
    line = cm.line
    assert line.drift == pytest.approx(-200e-6 / (1 + 200e-6), abs=10e-6)
    est = line.to_gateway(d[-1000:])
    np.testing.assert_allclose(est - t[-1000:], 0.003, atol=3e-4)  # the minimum latency stays in the offset


def test_a_stalled_gateway_does_not_tilt_the_clock_line():
    """A busy laptop: for 1.5 s in every 5 s all arrivals are 20-300 ms late (a least-squares fit
    through the window minima was 2000 ppm off on a loaded machine)."""
    rng = np.random.default_rng(3)
    cm = ClockMap()
    t = np.arange(0, 40, 0.005)
    d = 77.0 + t * (1 - 80e-6)
    stall = (t % 5.0) > 3.5
    arrival = t + 0.001 + rng.exponential(0.002, len(t)) + np.where(stall, rng.uniform(0.02, 0.3, len(t)), 0.0)
    for di, ai in zip(d, arrival):
        cm.add(di, ai)
    assert cm.line.drift == pytest.approx(80e-6 / (1 - 80e-6), abs=10e-6)
    np.testing.assert_allclose(cm.line.to_gateway(d[-2000:]) - t[-2000:], 0.001, atol=3e-4)


def test_clock_map_resets_when_the_device_restarts():
    cm = ClockMap()
    for k in range(300):
        cm.add(100.0 + k * 0.01, 1000.0 + k * 0.01)
    assert cm.add(0.5, 1003.0)  # the device clock jumped back: a restart
    assert cm.n_resets == 1 and cm.line.to_gateway(0.5) == pytest.approx(1003.0)


def _feed(al, role, d, values, arrival):
    for di, vi, ai in zip(d, values, arrival):
        al.add(role, di, vi[:3], vi[3:], ai)


def _linear(t):
    """Values linear in the gateway's time: linear interpolation reproduces them exactly."""
    return np.column_stack([t * (i + 1) - i for i in range(6)])


def test_two_clocks_resampled_onto_one_grid_are_exact_for_linear_signals():
    rng = np.random.default_rng(1)
    al = Aligner(rate_hz=200.0, reorder_s=0.05)
    lat = 0.002
    # thigh 100 Hz, clock 300 ppm slow and 1e6 s off; shank 250 Hz, 150 ppm fast, 40 s off
    thigh_d = np.arange(0, 12, 0.01)
    thigh_t = (thigh_d - 1e6) / (1 - 300e-6) + 1e6 / (1 - 300e-6)  # the gateway's time of each sample
    shank_d = 40.0 + np.arange(0, 12, 0.004)
    shank_t = (shank_d - 40.0) / (1 + 150e-6)
    events = [(t + lat, "thigh", d, v) for t, d, v in zip(thigh_t, thigh_d, _linear(thigh_t))]
    events += [(t + lat, "shank", d, v) for t, d, v in zip(shank_t, shank_d, _linear(shank_t) * 2)]
    events.sort(key=lambda e: e[0])
    packets = []
    for arrival, role, d, v in events:
        al.add(role, d, v[:3], v[3:], arrival + rng.uniform(0, 1e-4))
        packets += al.tick(arrival)
    packets += al.finish()
    t = np.concatenate([p.t_s for p in packets])
    v = np.concatenate([p.values for p in packets])
    assert al.n_gaps == 0 and all(p.skip_before == 0 for p in packets)
    np.testing.assert_allclose(np.diff(t), 1 / 200.0, atol=1.5e-5)  # one regular grid (on the thigh's clock, slewed)
    assert all(len(p.t_s) <= 4 for p in packets)  # 20 ms packets at 200 Hz
    true_t = t / (1 - 300e-6)  # the stamps are the thigh's device time: its true time
    # each value column i is (i + 1) t - i: its error over its slope is the time error of that sample
    err_thigh_s = (v[:, :6] - _linear(true_t)) / np.arange(1, 7)
    err_shank_s = (v[:, 6:] / 2 - _linear(true_t)) / np.arange(1, 7)
    settled = true_t > true_t[0] + 5.0  # four 1 s windows give the drift (and 0.5 s to slew to it)
    assert np.abs(err_thigh_s[~settled]).max() < 1.5e-3 and np.abs(err_shank_s[~settled]).max() < 1.5e-3
    assert np.abs(err_thigh_s[settled]).max() < 1.5e-4 and np.abs(err_shank_s[settled]).max() < 1.5e-4
    assert al.sensors["thigh"].stats.rate_hz == pytest.approx(100.0, rel=1e-6)
    assert al.sensors["shank"].stats.drift_ppm == pytest.approx(150.0, abs=20.0)


def test_a_lost_sample_is_a_hole_and_a_skipped_seq_never_a_made_up_value():
    al = Aligner(rate_hz=100.0, reorder_s=0.05)
    d = np.arange(0, 5, 0.01)
    lost = 250  # thigh sample 250 (t = 2.50 s) never arrives; sample 300 arrives twice; 320 late
    events = []
    for k, dk in enumerate(d):
        if k != lost:
            events.append((dk + 0.001, "thigh", dk))
        events.append((dk + 0.001, "shank", dk + 0.003))
    events.append((3.0 + 0.002, "thigh", d[300]))
    events.append((3.6, "thigh", d[320] + 0.0001))  # 0.4 s late
    events.sort(key=lambda e: e[0])
    packets = []
    for arrival, role, dk in events:
        v = np.full(6, dk)
        al.add(role, dk, v[:3], v[3:], arrival)
        packets += al.tick(arrival)
    packets += al.finish()
    t = np.concatenate([p.t_s for p in packets])
    skipped = [p for p in packets if p.skip_before]
    assert len(skipped) == al.n_gaps == 1
    grid = np.round(np.arange(t[0], t[-1] + 1e-9, 0.01), 6)
    missing = sorted(set(grid) - set(np.round(t, 6)))
    assert missing == [2.499, 2.509]  # the grid times (on the thigh's clock) that fall in the hole
    assert skipped[0].t_s[0] == pytest.approx(2.519)  # the packet after the hole, one seq further on
    # every value sent is interpolated between two neighbouring samples of each sensor: exact here
    v = np.concatenate([p.values for p in packets])
    np.testing.assert_allclose(v[:, 0], t, atol=1e-9)  # the thigh's value is its device time
    np.testing.assert_allclose(v[:, 6], t + 0.003, atol=1e-9)
    st = al.sensors["thigh"].stats
    assert st.duplicates == 1 and st.late == 1


def test_a_sensor_that_goes_silent_is_a_gap_after_max_wait():
    al = Aligner(rate_hz=100.0, reorder_s=0.05, max_wait_s=0.3)
    packets = []
    for k in range(600):
        now = k * 0.01 + 0.001
        al.add("shank", k * 0.01, [0, 0, 9.8], [0, 0, 0], now)
        if not 200 <= k < 400:  # the thigh drops out for 2 s
            al.add("thigh", k * 0.01, [0, 0, 9.8], [0, 0, 0], now)
        packets += al.tick(now)
    t = np.concatenate([p.t_s for p in packets])
    assert al.n_gaps == 1
    assert np.max(np.diff(t)) == pytest.approx(2.01, abs=0.011)  # nothing sent for the 2 s
    assert t[-1] > 5.0  # and it went on while the thigh was away (decided after max_wait_s)


def test_interval_spans_known_answers():
    from kneetrack.estimators.fusion.verticals import interval_spans

    assert interval_spans(np.arange(10) * 0.01, None, 100.0) is None  # no hole: the filters run as before
    t = np.array([0.0, 0.01, 0.04, 0.05, 1.0])  # a 30 ms hole (3 periods), then one of 0.95 s (not bridged)
    np.testing.assert_allclose(interval_spans(t, None, 100.0), [1, 1, 3, 1, 1])
    np.testing.assert_allclose(interval_spans(np.array([0.05, 0.06]), 0.02, 100.0), [3, 1])  # across packets


def test_filters_integrate_a_hole_over_its_length():
    """A swinging sensor with 100 ms of samples that never arrived: integrated over the hole's length
    the verticals stay with those of the whole stream; as one sample period they lose the hole's
    rotation (what the live angle did under packet loss before)."""
    from kneetrack.estimators.fusion.params import FusionParams
    from kneetrack.estimators.fusion.verticals import SensorVerticals

    fs = 100.0
    t = np.arange(0, 4, 1 / fs)
    moving = t > 1.0  # 1 s standing, then 40 deg swings at 1 Hz about x
    ang = np.where(moving, np.radians(40) * np.sin(2 * np.pi * (t - 1)), 0.0)
    rate = np.where(moving, np.radians(40) * 2 * np.pi * np.cos(2 * np.pi * (t - 1)), 0.0)
    acc = np.column_stack([np.zeros_like(t), 9.81 * np.sin(ang), 9.81 * np.cos(ang)])
    gyr = np.column_stack([rate, np.zeros_like(t), np.zeros_like(t)])
    keep = np.ones(len(t), bool)
    keep[200:210] = False

    def tilt_deg(k, t_s):
        g = SensorVerticals(fs, FusionParams(tau_acc_s=100.0)).step(acc[k], gyr[k], acc[k], gyr[k], t_s=t_s)[0]
        return np.degrees(np.arctan2(g[:, 1], g[:, 2]))

    full = tilt_deg(np.ones(len(t), bool), t)[keep]
    assert np.abs(full - np.degrees(ang[keep]))[150:240].mean() < 2.0  # the filter follows the swing
    after = slice(200, 240)  # the 0.4 s after the hole (indices among the kept samples)
    spanned = np.abs(tilt_deg(keep, t[keep]) - full)[after].mean()
    one_period = np.abs(tilt_deg(keep, None) - full)[after].mean()
    assert spanned < 2.0 and one_period > 15.0, (spanned, one_period)
