"""The dashboard's accounts pages in headless Chromium: log-in, first-run set-up, the user in
the top bar, what each role is offered, the admin's users and audit pages, deletions with a
confirmation, the athlete export and the live page's gateway tokens.

The accounts routes (docs/api.md, "Accounts") are answered here by ``page.route`` with
contract-shaped JSON; every other route is the real test server's."""

from __future__ import annotations

import json
import re
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import pytest

from .conftest import REPO, api_call

pytestmark = pytest.mark.browser

CLUB = {"id": 1, "name": "Riverside Athletics"}
COACH = {"id": 2, "username": "casey", "role": "coach", "club": CLUB, "athlete_id": None}
ADMIN = {"id": 1, "username": "ada", "role": "admin", "club": CLUB, "athlete_id": None}
# the routes the accounts/data-rights work adds; the rest goes to the real server
NEW_ROUTES = re.compile(r"/api/(auth/.*|users(/\d+)?|audit|gateway-tokens/\d+|sessions/\d+/gateway-tokens"
                        r"|athletes/\d+/export|athletes/\d+|sessions/\d+|recordings/\d+)$")
NEW_METHODS_ONLY = re.compile(r"/api/(athletes|sessions|recordings)/\d+$")  # there only DELETE is new


class MockApi:
    """Contract-shaped answers for the new routes; ``calls`` records (method, path, query, body)."""

    def __init__(self, page, user=None, setup_required=False):
        self.user, self.setup_required = user, setup_required
        self.calls: list[tuple[str, str, dict, object]] = []
        self.handlers: dict[tuple[str, str], object] = {}
        self.on("GET", "/api/auth/status", lambda q, b: (200, {"setup_required": self.setup_required}))
        self.on("GET", "/api/auth/me", lambda q, b: (200, self.user) if self.user else (401, {"detail": "Not logged in."}))
        self.on("POST", "/api/auth/logout", lambda q, b: (204, None))
        page.route(lambda url: bool(NEW_ROUTES.search(urlsplit(url).path)), self._handle)

    def on(self, method: str, path: str, fn) -> None:
        """``fn(query, body) -> (status, json_or_None)``; ``path`` is a regex of the whole path."""
        self.handlers[(method, path)] = fn

    def paths(self, method: str | None = None) -> list[str]:
        return [p for m, p, _, _ in self.calls if method is None or m == method]

    def _handle(self, route) -> None:
        req = route.request
        parts = urlsplit(req.url)
        for (method, pattern), fn in self.handlers.items():
            if method == req.method and re.fullmatch(pattern, parts.path):
                body = json.loads(req.post_data) if req.post_data else None
                query = {k: v[0] for k, v in parse_qs(parts.query).items()}
                self.calls.append((req.method, parts.path, query, body))
                status, answer = fn(query, body)
                if answer is None:
                    route.fulfill(status=status, body="")
                elif isinstance(answer, bytes):
                    route.fulfill(status=status, body=answer, headers={
                        "content-type": "application/zip", "content-disposition": 'attachment; filename="export.zip"'})
                else:
                    route.fulfill(status=status, json=answer)
                return
        if NEW_METHODS_ONLY.search(parts.path) and req.method == "DELETE":
            raise AssertionError(f"unexpected {req.method} {parts.path}")
        route.fallback()


def make_athlete(server, page, name: str) -> dict:
    resp = api_call(page.request, "POST", f"{server.url}/api/athletes", data={"name": name, "side": "left"})
    assert resp.ok, resp.status
    return resp.json()


def make_session(server, page, athlete_id: int, day: str) -> int:
    resp = api_call(page.request, "POST", f"{server.url}/api/sessions", data={"athlete_id": athlete_id, "date": day, "side": "left"})
    assert resp.ok, resp.status
    return resp.json()["id"]


def upload(server, page, sid: int, path: Path, role: str) -> int:
    resp = page.request.post(f"{server.url}/api/sessions/{sid}/recordings",
                             multipart={"file": {"name": path.name, "mimeType": "text/csv", "buffer": path.read_bytes()}, "role": role})
    assert resp.ok, resp.text()
    return resp.json()["id"]


