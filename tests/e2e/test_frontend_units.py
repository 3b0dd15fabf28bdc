"""The dashboard's pure JavaScript functions, run in Chromium on the served
modules (no backend data needed). Expected values are computed here in Python
from the inputs, not copied from the JavaScript."""

from __future__ import annotations

import math
import statistics

import pytest

pytestmark = pytest.mark.browser


def test_router_parses_every_page(js):
    routes = js("router.js", "return arg.map(x => m.parseHash(x));", [
        "", "#/athletes", "#/athletes/3", "#/athletes/3/progress", "#/sessions/5", "#/sessions/5/live",
        "#/recordings/9", "#/compare?a=9&b=12", "#/nope/1"])
    names = [r["name"] for r in routes]
    assert names == ["athletes", "athletes", "athlete", "progress", "session", "live", "recording", "compare", "notfound"]
    assert routes[2]["params"] == {"id": 3} and routes[5]["params"] == {"id": 5}
    assert routes[7]["query"] == {"a": "9", "b": "12"}
    assert js("router.js", "return m.href('/compare', {a: 9, b: 12, c: ''});") == "#/compare?a=9&b=12"


def test_mean_sd_band_matches_numbers(js):
    mean, sd = [10.0, 20.0, 35.5], [1.0, 2.5, 0.0]
    upper, lower = js("plots.js", "const t = m.bandTraces([0, 50, 100], arg[0], arg[1], 'x', '#1f5fbf'); return [t[0].y, t[1].y];",
                      [mean, sd])
    assert upper == [m + s for m, s in zip(mean, sd)]
    assert lower == [m - s for m, s in zip(mean, sd)]
    values = [61.2, 58.9, 63.4, 60.0]
    got = js("format.js", "return m.meanAndSd(arg);", values)
    assert got["mean"] == pytest.approx(statistics.mean(values))
    assert got["sd"] == pytest.approx(statistics.stdev(values))


def test_reference_figure_has_error_panel(js):
    fig = js("plots.js", """return m.angleFigure([{name: 'Estimate', t: [0, 1], y: [1, 2]}],
        {t: [0, 1], reference_deg: [1.5, 2.5], error_deg: [-0.5, -0.5]});""")
    names = [d["name"] for d in fig["data"]]
    assert names[0] == "Estimate" and any("Reference" in n for n in names) and any("Error" in n for n in names)
    err = next(d for d in fig["data"] if "Error" in d["name"])
    assert err["yaxis"] == "y2" and fig["layout"]["xaxis"]["rangeslider"]["visible"] is True


def test_bland_altman_figure_draws_bias_and_limits(js):
    ref = {"reference_deg": [0.0, 10.0, 20.0, 30.0], "estimate_deg": [1.0, 12.0, 23.0, 34.0], "error_deg": [1.0, 2.0, 3.0, 4.0]}
    metrics = {"bias_deg": 2.5, "limits_of_agreement_deg": [0.0, 5.0]}
    fig = js("plots.js", "return m.blandAltmanFigure(arg[0], arg[1]);", [ref, metrics])
    pts = fig["data"][0]
    assert pts["x"] == [0.5, 11.0, 21.5, 32.0] and pts["y"] == [1.0, 2.0, 3.0, 4.0]
    lines = {d["name"].split(" ")[0]: d["y"] for d in fig["data"][1:]}
    assert lines == {"Bias": [2.5, 2.5], "Lower": [0.0, 0.0], "Upper": [5.0, 5.0]}
    thin = js("plots.js", "return m.blandAltmanFigure(arg[0], null, 2);", [ref, None])
    assert len(thin["data"]) == 1 and thin["data"][0]["y"] == [1.0, 3.0]  # no metrics: points only, thinned evenly
    gap = {k: v[:2] + [None] + v[2:] for k, v in ref.items()}  # the series marks a reference gap with a null row
    assert js("plots.js", "return m.blandAltmanFigure(arg, null).data[0].x;", gap) == [0.5, 11.0, 21.5, 32.0]


