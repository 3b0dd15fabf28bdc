"""kneetrack.impacts: the contacts a camera also sees, against known contact times: simulated jump
landings (the simulator's own landing times) and a synthetic stomp built here."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.impacts import ImpactParams, best_impact, find_impacts
from kneetrack.recording import GRAVITY_M_S2
from kneetrack.simulate import simulate_trial


@pytest.mark.parametrize("rate_hz,seed", [(100.0, 5), (200.0, 3), (1000.0, 1)])
def test_every_simulated_landing_is_found_within_a_few_milliseconds(rate_hz, seed):
    trial = simulate_trial("jumps", 14.0, sampling_rate_hz=rate_hz, seed=seed)
    rec = trial.recording
    landings = np.asarray(trial.events["landing_s"])
    found = [imp for imp in find_impacts(rec.t_s, rec.shank_acc_m_s2) if imp.landing]
    assert len(found) == len(landings)
    contact = np.array([imp.contact_t_s for imp in found])
    assert np.max(np.abs(contact - landings)) < max(0.006, 0.6 / rate_hz)  # a 30 fps frame is 33 ms
    for imp in found:  # the peak comes later, as the knee absorbs the landing
        assert imp.peak_t_s > imp.contact_t_s and imp.peak_m_s2 > 3 * GRAVITY_M_S2
    best = find_impacts(rec.t_s, rec.shank_acc_m_s2)[best_impact(find_impacts(rec.t_s, rec.shank_acc_m_s2))]
    assert best.landing and np.min(np.abs(best.contact_t_s - landings)) < max(0.006, 0.6 / rate_hz)


def _stomp(contact_s: float, rate_hz: float = 100.0, duration_s: float = 6.0, peak_g: float = 4.0):
    """Standing still (|acc| = g, a little noise), then a stomp: a 60 ms impact pulse from ``contact_s``."""
    rng = np.random.default_rng(0)
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    norm = GRAVITY_M_S2 + rng.normal(0.0, 0.1, len(t))
    pulse = (t >= contact_s) & (t < contact_s + 0.06)
    norm[pulse] += (peak_g - 1) * GRAVITY_M_S2 * np.sin(np.pi * (t[pulse] - contact_s) / 0.06)
    acc = np.zeros((len(t), 3))
    acc[:, 2] = norm
    return t, acc


def test_a_stomp_from_standing_is_an_impact_but_not_a_landing():
    t, acc = _stomp(3.2031)
    (imp,) = find_impacts(t, acc)
    assert not imp.landing and abs(imp.contact_t_s - 3.2031) < 0.01
    assert best_impact([imp]) == 0


def test_walking_has_no_impact_and_a_landing_beats_a_larger_push_off():
    walk = simulate_trial("walking", 8.0, sampling_rate_hz=100.0, seed=2).recording
    assert find_impacts(walk.t_s, walk.shank_acc_m_s2) == [] and best_impact([]) is None
    t, acc = _stomp(1.0, peak_g=6.0)  # a larger impact without a flight before it
    t2, acc2 = _stomp(4.0, peak_g=4.0)
    acc[t2 >= 3.7, 2] = np.where(t2[t2 >= 3.7] < 4.0, 0.2, acc2[t2 >= 3.7, 2])  # 0.3 s of free fall, then land
    found = find_impacts(t, acc)
    assert [imp.landing for imp in found] == [False, True]
    assert best_impact(found) == 1


def test_the_caller_s_arrays_are_not_changed_and_shapes_are_checked():
    t, acc = _stomp(2.0)
    before = acc.copy()
    find_impacts(t, acc, ImpactParams(max_impacts=1))
    assert np.array_equal(acc, before)
    with pytest.raises(ValueError, match="same"):
        find_impacts(t[:-1], acc)