def strict_csp(page) -> None:
    """Serve the dashboard's page with the strict CSP the server will send (no inline script, no CDN;
    Plotly adds a <style> element when it loads: styles need 'unsafe-inline'). Not for the live page:
    Chromium then blocks its 127.0.0.1 WebSocket (a fulfilled page counts as public)."""
    def add_csp(route):
        resp = route.fetch()
        headers = {**resp.headers, "content-security-policy": "default-src 'self'; script-src 'self'; object-src 'none'; "
                   "style-src 'self' 'unsafe-inline'; img-src 'self' data:; frame-ancestors 'none'"}
        route.fulfill(response=resp, headers=headers)
    page.route(lambda url: urlsplit(url).path in ("/", "/index.html"), add_csp)


def test_login_goes_where_the_user_was_going(server, page):
    strict_csp(page)
    mock = MockApi(page)
    tries = {"n": 0}

    def login(q, body):
        tries["n"] += 1
        if tries["n"] == 1:
            return 401, {"detail": "Wrong user name or password."}
        if tries["n"] == 2:
            return 429, {"detail": "Too many attempts: try again in a minute."}
        mock.user = COACH
        return 200, {"access_token": "tok-123", "token_type": "bearer"}
    mock.on("POST", "/api/auth/login", login)
    page.goto(f"{server.url}/#/athletes?q=nobody")
    page.wait_for_selector("#login-form")
    assert "next=" in page.url  # the 401 of /api/auth/me sent the browser here, remembering the target
    page.fill("#login-username", "casey")
    page.fill("#login-password", "wrong")
    page.click("#login-submit")
    page.wait_for_selector("#login-error:has-text('Wrong user name or password.')")
    page.fill("#login-password", "again")
    page.press("#login-password", "Enter")
    page.wait_for_selector("#login-error:has-text('Too many attempts')")
    page.fill("#login-password", "right-password")
    page.click("#login-submit")
    page.wait_for_url("**#/athletes?q=nobody")
    assert ("POST", "/api/auth/login", {}, {"username": "casey", "password": "right-password"}) in mock.calls
    page.wait_for_selector("#user-name:has-text('casey')")
    assert page.locator("#user-role").inner_text() == "Coach"
    assert page.locator("#user-club").inner_text() == "Riverside Athletics"
    # the cookie carries the session: nothing is kept in the page's storage
    assert page.evaluate("() => localStorage.length + sessionStorage.length") == 0
    assert not page.js_errors, page.js_errors  # includes CSP violations ("Refused to ...")


def test_logout_and_change_password(server, page):
    mock = MockApi(page, user=COACH)
    mock.on("POST", "/api/auth/password", lambda q, b: (400, {"detail": "The current password is wrong."})
            if b["current_password"] != "old-secret" else (204, None))
    page.goto(f"{server.url}/#/athletes")
    page.wait_for_selector("#user-name:has-text('casey')")
    page.click("#change-password")
    page.fill("#pw-current", "old-secret")
    page.fill("#pw-new", "short")
    page.fill("#pw-new2", "short")
    page.click("#password-dialog button[type=submit]")
    page.wait_for_selector("#password-dialog .form-error:has-text('at least 8')")
    page.fill("#pw-new", "new-secret-1")
    page.fill("#pw-new2", "new-secret-2")
    page.click("#password-dialog button[type=submit]")
    page.wait_for_selector("#password-dialog .form-error:has-text('differ')")
    page.fill("#pw-current", "bad")
    page.fill("#pw-new2", "new-secret-1")
    page.click("#password-dialog button[type=submit]")
    page.wait_for_selector("#password-dialog .form-error:has-text('current password is wrong')")
    page.fill("#pw-current", "old-secret")
    page.click("#password-dialog button[type=submit]")
    page.wait_for_selector("#password-dialog", state="detached")
    assert mock.calls[-1][3] == {"current_password": "old-secret", "new_password": "new-secret-1"}
    page.click("#logout")
    page.wait_for_url("**#/login")
    assert "/api/auth/logout" in mock.paths("POST")
    assert page.locator("#user-menu").inner_text() == ""
    assert not page.js_errors, page.js_errors


