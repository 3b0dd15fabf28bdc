"""Issue 25's layout defects, each in Chromium at 1280 x 800, 1366 x 768 and 800 x 1280 on the demo
session: calibration-quality values on one line (not one character per line), a Progress chart of
one session with a date axis (no "23:59:59.999" ticks), a recording that is not found said at once
(one request, no retries) with the old page gone at navigation, a toast that covers nothing, and no
focus frame around the page after a navigation."""

from __future__ import annotations

import re

import pytest

from .demo_session import DEMO_FOLDER, demo_page, load_demo

pytestmark = pytest.mark.browser

VIEWPORTS = [{"width": 1280, "height": 800}, {"width": 1366, "height": 768}, {"width": 800, "height": 1280}]
IDS = [f"{v['width']}x{v['height']}" for v in VIEWPORTS]


@pytest.fixture(scope="module")
def demo(server):
    return load_demo(server)


@pytest.fixture(params=VIEWPORTS, ids=IDS)
def coach(request, browser, server, demo):
    context, page = demo_page(browser, server, demo, request.param)
    yield page
    assert not page.js_errors, page.js_errors
    context.close()


def tall_values(page, selector: str) -> list[str]:
    """The values under ``selector`` taller than 1.5 of their line heights (a wrapped value)."""
    return page.evaluate("""(sel) => [...document.querySelectorAll(sel)].filter((el) => el.offsetParent !== null)
        .map((el) => { const cs = getComputedStyle(el); const lh = parseFloat(cs.lineHeight) || 1.45 * parseFloat(cs.fontSize);
                       return [el.textContent, el.getBoundingClientRect().height, lh]; })
        .filter(([, hgt, lh]) => hgt > 1.5 * lh).map(([t, hgt, lh]) => `${t} (${hgt.toFixed(0)} px, line ${lh.toFixed(0)} px)`)""",
                         selector)


def test_calibration_quality_values_stay_on_one_line(server, coach, demo):
    for rid in (demo.recording_ids["walking"], demo.recording_ids["running"]):
        coach.goto(f"{server.url}/#/recordings/{rid}")
        card = coach.locator("section:has(#cal-q-title)")
        card.locator("dd").first.wait_for(timeout=30_000)
        assert card.locator("dd").count() >= 3
        assert not tall_values(coach, "section:has(#cal-q-title) .quality > dl dd")
        # the raw values, opened: scalars on one line too
        card.locator("details.raw-details > summary").first.click()
        scalar = "section:has(#cal-q-title) .kv-raw dd"
        bad = [v for v in tall_values(coach, scalar) if "," not in v]
        assert not bad, bad
    coach.goto(f"{server.url}/#/sessions/{demo.session_id}")
    coach.locator("section:has(#cal-title) dd").first.wait_for(timeout=30_000)
    assert not tall_values(coach, "section:has(#cal-title) .quality > dl dd")


def test_metric_cards_keep_their_values_inside(server, coach, demo):
    coach.goto(f"{server.url}/#/recordings/{demo.recording_ids['running']}")
    coach.wait_for_selector('[data-metric="cadence"] .metric-value', timeout=30_000)
    out = coach.evaluate("""() => [...document.querySelectorAll('.metric')].map((card) => {
        const box = card.getBoundingClientRect();
        const spill = [...card.querySelectorAll('*')].filter((el) => el.getBoundingClientRect().right > box.right + 0.5);
        return spill.length ? `${card.dataset.metric}: ${spill.map((el) => `${el.className} ${el.getBoundingClientRect().right.toFixed(1)} > ${box.right.toFixed(1)}`)}` : null; }).filter(Boolean)""")
    assert not out, f"values outside their card: {out}"


def test_progress_of_one_session_has_a_date_axis(server, coach, demo):
    coach.goto(f"{server.url}/#/athletes/{demo.athlete_id}/progress?motion=walking")
    coach.wait_for_selector("#progress-plot .xtick text", timeout=30_000)
    assert coach.locator("#progress-table tbody tr").count() >= 1
    dates = {d for d in coach.eval_on_selector_all("#progress-table tbody tr td:first-child", "tds => tds.map(t => t.textContent)")}
    assert len(dates) == 1, "the demo athlete has one session"
    assert coach.locator("#progress-trend").count() == 0, "no trend over time from one day"
    ticks = coach.eval_on_selector_all("#progress-plot .xtick text", "ts => ts.map(t => t.textContent)")
    assert ticks, "the date axis has ticks"
    assert not [t for t in ticks if re.search(r"\d:\d\d", t)], f"ticks at times of day: {ticks}"
    from kneetrack.service.demo import DEMO_DATE

    year = DEMO_DATE[:4]
    assert all(re.fullmatch(r"\d{1,2} [A-Z][a-z]{2} \d{4}", t) for t in ticks), ticks
    assert any(year in t for t in ticks)
    assert len(set(ticks)) == len(ticks), f"a date repeated on the axis: {ticks}"