def test_reference_stats_show_agreement_when_present(js):
    new = {"rmse_deg": 3.1, "rmse_offset_aligned_deg": 2.2, "pearson_r": 0.99, "offset_deg": 1.0, "time_offset_s": 0.01, "n": 900,
           "bias_deg": 1.25, "limits_of_agreement_deg": [-3.0, 5.5], "gain": 1.104, "peak_error_deg": 4.5, "n_peaks": 12}
    text = js("views/recording.js", "return m.referenceStats(arg).textContent;", new)
    assert "1.25° (-3.0 to 5.5°)" in text and "1.104" in text and "4.50° (12 peaks)" in text
    old = {k: new[k] for k in ("rmse_deg", "rmse_offset_aligned_deg", "pearson_r", "offset_deg", "time_offset_s", "n")}
    assert "Amplitude gain" not in js("views/recording.js", "return m.referenceStats(arg).textContent;", old)
    assert "gaps" not in text
    gappy = new | {"reference_gaps": {"count": 2, "total_s": 1.5, "max_gap_s": 0.015}}
    assert "Reference gaps (left out)2 (1.50 s)" in js("views/recording.js", "return m.referenceStats(arg).textContent;", gappy)
    flipped = new | {"warnings": ["the reference and the estimate run in opposite directions (r = 0.99 with ...)"]}
    # said in the coach's words (frontend/js/coach.js), the server's text behind the closed Details toggle
    shown = js("views/recording.js", """const el = m.referenceStats(arg); document.body.append(el);
        const r = [el.innerText, el.querySelector('.reference-warnings details').textContent]; el.remove(); return r;""", flipped)
    assert "⚠ The reference counts flexion the other way round" in shown[0]
    assert "run in opposite directions" not in shown[0] and "run in opposite directions" in shown[1]


def test_file_names_give_roles_and_references(js):
    got = js("format.js", "return arg.map(n => [m.guessFromFilename(n), m.referenceTarget(n)]);",
             ["still.csv", "AA_rotation.csv", "walking.csv", "run-3ms_thigh.csv", "walking_truth.csv", "S02_continuous.csv"])
    roles = [g[0]["role"] for g in got]
    assert roles == ["still", "aa", "trial", "trial", "trial", "continuous"]
    assert got[2][0]["motion"] == "walking"
    assert [g[1] for g in got] == [None, None, None, None, "walking", None]


def test_dropped_files_pair_reference_with_recording(js):
    plan = js("components/upload.js", """
        const files = arg.map(n => new File(['t,x'], n));
        const p = m.planDroppedFiles(files, {side: 'left'});
        return {items: p.items.map(i => [i.files.file.name, i.role, i.side, i.reference && i.reference.name]),
                unmatched: p.unmatched.map(f => f.name)};""",
              ["still.csv", "walking.csv", "walking_truth.csv", "squats_truth.csv"])
    assert plan["items"] == [["still.csv", "still", "left", None], ["walking.csv", "trial", "left", "walking_truth.csv"]]
    assert plan["unmatched"] == ["squats_truth.csv"]


def test_countdown_and_decimation(js):
    got = js("live.js", "return arg.map(([e, d]) => m.countdown(e, d));", [[0, 10], [0.2, 10], [9.99, 10], [12, 10], [None, 20]])
    assert got == [10, math.ceil(10 - 0.2), 1, 0, 20]
    t = [i / 1000 for i in range(1000)]
    y = [float(i) for i in range(1000)]
    d = js("live.js", "return m.decimate(arg[0], arg[1], 1000, 100);", [t, y])
    assert len(d["t"]) == 100 and d["y"][:3] == [0.0, 10.0, 20.0]


def test_every_server_phase_has_a_clear_state(js):
    # the live service's phases, as its module docstring lists them
    import re

    from kneetrack.service.live import session

    phases = sorted(set(re.findall(r"``(\w+)``", session.__doc__.split("Phases", 1)[1])))
    assert {"idle", "still", "motion_calibrating", "live", "stopped"} <= set(phases)
    views = js("live.js", "return arg.map(p => m.phaseView(p));", phases)
    states = {p: v["state"] for p, v in zip(phases, views)}
    assert states["live"] == "live" and states["stopped"] == "stopped" and states["still"] == "calibrating"
    assert all(v["title"] and v["icon"] for v in views), "every state needs words and an icon, not colour only"
    assert js("live.js", "return m.phaseView('live', {connected: false}).state;") == "connecting"
    assert js("live.js", "return m.phaseView('warp-speed').state;") == "error"


def test_motion_calibration_note(js):
    q = {"source": "motion", "confidence": 0.934, "warnings": ["no standing period found: zero at the 1st percentile."]}
    note = js("live.js", "return m.motionCalibrationNote(arg);", q)
    assert note == "Calibrated from the motion (confidence 0.93). No standing period found: zero at the 1st percentile."
    assert js("live.js", "return m.motionCalibrationNote(arg);", {"source": "still+aa", "confidence": 1}) == ""
    assert js("live.js", "return m.motionCalibrationNote(null);") == ""