def test_first_run_set_up(server, page):
    mock = MockApi(page, setup_required=True)

    def setup(q, body):
        mock.user = {**ADMIN, "username": body["username"], "club": {"id": 1, "name": body["club"]}}
        mock.setup_required = False
        return 200, {"access_token": "tok-1", "token_type": "bearer"}
    mock.on("POST", "/api/auth/setup", setup)
    page.goto(f"{server.url}/#/athletes")
    page.wait_for_selector("#setup-needed:has-text('kneetrack serve')")
    page.goto(f"{server.url}/#/setup?token=one-time-xyz")
    page.reload()
    page.wait_for_selector("#setup-form")
    page.fill("#setup-club", "Harbour Harriers")
    page.fill("#setup-username", "hana")
    page.fill("#setup-password", "first-admin-pw")
    page.fill("#setup-password2", "first-admin-pX")
    page.click("#setup-submit")
    page.wait_for_selector("#setup-error:has-text('differ')")
    page.fill("#setup-password2", "first-admin-pw")
    page.click("#setup-submit")
    page.wait_for_url("**#/athletes")
    page.wait_for_selector("#user-club:has-text('Harbour Harriers')")
    assert ("POST", "/api/auth/setup", {}, {"token": "one-time-xyz", "username": "hana", "password": "first-admin-pw",
                                             "club": "Harbour Harriers"}) in mock.calls
    assert page.locator("[data-nav=users]").count() == 1 and page.locator("[data-nav=audit]").count() == 1
    assert not page.js_errors, page.js_errors


def test_an_athlete_is_offered_only_reading_their_own_data(server, page, sample_dir):
    athlete = make_athlete(server, page, "Reading Rita")
    sid = make_session(server, page, athlete["id"], "2026-11-02")
    rid = upload(server, page, sid, sample_dir / "walking.csv", "trial")
    MockApi(page, user={"id": 9, "username": "rita", "role": "athlete", "club": CLUB, "athlete_id": athlete["id"]})
    page.goto(f"{server.url}/#/athletes")
    page.wait_for_url(f"**#/athletes/{athlete['id']}")  # not the list: their own page
    page.wait_for_selector("h1:has-text('Reading Rita')")
    for absent in ("#new-session-title", "#delete-athlete", "[data-nav=users]", "[data-nav=audit]", "a:has-text('Live')"):
        assert page.locator(absent).count() == 0, absent
    assert page.locator("#export-athlete").count() == 1  # their right to their data
    page.goto(f"{server.url}/#/sessions/{sid}")
    page.wait_for_selector("#recordings-title")
    for absent in ("#goto-upload", "#upload", "#delete-session", "a:has-text('Start live session')"):
        assert page.locator(absent).count() == 0, absent
    page.goto(f"{server.url}/#/sessions/{sid}/live")
    page.wait_for_selector("#live-status")
    page.wait_for_timeout(500)
    assert page.locator("#live-panel button").count() == 0 and page.locator("#gateway-tokens").count() == 0
    page.goto(f"{server.url}/#/recordings/{rid}")
    page.wait_for_selector("#angle-plot", timeout=120_000)  # processed: the review page
    for absent in ("#reprocess", "#delete-recording", "#reference-file"):
        assert page.locator(absent).count() == 0, absent
    page.goto(f"{server.url}/#/users")
    page.wait_for_selector("#not-allowed")
    assert not page.js_errors, page.js_errors


def test_a_401_from_any_call_goes_to_log_in_and_back(server, page):
    athlete = make_athlete(server, page, "Expired Ezra")
    mock = MockApi(page, user=COACH)
    mock.on("DELETE", f"/api/athletes/{athlete['id']}", lambda q, b: (401, {"detail": "Your session has ended."}))
    page.goto(f"{server.url}/#/athletes/{athlete['id']}")
    page.click("#delete-athlete")
    page.fill("#confirm-text", "Expired Ezra")
    page.click("#confirm-yes")
    page.wait_for_url(f"**#/login?next=%23%2Fathletes%2F{athlete['id']}")
    mock.on("POST", "/api/auth/login", lambda q, b: (200, {"access_token": "t", "token_type": "bearer"}))
    page.keyboard.press("Escape")  # the dialog: the page behind it is the log-in form now
    page.fill("#login-username", "casey")
    page.fill("#login-password", "pw")
    page.click("#login-submit")
    page.wait_for_url(f"**#/athletes/{athlete['id']}")
    page.wait_for_selector("h1:has-text('Expired Ezra')")
    assert not page.js_errors, page.js_errors