def test_a_recording_not_found_is_said_at_once_and_the_old_page_goes(server, coach, demo):
    coach.goto(f"{server.url}/#/recordings/{demo.recording_ids['walking']}")
    coach.wait_for_selector("#angle-plot .main-svg", timeout=30_000)
    asked = []
    coach.on("request", lambda r: asked.append(r.url) if "/api/recordings/999999" in r.url else None)
    # the old page is gone when the navigation happens (the page's own hashchange listener runs first)
    gone = coach.evaluate("""() => new Promise((resolve) => {
        window.addEventListener('hashchange', () => resolve(document.getElementById('angle-plot') === null), { once: true });
        location.hash = '#/recordings/999999'; })""")
    assert gone, "the previous recording stayed on screen after the navigation"
    t0 = coach.evaluate("performance.now()")
    coach.wait_for_selector("#not-found", timeout=5_000)
    elapsed_ms = coach.evaluate("performance.now()") - t0
    print(f"not found shown {elapsed_ms:.0f} ms after the navigation")
    assert elapsed_ms < 1000, f"'not found' took {elapsed_ms:.0f} ms"
    assert "Not found" in coach.locator("#not-found h1").inner_text()
    assert len(asked) == 1, f"a 404 is final, asked {len(asked)} times"


def test_a_toast_covers_nothing(server, coach, demo):
    rid = demo.recording_ids["walking"]
    coach.goto(f"{server.url}/#/recordings/{rid}")
    coach.wait_for_selector("#reference-stats", timeout=30_000)
    # attach the same reference again: the page says so in a toast, and re-renders
    coach.set_input_files("#reference-file", str(DEMO_FOLDER / "walking_truth.csv"))
    toast = coach.locator("#toast")
    toast.wait_for(state="visible", timeout=20_000)
    coach.wait_for_selector("#reference-stats")
    boxes = coach.evaluate("""() => { const r = (el) => { const b = el.getBoundingClientRect(); return [b.left, b.top, b.right, b.bottom]; };
        const t = document.getElementById('toast');
        return { toast: r(t), stats: r(document.getElementById('reference-stats')), app: r(document.getElementById('app')),
                 crumbs: r(document.getElementById('breadcrumbs').querySelector('ol') || document.getElementById('breadcrumbs')),
                 inside: [...document.elementsFromPoint((r(t)[0] + r(t)[2]) / 2, (r(t)[1] + r(t)[3]) / 2)]
                   .filter((e) => !t.contains(e) && e !== t).map((e) => e.id || e.tagName) }; }""")

    def overlap(a, b):
        return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]

    assert not overlap(boxes["toast"], boxes["stats"]), boxes
    assert not overlap(boxes["toast"], boxes["app"]), f"the toast covers the page: {boxes}"
    assert not overlap(boxes["toast"], boxes["crumbs"]), f"the toast covers the breadcrumbs: {boxes}"
    assert "app" not in boxes["inside"], boxes


def test_no_focus_frame_around_the_page_after_a_navigation(server, coach, demo):
    coach.goto(f"{server.url}/#/athletes/{demo.athlete_id}")
    link = coach.locator(f'a[href="#/sessions/{demo.session_id}"]').first
    link.wait_for(timeout=30_000)
    link.focus()
    coach.keyboard.press("Enter")  # by keyboard: the case where a browser shows focus frames
    coach.wait_for_url(f"**#/sessions/{demo.session_id}")
    coach.wait_for_function("() => document.activeElement && document.activeElement.id === 'app'")
    style = coach.evaluate("() => { const cs = getComputedStyle(document.getElementById('app')); "
                           "return [cs.outlineStyle, cs.outlineWidth, document.getElementById('app').matches(':focus-visible')]; }")
    assert style[0] == "none" or style[1] == "0px", f"a focus frame around the page: {style}"
    # the page's own controls keep their visible focus
    coach.keyboard.press("Tab")
    ring = coach.evaluate("() => { const el = document.activeElement; const cs = getComputedStyle(el); "
                          "return [el.tagName, cs.outlineStyle, cs.outlineWidth]; }")
    assert ring[1] != "none" and ring[2] != "0px", f"the next control lost its focus ring: {ring}"
