"""The frontend's coach-language mapping (frontend/js/coach.js) and the Progress date axis, run in
Chromium on the served modules. The messages are the backend's own, produced here by the functions
that write them, so a change of wording at the source shows up as a failure here."""

from __future__ import annotations

import re
from datetime import date, timedelta

import pytest

from .test_coach_language import violations

pytestmark = pytest.mark.browser


def backend_messages() -> list[str]:
    """Messages the dashboard shows, as the backend writes them (after the service's coach_message)."""
    from kneetrack.evaluation import comparison_warnings
    from kneetrack.service.messages import coach_message

    raw = comparison_warnings(0.18, None, (4.906, 0.181), 0.5)
    raw += comparison_warnings(-0.9, None, None, 0.5)
    raw += comparison_warnings(0.2, None, None, 0.5)
    raw.append("walking_broken.csv: a single generic CSV must say which columns belong to which segment: --columns "
               "'t=Time,thigh_acc_x=...,thigh_gyr_z=...,shank_acc_x=...,shank_gyr_z=...'")
    raw.append("/work/kneetrack-data/recordings/83/001__thigh__LFemur_imu.txt: 1 non-finite samples at t = 3.2 s. "
               "Remove or interpolate them.")
    return raw + [coach_message(m) for m in raw]


def test_every_backend_message_becomes_a_coach_sentence(js):
    raw = backend_messages()
    out = js("coach.js", "return arg.map((x) => m.coachSentence(x));", raw)
    for message, sentence in zip(raw, out):
        assert sentence and not violations(sentence), (message, sentence, violations(sentence))
    # known answers: what each one says the coach should do
    assert "4.9 s out of step" in out[0] and "upload it again" in out[0]
    assert "other way round" in out[1]
    assert "same leg" in out[2]
    assert "thigh and the shank columns" in out[3]
    assert "Cut the file before the broken part" in out[4]


def test_unknown_messages_are_cleaned_not_lost(js):
    cases = {
        # a sentence that only makes sense on the command line goes; the rest stays
        "The gyro bias looks large. Process it with --method paper --aa-axes to check.": "The gyro bias looks large.",
        "Shift its t, or search further (kneetrack evaluate --max-lag).": "Shift its time column, or search further.",
        "Set --side to left.": "Set the session's leg to left.",
        "hinge_fit_rms_deg_s is 3.2": "Hinge fit rms (°/s) is 3.2",
        "axis_sign_residual_m_s2 high": "Axis sign residual (m/s²) high",
        "could not read /work/data/recordings/3/002__shank.csv": "Could not read shank.csv",
        "name it knee_flexion_deg": "Name it knee_flexion_deg",
    }
    got = js("coach.js", "return arg.map((x) => m.plainWords(x));", list(cases))
    assert dict(zip(cases, got)) == cases
    # nothing usable left: a sentence that still says where to look
    assert js("coach.js", "return m.coachSentence('kneetrack process --help');")


def test_the_raw_text_stays_behind_a_closed_details_toggle(js):
    raw = "the reference matches better with its t moved by +250 ms (kneetrack evaluate --max-lag)"
    el = js("coach.js", """const el = m.coachMessage(arg, 'li'); document.body.append(el);
        const d = el.querySelector('details');
        const r = {tag: el.tagName, text: el.querySelector('.coach-text').textContent, open: d && d.open,
                   raw: d && d.querySelector('code').textContent, shown: el.innerText}; el.remove(); return r;""", raw)
    assert el["tag"] == "LI" and el["open"] is False and el["raw"] == raw
    assert "0.3 s out of step" in el["text"] and not violations(el["shown"])
    same = js("coach.js", "return m.coachMessage('The reference is missing.').querySelector('details');")
    assert same is None  # nothing more to show


def test_the_quality_report_shows_words_and_hides_raw_keys(js):
    quality = {"source": "motion", "hinge_fit_rms_deg_s": 3.21, "axis_sign_residual_m_s2": 0.4, "converging": False,
               "confidence": 0.71, "confidence_label": "high", "warnings": ["no standing period for the zero: the angle's zero is a guess"]}
    out = js("components/quality.js", """const el = m.qualityList(arg); document.body.append(el);
        const r = {shown: el.innerText, details: el.querySelectorAll('details').length,
                   open: [...el.querySelectorAll('details')].some((d) => d.open)}; el.remove(); return r;""", quality)
    assert out["details"] >= 1 and not out["open"]
    assert not violations(out["shown"]), violations(out["shown"])
    assert "3.21" in out["shown"] and "high" in out["shown"] and "two seconds of standing" in out["shown"]


def test_the_progress_date_axis_of_one_session_and_of_many(js):
    one = js("plots.js", "return m.sessionDateAxis(['2026-01-15']);")
    lo, hi = (date.fromisoformat(d) for d in one["range"])
    assert lo < date(2026, 1, 15) < hi and (hi - lo).days >= 14
    assert one["type"] == "date" and not re.search(r"%[HIMSL]", one["tickformat"])
    assert one["dtick"] >= 86_400_000 and one["dtick"] % 86_400_000 == 0  # whole days
    many = [str(date(2026, 1, 1) + timedelta(days=30 * k)) for k in range(12)]
    axis = js("plots.js", "return m.sessionDateAxis(arg);", many)
    lo, hi = (date.fromisoformat(d) for d in axis["range"])
    assert lo < date(2026, 1, 1) and hi > date.fromisoformat(many[-1])
    assert isinstance(axis["dtick"], str) and axis["dtick"].startswith("M")  # monthly ticks over a year


def test_the_live_plot_grows_to_keep_the_highest_angle_in_view(js):
    got = js("plots.js", "return [m.liveYTop(100, [10, 60]), m.liveYTop(100, [112.3]), m.liveYTop(120, [40]), m.liveYTop(100, [NaN])];")
    assert got == [100, 120, 120, 100]  # 112.3 + 5 margin -> 120; never down again; nothing finite: as it was