def test_a_coach_has_no_admin_pages(server, page):
    MockApi(page, user=COACH)
    page.goto(f"{server.url}/#/athletes")
    page.wait_for_selector("#athlete-name")  # may add athletes
    assert page.locator("[data-nav=users]").count() == 0
    page.goto(f"{server.url}/#/audit")
    page.wait_for_selector("#not-allowed")
    assert not page.js_errors, page.js_errors


def test_admin_manages_the_clubs_users(server, page):
    athlete = make_athlete(server, page, "Uma User")
    strict_csp(page)
    mock = MockApi(page, user=ADMIN)
    users = [{"id": 1, "username": "ada", "role": "admin", "athlete_id": None, "created_at": "2026-10-01T10:00:00Z"},
             {"id": 2, "username": "casey", "role": "coach", "athlete_id": None, "created_at": "2026-10-02T10:00:00Z"}]

    def create(q, body):
        users.append({"id": 3, "athlete_id": None, **{k: v for k, v in body.items() if k != "password"},
                      "created_at": "2026-10-03T10:00:00Z"})
        return 201, users[-1]

    def patch(uid):
        def fn(q, body):
            u = next(x for x in users if x["id"] == uid)
            u.update({k: v for k, v in body.items() if k != "password"})
            return 200, u
        return fn
    mock.on("GET", "/api/users", lambda q, b: (200, users))
    mock.on("POST", "/api/users", create)
    mock.on("PATCH", "/api/users/2", patch(2))
    mock.on("PATCH", "/api/users/3", patch(3))
    mock.on("DELETE", "/api/users/2", lambda q, b: (users.pop(1), (204, None))[1])
    page.goto(f"{server.url}/#/users")
    page.wait_for_selector("tr[data-user-id='2']")
    assert page.locator("#remove-user-1").count() == 0  # not yourself
    # add an athlete user for Uma
    page.fill("#new-user-name", "uma")
    page.fill("#new-user-password", "uma-password")
    page.select_option("#new-user-role", "athlete")
    page.select_option("#new-user-athlete", str(athlete["id"]))
    page.click("#new-user-form button[type=submit]")
    page.wait_for_selector("tr[data-user-id='3']")
    assert ("POST", "/api/users", {}, {"username": "uma", "password": "uma-password", "role": "athlete",
                                        "athlete_id": athlete["id"]}) in mock.calls
    # change casey's role
    page.select_option("#role-2", "admin")
    page.click("#save-user-2")
    page.wait_for_function("() => document.querySelector('#role-2').value === 'admin'")
    assert ("PATCH", "/api/users/2", {}, {"role": "admin", "athlete_id": None}) in mock.calls
    # reset uma's password
    page.click("#reset-user-3")
    page.fill("#reset-password", "fresh-password")
    page.click("#reset-dialog button[type=submit]")
    page.wait_for_selector("#reset-dialog", state="detached")
    assert ("PATCH", "/api/users/3", {}, {"password": "fresh-password"}) in mock.calls
    # remove casey, after a confirmation naming them
    page.click("#remove-user-2")
    assert "casey" in page.locator("#confirm-title").inner_text()
    page.click("#confirm-no")
    assert "DELETE" not in [m for m, *_ in mock.calls]
    page.click("#remove-user-2")
    page.click("#confirm-yes")
    page.wait_for_selector("tr[data-user-id='2']", state="detached")
    assert mock.paths("DELETE") == ["/api/users/2"]
    assert not page.js_errors, page.js_errors


