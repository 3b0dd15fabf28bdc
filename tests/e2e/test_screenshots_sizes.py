"""The dashboard at 1280 x 800 (a laptop at the treadmill) and 800 x 1280 (a tablet upright), on the
demo session: the athletes list, the session, the review of a recording and Progress, saved in
docs/screenshots/ as <page>-<width>x<height>.png (the live page's are taken by
test_judged_treadmill_run.py while its stream runs). Each page must fit its width: nothing wider
than the window."""

from __future__ import annotations

import pytest

from .conftest import SCREENSHOTS, screenshot
from .demo_session import demo_page, load_demo

pytestmark = pytest.mark.browser

SIZES = [{"width": 1280, "height": 800}, {"width": 800, "height": 1280}]


@pytest.fixture(scope="module")
def demo(server):
    return load_demo(server)


def overflowing(page) -> list[str]:
    """Elements of the page wider than the window (a page that scrolls sideways)."""
    return page.evaluate("""() => { const w = document.documentElement.clientWidth;
        return [...document.querySelectorAll('#app *')].filter((el) => el.offsetParent !== null && !el.closest('.table-scroll, .table-wrap, .js-plotly-plot'))
          .filter((el) => el.getBoundingClientRect().right > w + 1).slice(0, 5)
          .map((el) => `${el.tagName}#${el.id}.${el.className} right ${el.getBoundingClientRect().right.toFixed(0)} > ${w}`); }""")


@pytest.mark.parametrize("size", SIZES, ids=[f"{s['width']}x{s['height']}" for s in SIZES])
def test_dashboard_review_and_progress_at_laptop_and_tablet_sizes(server, browser, demo, size):
    context, page = demo_page(browser, server, demo, size)
    tag = f"{size['width']}x{size['height']}"
    try:
        page.goto(f"{server.url}/#/athletes")
        page.wait_for_selector("table[aria-label='Athletes'] tbody tr")
        assert not overflowing(page), overflowing(page)
        screenshot(page, f"dashboard-{tag}")

        page.goto(f"{server.url}/#/sessions/{demo.session_id}")
        page.wait_for_selector("tr[data-recording-id]")
        assert not overflowing(page), overflowing(page)
        sideways = page.evaluate("() => [...document.querySelectorAll('#app .table-wrap, #app .table-scroll')]"
                                 ".filter((el) => el.offsetParent !== null && el.scrollWidth > el.clientWidth + 1).length")
        assert sideways == 0, "the recordings table scrolls sideways: its buttons are cut"
        screenshot(page, f"session-{tag}")

        page.goto(f"{server.url}/#/recordings/{demo.recording_ids['running']}")
        page.wait_for_selector("#angle-plot .main-svg", timeout=30_000)
        page.wait_for_selector("#bout-table tbody tr, #bouts .muted", timeout=30_000)
        assert not overflowing(page), overflowing(page)
        screenshot(page, f"review-{tag}")
        page.locator("section:has(#cal-q-title)").scroll_into_view_if_needed()
        page.locator("section:has(#cal-q-title)").screenshot(path=str(SCREENSHOTS / f"calibration-quality-{tag}.png"))

        page.goto(f"{server.url}/#/athletes/{demo.athlete_id}/progress?motion=running")
        page.wait_for_selector("#progress-plot .main-svg", timeout=30_000)
        assert not overflowing(page), overflowing(page)
        screenshot(page, f"progress-{tag}")
        assert not page.js_errors, page.js_errors
    finally:
        context.close()
