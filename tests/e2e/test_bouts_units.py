"""The bouts component's pure functions, run in Chromium on the served modules; expected values
are built here from the inputs."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.browser

BOUTS = [
    {"index": 0, "activity": "standing", "pace": None, "t_start_s": 0.0, "t_end_s": 10.0, "duration_s": 10.0,
     "cycle_kind": None, "n_cycles": 0, "cadence_steps_per_min": None, "peak_stance_flexion_deg": None,
     "peak_swing_flexion_deg": None, "range_of_motion_deg": 1.25, "peak_flexion_deg": 1.5, "source": "auto"},
    {"index": 1, "activity": "running", "pace": "jogging", "t_start_s": 10.0, "t_end_s": 30.0, "duration_s": 20.0,
     "cycle_kind": "stride", "n_cycles": 24, "cadence_steps_per_min": 151.4, "peak_stance_flexion_deg": 35.0,
     "peak_swing_flexion_deg": 88.2, "range_of_motion_deg": 80.0, "peak_flexion_deg": 88.2, "source": "coach"},
    {"index": 2, "activity": "squats", "pace": None, "t_start_s": 30.0, "t_end_s": 45.0, "duration_s": 15.0,
     "cycle_kind": "repetition", "n_cycles": 5, "cadence_steps_per_min": None, "peak_stance_flexion_deg": None,
     "peak_swing_flexion_deg": None, "range_of_motion_deg": 90.0, "peak_flexion_deg": 91.0, "source": "auto"},
]


def test_bands_span_each_bout(js):
    shapes = js("components/bouts.js", "return m.boutShapes(arg, 1);", BOUTS)
    assert [(s["x0"], s["x1"]) for s in shapes] == [(b["t_start_s"], b["t_end_s"]) for b in BOUTS]
    assert [s["line"]["width"] for s in shapes] == [0, 2, 0]  # the selected bout is outlined
    assert all(s["yref"] == "paper" and s["y0"] == 0 and s["y1"] == 1 for s in shapes)
    colors = js("components/bouts.js", "return m.ACTIVITY_COLORS;")
    assert len({colors[b["activity"]] for b in BOUTS}) == 3


def test_rows_read_as_a_coach_reads_them(js):
    rows = js("components/bouts.js", "return arg.map(m.boutRow);", BOUTS)
    assert rows[1][1] == "Running (jogging)" and rows[1][4] == "24 strides" and rows[1][5] == "151"
    assert rows[1][-1] == "coach" and rows[0][-1] == "auto"
    assert rows[0][4] == "–" and rows[0][5] == "–"
    assert rows[2][4] == "5 reps" and rows[2][7].startswith("91")


def test_progress_offers_the_activities_then_the_other_labels(js):
    got = js("views/progress.js", "return m.progressChoices(arg);", ["live", "running", "s02"])
    assert got[:5] == ["walking", "running", "jogging", "squats", "jumps"] and got[5:] == ["live", "s02"]


def test_labels_name_the_jogging_pace_only(js):
    got = js("components/bouts.js", "return arg.map(m.activityLabel);",
             [{"activity": "running", "pace": "jogging"}, {"activity": "running", "pace": "running"},
              {"activity": "walking", "pace": None}])
    assert got == ["Running (jogging)", "Running", "Walking"]