def test_audit_log_filters_and_pages(server, page):
    athlete = make_athlete(server, page, "Audrey Audit")
    mock = MockApi(page, user=ADMIN)

    def audit(q, b):
        top = int(q.get("before_id", 1000))
        n = 3 if "before_id" in q else int(q["limit"])
        return 200, [{"id": top - 1 - i, "at": "2026-12-01T09:00:00Z", "username": "casey", "action": "view",
                      "athlete_id": athlete["id"], "target": f"recording {i}", "address": "127.0.0.1", "detail": {"n": i}}
                     for i in range(n)]
    mock.on("GET", "/api/audit", audit)
    page.goto(f"{server.url}/#/audit")
    page.wait_for_selector("#audit-table tbody tr")
    assert page.locator("#audit-table tbody tr").count() == 50
    assert "Audrey Audit" in page.locator("#audit-table tbody tr").first.inner_text()
    assert page.locator("#audit-newer").is_disabled()
    page.click("#audit-older")
    page.wait_for_function("() => document.querySelectorAll('#audit-table tbody tr').length === 3")
    assert mock.calls[-1][2] == {"limit": "50", "before_id": "950"}
    assert page.locator("#audit-older").is_disabled()
    page.click("#audit-newer")
    page.wait_for_function("() => document.querySelectorAll('#audit-table tbody tr').length === 50")
    page.select_option("#audit-athlete", str(athlete["id"]))
    page.wait_for_function("n => document.querySelectorAll('#audit-table tbody tr').length === 50", arg=50)
    assert mock.calls[-1][2] == {"athlete_id": str(athlete["id"]), "limit": "50"}
    assert not page.js_errors, page.js_errors


def test_deletions_name_what_is_deleted_and_export_downloads(server, page, sample_dir):
    athlete = make_athlete(server, page, "Dana Delete")
    sid = make_session(server, page, athlete["id"], "2026-11-20")
    rid = upload(server, page, sid, sample_dir / "still.csv", "still")
    strict_csp(page)
    mock = MockApi(page, user=COACH)
    for kind, id_ in (("athletes", athlete["id"]), ("sessions", sid), ("recordings", rid)):
        mock.on("DELETE", f"/api/{kind}/{id_}", lambda q, b: (204, None))
    mock.on("GET", f"/api/athletes/{athlete['id']}/export", lambda q, b: (200, b"PK\x05\x06" + bytes(18)))
    # a recording, from its row in the session
    page.goto(f"{server.url}/#/sessions/{sid}")
    page.click(f"#delete-recording-{rid}")
    assert f"recording #{rid}" in page.locator("#confirm-title").inner_text()
    page.click("#confirm-yes")
    page.wait_for_selector("#confirm-dialog", state="detached")
    # the session
    page.click("#delete-session")
    assert "Dana Delete" in page.locator("#confirm-title").inner_text() and "1 recording" in page.locator("#confirm-message").inner_text()
    page.click("#confirm-yes")
    page.wait_for_url(f"**#/athletes/{athlete['id']}")
    # the export link downloads the athlete's zip
    page.wait_for_selector("#export-athlete")
    assert page.get_attribute("#export-athlete", "href") == f"/api/athletes/{athlete['id']}/export"
    with page.expect_download() as dl:
        page.click("#export-athlete")
    assert dl.value.url.endswith(f"/api/athletes/{athlete['id']}/export")
    # the athlete: the name must be typed first
    page.click("#delete-athlete")
    assert "Dana Delete" in page.locator("#confirm-title").inner_text()
    assert page.locator("#confirm-yes").is_disabled()
    page.fill("#confirm-text", "Dana")
    assert page.locator("#confirm-yes").is_disabled()
    page.fill("#confirm-text", "Dana Delete")
    page.click("#confirm-yes")
    page.wait_for_url("**#/athletes")
    assert mock.paths("DELETE") == [f"/api/recordings/{rid}", f"/api/sessions/{sid}", f"/api/athletes/{athlete['id']}"]
    assert not page.js_errors, page.js_errors


HOSTILE_QR = ('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 25 25" onload="window.pwned=1">'
              '<script>window.pwned=2</script><path d="M0 0h7v7h-7z" fill="#000"/></svg>')


