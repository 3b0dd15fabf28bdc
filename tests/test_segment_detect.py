"""--calibration auto: finding still standing and the AA rotation inside one recording."""

from __future__ import annotations

import numpy as np
import pytest

from kneetrack.errors import CalibrationError, InputError
from kneetrack.segment_detect import find_calibration_segments, resolve_calibration_segments

simulate = pytest.importorskip("kneetrack.simulate", reason="the simulator (kneetrack.simulate) is not installed")


@pytest.fixture(scope="module", params=[(3, "right"), (8, "left")], ids=["seed3-right", "seed8-left"])
def session(request):
    seed, side = request.param
    athlete = simulate.random_athlete(seed, side=side)
    return simulate.simulate_continuous(athlete=athlete, seed=seed, motions=("walking", "squats", "jumps"),
                                        sampling_rate_hz=100.0, motion_s=8.0)


def _truth(session):
    seg = {label: (a, b) for label, a, b in session.segments}
    reps = [r for r in session.events["repetitions"] if seg["aa"][0] <= r[0] < seg["aa"][1]]
    return seg, (reps[0][0], reps[-1][1])


def test_aa_found_within_half_a_second_of_the_true_motion(session) -> None:
    seg, (aa0, aa1) = _truth(session)
    found = find_calibration_segments(session.recording)
    assert found["aa"][0] == pytest.approx(aa0, abs=0.5)
    assert found["aa"][1] == pytest.approx(aa1, abs=0.5)
    # and inside the AA part of the session
    assert seg["aa"][0] - 0.5 <= found["aa"][0] and found["aa"][1] <= seg["aa"][1] + 0.5
    q = found["quality"]["aa"]
    assert q["amplitude_deg"] > 15 and q["norm_mismatch"] < 0.3


def test_still_found_in_the_standing_before_aa(session) -> None:
    seg, (aa0, _) = _truth(session)
    found = find_calibration_segments(session.recording)
    s0, s1 = found["still"]
    assert s0 == pytest.approx(seg["still"][0], abs=0.5)
    # the still part and the following settle/lead-in are all quiet standing: the detected range covers
    # the true still part and ends before the AA motion begins
    assert s1 >= seg["still"][1] - 0.5 and s1 < aa0
    q = found["quality"]["still"]
    assert abs(q["thigh_acc_norm_m_s2"] - 9.81) < 0.3 and q["shank_gyr_std_rad_s"] < 0.06


def test_motions_without_aa_are_not_mistaken_for_it() -> None:
    for motion in ("walking", "squats", "running"):
        trial = simulate.simulate_trial(motion, 12.0, sampling_rate_hz=100.0, seed=5)
        with pytest.raises(CalibrationError, match="no AA-rotation segment"):
            find_calibration_segments(trial.recording)


def test_real_walk_has_standing_but_no_aa(shared_data) -> None:
    from kneetrack.io.loaders import read_recording

    d = shared_data / "real" / "gaittoolbox-S02-walk"
    rec, _ = read_recording(thigh=d / "S02-Trial-Walk-1-000_00B40C3C.txt", shank=d / "S02-Trial-Walk-1-000_00B40C47.txt")
    with pytest.raises(CalibrationError, match=r"still standing was found at 0\.0-1[01]\.\d s, but no AA") as e:
        find_calibration_segments(rec)
    assert "--aa-range" in str(e.value)
    assert e.value.quality["still"]["duration_s"] > 9


def test_given_ranges_override_detection(session) -> None:
    rec = session.recording
    still, aa, info = resolve_calibration_segments(rec, still_range=(1.0, 5.0), aa_range=(14.0, 20.0))
    assert info["still_source"] == info["aa_source"] == "given" and "detected" not in info
    assert still.t_s[0] >= 1.0 and still.t_s[-1] < 5.0 and aa.t_s[0] >= 14.0
    still2, aa2, info2 = resolve_calibration_segments(rec, still_range=(1.0, 5.0))
    assert info2["aa_source"] == "auto" and len(aa2) > 100
    with pytest.raises(InputError, match="outside the recording"):
        resolve_calibration_segments(rec, still_range=(500.0, 510.0), aa_range=(14.0, 20.0))


def test_detection_does_not_depend_on_the_sampling_rate(session) -> None:
    rec = session.recording
    idx = np.arange(0, len(rec), 2)  # 50 Hz
    half = rec.take(idx)
    a, b = find_calibration_segments(rec), find_calibration_segments(half)
    assert np.allclose(a["aa"], b["aa"], atol=0.25)


@pytest.mark.parametrize("seed", [4, 9])
def test_auto_calibration_matches_the_simulated_segments_within_half_a_second(seed):
    from kneetrack.simulate import random_athlete, simulate_continuous

    trial = simulate_continuous(random_athlete(seed), seed=seed, motions=("walking", "squats"), motion_s=12.0,
                                sampling_rate_hz=200.0)
    truth = {label: (a, b) for label, a, b in trial.segments if label in ("still", "aa")}
    found = find_calibration_segments(trial.recording)
    for label in ("still", "aa"):
        assert np.allclose(found[label], truth[label], atol=0.5), (label, found[label], truth[label])