def test_comparison_rows_difference(js):
    a = {"min_deg": 1.0, "max_deg": 60.0, "mean_deg": 20.0, "strides": {"peak_swing_flexion_deg_mean": 61.5, "count": 10}}
    b = {"min_deg": 2.0, "max_deg": 57.5, "mean_deg": 21.0, "strides": {"peak_swing_flexion_deg_mean": 58.0, "count": 11}}
    rows = js("views/compare.js", "return m.comparisonRows(arg[0], arg[1], {rmse_deg: 2.0, pearson_r: 0.99}, {rmse_deg: 3.5, pearson_r: 0.97});", [a, b])
    by_label = {r[0]: r[1:] for r in rows}
    assert by_label["Peak flexion, swing (°)"] == [61.5, 58.0, pytest.approx(58.0 - 61.5)]
    assert by_label["Max angle (°)"][2] == pytest.approx(57.5 - 60.0)
    assert by_label["RMSE vs reference (°)"][2] == pytest.approx(1.5)
    assert "Peak flexion per repetition (°)" not in by_label  # neither has repetitions


def test_server_paths_are_shortened_in_messages(js):
    # the server names files as they were uploaded (FileStore's storage names never reach the page)
    msg = "/tmp/data/recordings/3/input/bad.csv: missing column t"
    assert js("format.js", "return m.cleanMessage(arg);", msg) == "bad.csv: missing column t"


def test_method_choices_come_from_the_server(js):
    served = js("api.js", "return m.request('GET', '/api/methods');")
    assert [x["name"] for x in served] == ["fusion", "paper"] and sum(x["default"] for x in served) == 1
    got = js("methods.js", """return [m.methodLabel(arg, 'paper'), m.methodLabel(arg, 'magic'), m.defaultMethod(arg),
        m.otherMethods(arg, 'fusion').map(x => x.name), m.methodOptions(arg)];""", served)
    labels = {x["name"]: x["label"] for x in served}
    assert got == [labels["paper"], "magic", "fusion", ["paper"], labels]
    options = js("components/upload.js", "return m.uploadMethodOptions(arg);", served)
    assert list(options) == ["fusion", "paper", "both"]


def test_a_method_result_being_computed_is_pending(js):
    got = js("api.js", "return arg.map(b => m.isPending(b));", [
        {"status": "queued", "method": "paper"}, {"status": "processing", "progress_pct": 40},
        {"recording_id": 1, "method": "paper", "t": [0], "knee_flexion_deg": [1]}, None])
    assert got == [True, True, False, False]
    summary = js("views/compare.js", "return m.angleSummary({knee_flexion_deg: arg});", [3.0, None, -1.5, 60.25])
    assert summary == {"min_deg": -1.5, "max_deg": 60.25}


def test_user_text_is_never_markup(js):
    html = js("views/athletes.js", """
        const t = m.athleteTable([{id: 1, name: '<img src=x onerror=alert(1)>', side: 'left', n_sessions: 0, notes: '<b>x</b>'}]);
        return [t.querySelectorAll('img').length, t.querySelectorAll('b').length, t.textContent];""")
    assert html[0] == 0 and html[1] == 0 and "<img src=x" in html[2]


def test_live_health_line_follows_the_flags(js):
    steps = js("live.js", """
        let hs = null; const out = [];
        for (const [flags, t] of arg) { const v = m.healthView(hs, flags, t); hs = v.health; out.push(v.text); }
        return out;""", [
        [{"acc_rejected": 0, "converging": 0}, 1.0],
        [{"acc_rejected": 3, "converging": 0}, 1.02],   # an impact
        [{"acc_rejected": 0, "converging": 0}, 1.9],    # still shown within 1 s of it
        [{"acc_rejected": 0, "converging": 0}, 2.1],    # gone after 1 s
        [{"acc_rejected": 0, "converging": 40}, 2.2],   # a filter that started in motion
        [None, 2.3],                                    # a message without flags: nothing claimed
    ])
    assert steps[0] == "" and steps[3] == "" and steps[5] == ""
    assert "accelerometer" in steps[1] and steps[2] == steps[1]
    assert "settling" in steps[4] and "accelerometer" not in steps[4]


LINK_LABEL = '<a href="https://x.example/">click</a> & <b>bold</b>'