def test_gateway_tokens_shown_once_listed_and_revoked(server, page):
    pytest.importorskip("kneetrack.service.live.routes", reason="the live service is not in this checkout")
    athlete = make_athlete(server, page, "Gwen Gateway")
    sid = make_session(server, page, athlete["id"], "2026-11-21")
    mock = MockApi(page, user=COACH)
    tokens: list[dict] = []

    def create(q, body):
        tokens.append({"id": 7, "label": body.get("label"), "created_at": "2026-11-21T08:00:00Z", "revoked": False})
        return 201, {**tokens[-1], "token": "gw-SECRET-7", "ingest_url": f"ws://127.0.0.1/ws/sessions/{sid}/ingest",
                     "qr_svg": HOSTILE_QR}
    mock.on("GET", f"/api/sessions/{sid}/gateway-tokens", lambda q, b: (200, [{k: t[k] for k in ("id", "label", "created_at", "revoked")}
                                                                              for t in tokens]))
    mock.on("POST", f"/api/sessions/{sid}/gateway-tokens", create)
    mock.on("DELETE", "/api/gateway-tokens/7", lambda q, b: (tokens[0].update(revoked=True), (204, None))[1])
    page.goto(f"{server.url}/#/sessions/{sid}/live")
    page.click("#gateway-tokens summary")
    page.wait_for_selector("#gateway-token-list:has-text('No gateway tokens yet')")
    page.fill("#gateway-token-label", "treadmill phone")
    page.click("#gateway-token-form button[type=submit]")
    page.wait_for_selector("#new-token-text:has-text('gw-SECRET-7')")
    assert ("POST", f"/api/sessions/{sid}/gateway-tokens", {}, {"label": "treadmill phone"}) in mock.calls
    qr = page.locator("#new-token-qr svg")
    assert qr.count() == 1 and page.locator("#new-token-qr svg path").count() == 1
    assert "onload" not in qr.evaluate("e => e.outerHTML") and page.locator("#new-token-qr script").count() == 0
    assert page.evaluate("() => window.pwned") is None
    page.wait_for_selector("tr[data-token-id='7']:has-text('active')")
    page.click("#revoke-token-7")
    assert "treadmill phone" in page.locator("#confirm-title").inner_text()
    page.click("#confirm-yes")
    page.wait_for_selector("tr[data-token-id='7']:has-text('revoked')")
    assert mock.paths("DELETE") == ["/api/gateway-tokens/7"]
    # Under the server's CSP, Chromium reports the hostile onload it refused to run while DOMParser parsed
    # the (inert) SVG document; that report is the CSP working. Nothing else may go wrong, and nothing ran.
    refused = [e for e in page.js_errors if "inline event handler violates" in e]
    assert [e for e in page.js_errors if e not in refused] == [], page.js_errors
    assert page.evaluate("() => window.pwned") is None


def test_no_inline_scripts_handlers_or_cdn():
    """The strict CSP (script-src 'self') runs the dashboard only without these."""
    front = REPO / "frontend"
    html = (front / "index.html").read_text()
    assert not re.search(r"<script(?![^>]*\bsrc=)[^>]*>", html), "inline <script>"
    assert not re.search(r"\son[a-z]+\s*=", html), "inline event handler"
    assert not re.search(r"(src|href)=\"(https?:)?//", html), "a CDN or another origin"
    for path in Path(front / "js").rglob("*.js"):
        text = path.read_text()
        assert not re.search(r"\.(inner|outer)HTML\s*=|insertAdjacentHTML|\beval\(|new Function", text), path
        assert not re.search(r"setAttribute\(\s*[\"']on", text), path


def test_live_socket_refused_for_credentials_goes_to_log_in(server, page):
    athlete = make_athlete(server, page, "Wes Socket")
    sid = make_session(server, page, athlete["id"], "2026-11-22")
    MockApi(page, user=COACH)
    page.route_web_socket(re.compile(r".*/ws/sessions/\d+/live$"), lambda ws: ws.close(code=4401, reason="not logged in"))
    page.goto(f"{server.url}/#/sessions/{sid}/live")
    page.wait_for_url(f"**#/login?next=%23%2Fsessions%2F{sid}%2Flive")
    page.wait_for_selector("#login-form")
    assert not page.js_errors, page.js_errors
