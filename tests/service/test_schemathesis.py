"""Property-based run of schemathesis over the app's own OpenAPI document (issue 23): no response
is a 5xx (schemathesis' ``not_a_server_error`` check) for any operation, with a coach's token and,
in a second pass, a club admin's token (for the admin-only routes: users, audit log).

The app runs in process (its lifespan started by ``TestClient``; no network). Data is seeded first
(an athlete, a calibrated session, a processed trial, a gateway token) so that ids 1.. exist.
Each operation gets at most ``MAX_EXAMPLES`` examples, derandomized (the same cases every run).

Not driven here:
- the WebSocket routes are not in the OpenAPI document (FastAPI leaves them out), so they are not run;
- nothing else is left out. ``POST /api/auth/password`` and ``POST /api/auth/logout`` would end or
  change the credential the rest of the run uses, so they run last in each pass (each with a fresh
  token), and the deletions run after the other operations (they remove the seeded rows).
Path parameters are, for a third of the examples, the seeded rows' ids (random ids would all be 404s).
Each operation gets positive (valid) and negative (invalid) examples; the run takes about 20 s on
a 2-core machine (more when loaded, so it is marked slow). Reproducible: derandomized, no example
database; only the processing of a trial (202 while computing) may vary in timing.
Multipart uploads (recordings, reference) are driven: schemathesis generates their form fields."""

from __future__ import annotations

import time
from collections import Counter

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.core.failures import FailureGroup

from kneetrack.service.app import create_app

from .conftest import add_user, calibrated_session, signed_in, token_for, upload, wait_for

MAX_EXAMPLES = 15
ADMIN_ONLY = ("/api/users", "/api/audit")
LAST = {("POST", "/api/auth/password"): 1, ("POST", "/api/auth/logout"): 2}


def _operations(schema, only=None):
    ops = [result.ok() for result in schema.get_all_operations()]
    if only is not None:
        ops = [op for op in ops if op.path.startswith(only)]
    # deletions after the rest (they remove the seeded rows), the credential's own routes last
    return sorted(ops, key=lambda op: (LAST.get((op.method.upper(), op.path), 0), op.method.upper() == "DELETE"))


def _items(files):
    return list(files.items()) if isinstance(files, dict) else list(files)


def _httpx_part(value):
    if isinstance(value, tuple):
        return tuple(_httpx_part(v) if i == 1 else v for i, v in enumerate(value))
    if isinstance(value, (bytes, str)):
        return value
    return str(value)


def _run(client: TestClient, op, seeded: dict[str, int], failures: list[str], statuses: Counter) -> int:
    """Runs ``op``'s examples through ``client``; a 5xx is recorded in ``failures``. Returns the count.
    Operations with path parameters get, a third of the time, the seeded rows' ids (random ids are 404s)."""
    seen = [0]
    strategy = st.one_of(op.as_strategy(), op.as_strategy(GenerationMode.NEGATIVE))
    names = [p.name for p in op.path_parameters]
    if names and all(name in seeded for name in names):
        strategy = st.one_of(strategy, op.as_strategy(path_parameters={name: seeded[name] for name in names}))

    @given(case=strategy)
    @settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck), phases=(Phase.explicit, Phase.generate))
    def check(case):
        seen[0] += 1
        kwargs = case.as_transport_kwargs(base_url="http://testserver")
        kwargs.pop("auth", None)
        kwargs.pop("timeout", None)
        kwargs.pop("verify", None)
        kwargs.pop("allow_redirects", None)
        if isinstance(kwargs.get("data"), (bytes, str)):
            kwargs["content"] = kwargs.pop("data")
        if kwargs.get("files"):  # requests' multipart fields, as httpx takes them
            kwargs["files"] = [(name, _httpx_part(value)) for name, value in _items(kwargs["files"])]
        if not kwargs.get("cookies"):
            kwargs.pop("cookies", None)
        response = client.request(**kwargs)
        response.request.read()  # a multipart body is streamed; schemathesis reads it for its report
        statuses[response.status_code] += 1
        try:
            case.validate_response(response, checks=[not_a_server_error])
        except FailureGroup as exc:
            failures.append(f"{op.method.upper()} {op.path}: {response.status_code} for {kwargs}\n{exc}")
            raise

    try:
        check()
    except FailureGroup:
        pass  # recorded (the first failing case; no shrinking, to bound the run)
    return seen[0]


@pytest.mark.parametrize("settings_factory", ["sqlite"], indirect=True)
@pytest.mark.slow
def test_no_server_errors(settings_factory, sample_files):
    started = time.monotonic()
    failures: list[str] = []
    counts: dict[str, int] = {}
    with TestClient(create_app(settings_factory())) as seeder:
        app = seeder.app
        signed_in(seeder)
        sid = calibrated_session(seeder, sample_files)
        rid = upload(seeder, sid, sample_files["walking"], "trial", "walking").json()["id"]
        assert wait_for(seeder, rid)["status"] == "done"
        r = seeder.post(f"/api/sessions/{sid}/gateway-tokens", json={})
        assert r.status_code < 300, r.text
        seeded = {"athlete_id": seeder.get(f"/api/sessions/{sid}").json()["athlete_id"], "session_id": sid,
                  "recording_id": rid, "file_index": 0, "token_id": r.json()["id"],
                  "user_id": add_user(app, "coach-other")}
        statuses: Counter = Counter()

        schema = schemathesis.openapi.from_dict(app.openapi())
        for role, username, only in (("coach", "coach-a", None), ("admin", "admin-a", ADMIN_ONLY)):
            fuzz = TestClient(app, raise_server_exceptions=False)
            for op in _operations(schema, only):
                if op.method.upper() == "POST" and op.path.startswith("/api/auth/") or "Authorization" not in fuzz.headers:
                    fuzz.headers["Authorization"] = f"Bearer {token_for(app, username, role)}"  # a fresh one
                counts[f"{role} {op.method.upper()} {op.path}"] = _run(fuzz, op, seeded, failures, statuses)
    print(f"schemathesis: {len(counts)} operation runs, {sum(counts.values())} requests, "
          f"{time.monotonic() - started:.1f} s; statuses {dict(sorted(statuses.items()))}")
    for name, n in counts.items():
        print(f"  {n:3d}  {name}")
    assert not failures, "\n\n".join(failures)
