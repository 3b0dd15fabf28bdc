"""In a real Chromium: the dashboard draws its plots and /docs its page under the server's
Content-Security-Policy with no violation, and a page from another origin can change nothing
(uploads, new rows) and open no WebSocket."""

from __future__ import annotations

import http.server
import threading
import time
from functools import partial

import pytest

from .conftest import api_call, free_port

pytestmark = pytest.mark.browser

_WATCH_CSP = """window.__csp = [];
document.addEventListener('securitypolicyviolation',
  e => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI));"""


def _csp_console(page) -> list[str]:
    seen: list[str] = []
    page.on("console", lambda m: seen.append(m.text) if "Content Security Policy" in m.text else None)
    return seen


def _wait_done(req, url: str, rid: int) -> dict:
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        body = api_call(req, "GET", f"{url}/api/recordings/{rid}").json()
        if body["status"] in ("done", "failed"):
            return body
        time.sleep(0.2)
    raise AssertionError(f"recording {rid} not processed")


def test_dashboard_plots_and_docs_render_under_the_csp(server, page, sample_dir):
    req = page.request
    a = api_call(req, "POST", f"{server.url}/api/athletes", data={"name": "CSP Check", "side": "right"}).json()
    s = api_call(req, "POST", f"{server.url}/api/sessions",
                 data={"athlete_id": a["id"], "date": "2026-03-02", "side": "right"}).json()
    with open(sample_dir / "walking.csv", "rb") as fh:
        r = api_call(req, "POST", f"{server.url}/api/sessions/{s['id']}/recordings", multipart={
            "file": {"name": "walking.csv", "mimeType": "text/csv", "buffer": fh.read()},
            "role": "trial", "motion": "walking"})
    assert r.status == 202, r.text()
    rid = r.json()["id"]
    assert _wait_done(req, server.url, rid)["status"] == "done"

    page.add_init_script(_WATCH_CSP)
    console = _csp_console(page)
    resp = page.goto(f"{server.url}/#/recordings/{rid}")
    assert "script-src 'self'" in resp.headers["content-security-policy"]
    page.wait_for_selector(".js-plotly-plot .main-svg", timeout=30_000)
    page.wait_for_selector(".js-plotly-plot .scatterlayer path", timeout=30_000)  # the angle trace is drawn
    page.wait_for_timeout(500)
    assert page.evaluate("window.__csp") == [] and console == [], (page.evaluate("window.__csp"), console)
    assert not page.js_errors, page.js_errors

    page.goto(f"{server.url}/docs")
    page.wait_for_selector(".swagger-ui .info .title", timeout=30_000)
    page.wait_for_selector(".opblock-tag", timeout=30_000)  # the operations from /openapi.json
    assert page.evaluate("window.__csp") == [] and console == [], (page.evaluate("window.__csp"), console)


_ATTACK = """<!doctype html><html><body><script>
window.results = {};
const target = "%(target)s";
(async () => {
  const form = new FormData();
  form.append("role", "trial");
  form.append("file", new Blob(["t,ax\\n0,1\\n"], {type: "text/csv"}), "evil.csv");
  try { const r = await fetch(target + "/api/sessions/%(sid)d/recordings", {method: "POST", body: form, mode: "no-cors"});
        window.results.upload = "sent:" + r.type; } catch (e) { window.results.upload = "error"; }
  try { await fetch(target + "/api/athletes", {method: "POST", mode: "no-cors",
          headers: {"Content-Type": "text/plain"}, body: JSON.stringify({name: "Mallory", side: "left"})});
        window.results.athlete = "sent"; } catch (e) { window.results.athlete = "error"; }
  try { const r = await fetch(target + "/api/athletes"); window.results.read = "read:" + (await r.text()).length; }
  catch (e) { window.results.read = "blocked"; }
  for (const kind of ["live", "ingest"]) {
    await new Promise(done => {
      const ws = new WebSocket(target.replace("http", "ws") + "/ws/sessions/%(sid)d/" + kind);
      ws.onopen = () => { window.results[kind] = "open"; ws.close(); done(); };
      ws.onerror = () => { window.results[kind] = window.results[kind] || "refused"; };
      ws.onclose = () => { window.results[kind] = window.results[kind] || "refused"; done(); };
    });
  }
  window.results.finished = true;
})();
</script></body></html>"""


def test_a_page_from_another_origin_can_change_nothing(server, page, tmp_path):
    req = page.request
    a = api_call(req, "POST", f"{server.url}/api/athletes", data={"name": "Victim", "side": "right"}).json()
    sid = api_call(req, "POST", f"{server.url}/api/sessions",
                   data={"athlete_id": a["id"], "date": "2026-03-03", "side": "right"}).json()["id"]
    n_athletes = len(api_call(req, "GET", f"{server.url}/api/athletes").json())
    (tmp_path / "index.html").write_text(_ATTACK % {"target": server.url, "sid": sid})
    port = free_port()
    handler = partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path))
    evil = http.server.ThreadingHTTPServer(("127.0.0.1", port), handler)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    try:
        page.goto(f"http://localhost:{port}/index.html")  # another origin (host and port differ)
        page.wait_for_function("window.results && window.results.finished", timeout=30_000)
        results = page.evaluate("window.results")
    finally:
        evil.shutdown()
    assert results["live"] == "refused" and results["ingest"] == "refused", results
    assert results["read"] == "blocked", results  # no CORS: the browser keeps the answer from the page
    assert api_call(req, "GET", f"{server.url}/api/sessions/{sid}").json()["recordings"] == []
    assert len(api_call(req, "GET", f"{server.url}/api/athletes").json()) == n_athletes
    live = api_call(req, "GET", f"{server.url}/api/sessions/{sid}/live").json()
    assert live["connected_gateway"] is False