def test_plot_labels_are_text(js):
    # Plotly renders <a href>, <b>, <br> and entities in text: every label is escaped first
    escaped = js("plots.js", "return m.plotText(arg);", LINK_LABEL)
    assert "<" not in escaped and ">" not in escaped
    assert escaped == LINK_LABEL.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    fig = js("plots.js", """const a = m.angleFigure([{name: arg, t: [0, 1], y: [1, 2]}]);
        const c = m.cycleFigure([{name: arg, pct: [0, 100], mean_deg: [1, 2], sd_deg: [0, 0], curves_deg: [[1, 2]]}]);
        const p = m.progressFigure([{date: '2026-01-01', mean: 1, sd: 0, n: 3}], arg);
        return [a, c, p];""", LINK_LABEL)
    texts = [t.get("name", "") for f in fig for t in f["data"]] + [t.get("hovertemplate", "") for f in fig for t in f["data"]]
    texts += [f["layout"]["yaxis"]["title"]["text"] for f in fig]
    assert all("<a" not in s and "<b>" not in s for s in texts), texts
    assert sum("&lt;a href" in s for s in texts) >= 6


def test_plotly_draws_a_link_label_as_text(js):
    # drawn by the real Plotly: the legend shows the label as typed, and no <a> is in the plot
    got = js("plots.js", """
        const el = document.createElement('div'); el.style.width = '600px'; el.style.height = '300px';
        document.body.append(el);
        const fig = m.angleFigure([{name: arg, t: [0, 1], y: [1, 2]}, {name: 'other', t: [0, 1], y: [2, 3]}]);
        await m.draw(el, fig);
        const out = {links: el.querySelectorAll('a').length,
                     legend: [...el.querySelectorAll('.legendtext')].map(n => n.textContent)};
        fig.data[0].name = arg;  // the same label unescaped: Plotly makes it a link (what this test guards against)
        await window.Plotly.newPlot(el, fig.data, fig.layout);
        out.rawLinks = el.querySelectorAll('a').length;
        window.Plotly.purge(el); el.remove();
        return out;""", LINK_LABEL)
    assert got["rawLinks"] >= 1
    assert got["links"] == 0
    assert got["legend"] == [LINK_LABEL, "other"]


def test_roles_offer_only_what_they_may_do(js):
    got = js("auth.js", """return ['admin', 'coach', 'athlete'].map(role => ['write', 'live', 'delete', 'export', 'users', 'audit']
        .filter(a => m.can(a, {role})));""")
    assert got == [["write", "live", "delete", "export", "users", "audit"], ["write", "live", "delete", "export"], ["export"]]
    assert js("auth.js", "return [m.ownAthleteHash({role: 'athlete', athlete_id: 4}), m.ownAthleteHash({role: 'coach', athlete_id: null})];") \
        == ["#/athletes/4", None]


def test_login_remembers_only_pages_of_the_app(js):
    got = js("api.js", "return arg.map(h => m.loginHash(h));", ["#/sessions/3?x=1", "#/login?next=%23%2Fusers", "https://evil.example/", ""])
    assert got == ["#/login?next=%23%2Fsessions%2F3%3Fx%3D1", "#/login", "#/login", "#/login"]
    nxt = js("views/login.js", "return arg.map(n => m.nextHash({next: n}));", ["#/sessions/3", "//evil.example", "javascript:alert(1)", "#/setup"])
    assert nxt == ["#/sessions/3", "#/athletes", "#/athletes", "#/athletes"]


def test_qr_svg_is_rebuilt_from_an_allow_list(js):
    hostile = ('<?xml version="1.0"?><svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 29 29" onload="window.pwned=1">'
               '<script>window.pwned=2</script><a href="https://x.example/"><path d="M1 1h7"/></a>'
               '<foreignObject><div xmlns="http://www.w3.org/1999/xhtml">hi</div></foreignObject>'
               '<path d="M0 0h7v7h-7z" fill="#000" style="fill:url(https://x.example/)"/></svg>')
    got = js("components/gateway.js", """const el = m.qrFromSvgText(arg[0]);
        return {tag: el.localName, html: el.outerHTML, bad: m.qrFromSvgText(arg[1]), html2: m.qrFromSvgText('<p>x</p>')};""",
             [hostile, "not svg <"])
    assert got["tag"] == "svg" and 'd="M0 0h7v7h-7z"' in got["html"] and 'viewBox="0 0 29 29"' in got["html"]
    for bad in ("script", "onload", "<a", "href", "foreignObject", "style", "pwned"):
        assert bad not in got["html"], bad
    assert got["bad"] is None and got["html2"] is None
