"""Left-right symmetry (kneetrack.symmetry): known answers for the index, the pairing by gait
events (missing strides, a leg that starts later), bouts and the threshold, and the stride metrics of
any series in a stride window (the definition the benchmarks apply to a reference or the truth)."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.errors import InputError
from kneetrack.simulate.bilateral import simulate_bilateral_session
from kneetrack.strides import gait_strides
from kneetrack.symmetry import SymmetryParams, pair_strides, symmetry, symmetry_index_pct, window_metrics


def _strides(t0: float, n: int, stride_s: float = 1.0, swing: float = 60.0, stance: float = 18.0,
             rom: float = 58.0, skip: tuple[int, ...] = ()) -> list[dict]:
    out = []
    for k in range(n):
        if k in skip:
            continue
        out.append({"index": len(out), "t_start_s": t0 + k * stride_s, "t_end_s": t0 + (k + 1) * stride_s,
                    "stride_time_s": stride_s, "peak_swing_flexion_deg": swing, "peak_stance_flexion_deg": stance,
                    "range_of_motion_deg": rom})
    return out


def test_robinson_index_known_values():
    assert symmetry_index_pct(60.0, 45.0) == pytest.approx(100 * (45 - 60) / 52.5)  # -28.571...
    assert symmetry_index_pct(50.0, 50.0) == 0.0
    assert symmetry_index_pct(40.0, 44.0) == pytest.approx(100 * 4 / 42)
    assert symmetry_index_pct(0.2, -0.2, min_mean=1.0) is None  # two near-zero angles: no index


def test_half_stride_offset_pairs_each_left_stride_with_the_right_one_starting_inside_it():
    left = _strides(0.0, 6)
    right = _strides(0.5, 6)
    assert pair_strides(left, right) == [(k, k) for k in range(6)]
    res = symmetry(left, right)
    assert [q["right_phase_pct"] for q in res["pairs"]] == [50.0] * 6 and res["overall"]["right_phase_pct"] == 50.0


def test_missing_strides_do_not_shift_the_pairs():
    left = _strides(0.0, 8)
    right = _strides(0.5, 8, skip=(3,))  # right stride 3.5-4.5 s was rejected (a turn, a missed event)
    pairs = pair_strides(left, right)
    # left stride k (k..k+1 s) goes with the right stride starting at k + 0.5 s, whatever its index
    starts = [(left[i]["t_start_s"], right[j]["t_start_s"]) for i, j in pairs]
    assert starts == [(k, k + 0.5) for k in (0, 1, 2, 4, 5, 6, 7)]
    res = symmetry(left, right)
    assert res["strides"] == {"left": 8, "right": 7, "paired": 7, "unpaired_left": 1, "unpaired_right": 0}
    # a right leg whose first strides were not detected: pairs start later, not by index
    late = _strides(2.5, 5)
    assert [(left[i]["t_start_s"], late[j]["t_start_s"]) for i, j in pair_strides(left, late)] == [
        (k, k + 0.5) for k in range(2, 7)]


def test_a_right_stride_that_barely_overlaps_is_not_a_partner():
    left = _strides(0.0, 3)
    right = _strides(0.9, 3)  # starts at 90 % of each left stride: overlap 0.1 s < 25 %
    assert pair_strides(left, right) == []
    assert symmetry(left, right)["overall"] is None


def test_limp_is_flagged_and_symmetric_gait_is_not():
    left, right = _strides(0.0, 10, swing=45.0, rom=43.0), _strides(0.5, 10)
    res = symmetry(left, right)
    swing = res["overall"]["metrics"]["peak_swing_flexion_deg"]
    assert swing["left"] == 45.0 and swing["right"] == 60.0 and swing["difference"] == 15.0
    assert swing["si_pct"] == pytest.approx(100 * 15 / 52.5)
    assert swing["flagged"]
    assert res["overall"]["flagged"] == ["peak_swing_flexion_deg", "range_of_motion_deg"]
    assert all(p["metrics"]["peak_swing_flexion_deg"]["flagged"] for p in res["pairs"])
    sym = symmetry(_strides(0.0, 10, swing=59.0), _strides(0.5, 10, swing=60.5))
    assert sym["overall"]["flagged"] == [] and not any(
        m["flagged"] for p in sym["pairs"] for m in p["metrics"].values())


def test_threshold_is_a_parameter():
    left, right = _strides(0.0, 5, swing=56.0), _strides(0.5, 5, swing=60.0)  # SI 6.9 %
    assert symmetry(left, right)["overall"]["flagged"] == []
    assert symmetry(left, right, SymmetryParams(threshold_pct=5.0))["overall"]["flagged"] == ["peak_swing_flexion_deg"]
    with pytest.raises(InputError):
        SymmetryParams(threshold_pct=0)


def test_a_long_break_starts_a_new_bout_with_its_own_values():
    left = _strides(0.0, 5, swing=60.0) + _strides(20.0, 5, swing=45.0)
    right = _strides(0.5, 5) + _strides(20.5, 5)
    res = symmetry(left, right)
    assert [b["n_pairs"] for b in res["bouts"]] == [5, 5]
    assert [b["flagged"] for b in res["bouts"]] == [[], ["peak_swing_flexion_deg"]]
    assert res["bouts"][1]["metrics"]["peak_swing_flexion_deg"]["left"] == 45.0
    assert res["overall"]["metrics"]["peak_swing_flexion_deg"]["left"] == pytest.approx(52.5)


def test_stride_items_without_the_metrics_are_refused():
    with pytest.raises(InputError, match="lacks"):
        symmetry([{"t_start_s": 0.0, "t_end_s": 1.0}], [])


def _stride_shape(t: np.ndarray, t0: float, stride_s: float = 1.0) -> np.ndarray:
    """Piecewise linear over one stride from t0 (knots on whole percents): 30 deg at contact falling to 10,
    a stance peak of 18 at 20 %, 5 at 40 %, the swing peak 62 at 70 %, 5 at the end."""
    pct = [0, 10, 20, 30, 40, 70, 100]
    deg = [30.0, 10.0, 18.0, 8.0, 5.0, 62.0, 5.0]
    return np.interp(100.0 * (t - t0) / stride_s, pct, deg)


def test_window_metrics_known_answers():
    t = np.arange(0.0, 3.0, 0.001)
    m = window_metrics(t, _stride_shape(t, 1.0), 1.0, 2.0)
    assert m["peak_swing_flexion_deg"] == pytest.approx(62.0)
    # the stance peak is the largest local maximum before 40 %, not the value at contact (30)
    assert m["peak_stance_flexion_deg"] == pytest.approx(18.0)
    assert m["range_of_motion_deg"] == pytest.approx(57.0)
    # another stride time and amplitude, the same shape: the same percentages
    m2 = window_metrics(t, 2.0 * _stride_shape(t, 0.5, 1.6), 0.5, 2.1)
    assert (m2["peak_swing_flexion_deg"], m2["peak_stance_flexion_deg"]) == pytest.approx((124.0, 36.0))
    # a 30 % stance window moves the split: the stance bump stays, the swing is still the later maximum
    assert window_metrics(t, _stride_shape(t, 1.0), 1.0, 2.0, stance_window_pct=30.0)["peak_stance_flexion_deg"] \
        == pytest.approx(18.0)


def test_window_metrics_outside_the_series_is_none():
    t = np.arange(0.0, 3.0, 0.01)
    assert window_metrics(t, np.zeros_like(t), 2.5, 3.5) is None
    assert window_metrics(t, np.zeros_like(t), 1.0, 1.0) is None


def test_window_metrics_is_the_definition_of_the_strides():
    s = simulate_bilateral_session(7, 100.0, motions=("walking",))["walking"]
    rec = s.recording.left
    truth = s.knee_flexion_deg["left"]
    items = gait_strides(rec.t_s, truth, rec.shank_gyr_rad_s, shank_acc_m_s2=rec.shank_acc_m_s2)["items"]
    assert len(items) >= 10
    for it in items:
        m = window_metrics(rec.t_s, truth, it["t_start_s"], it["t_end_s"])
        for k, v in m.items():
            assert v == pytest.approx(it[k], abs=1e-6), k
