"""A live treadmill session (simulated: still, AA, then walking, jogging, running, squats and
jumps with pauses) streamed to the service and stopped: its stored recording, labelled "live",
is analysed by its bouts, not as one mixed thing, and its running counts as running on Progress."""

from __future__ import annotations

import asyncio

import httpx

from kneetrack.service.live.gateway import Gateway
from kneetrack.simulate.treadmill import simulate_treadmill_session

from .conftest import post_phase, press, wait_phase
from .test_service_integration import _wait_done, service  # noqa: F401  (the fixture)


def test_a_stopped_live_treadmill_session_is_reviewed_by_its_bouts(service):  # noqa: F811
    base, h = service.http, service.headers
    a = httpx.post(f"{base}/api/athletes", json={"name": "Treadmill", "side": "right"}, headers=h).json()
    sid = httpx.post(f"{base}/api/sessions", json={"athlete_id": a["id"], "date": "2026-12-01", "side": "right"},
                     headers=h).json()["id"]
    trial, truth = simulate_treadmill_session(seed=3, sampling_rate_hz=100.0)  # AA 12-34 s: the AA phase takes 20 s
    rec = trial.recording
    aa_end = 34.0  # still 0-10 s, standing 10-12 s, the AA part 12-34 s

    async def stream(part, **kw):
        return await Gateway(part, service.ws(f"/ws/sessions/{sid}/ingest"), rate=0, token=service.token, **kw).run()

    async def main():
        await stream(rec.slice_time(0.0, 10.5), once_connected=press(base, sid, "still", h))
        await wait_phase(base, sid, "still_done", headers=h)
        await stream(rec.slice_time(10.5, aa_end), once_connected=press(base, sid, "aa", h))
        await wait_phase(base, sid, "review", headers=h)
        await post_phase(base, sid, "accept", h)
        await post_phase(base, sid, "live", h)
        await stream(rec.slice_time(aa_end, float(rec.t_s[-1]) + 1.0))
        return (await post_phase(base, sid, "stop", h)).json()

    stopped = asyncio.run(main())
    body = _wait_done(base, stopped["recording_id"], h, timeout_s=120)
    assert body["status"] == "done" and body["motion"] == "live", body
    bouts = httpx.get(f"{base}/api/recordings/{body['id']}/bouts", headers=h).json()["bouts"]
    # the stored stream holds the whole session, the calibration phases included
    assert [(b["activity"], b["pace"]) for b in bouts] == [(b.activity, b.pace) for b in truth]
    for got, want in zip(bouts, truth):
        assert abs(got["t_start_s"] - want.t_start_s) <= 1.5 and abs(got["t_end_s"] - want.t_end_s) <= 1.5
    strides = httpx.get(f"{base}/api/recordings/{body['id']}/strides", headers=h).json()
    assert strides["kind"] == "bouts"  # never "62 repetitions" of one mixed cycle
    prog = httpx.get(f"{base}/api/athletes/{a['id']}/progress", headers=h,
                     params={"motion": "running", "metric": "cadence_steps_per_min"}).json()
    assert [p["recording_id"] for p in prog["points"]] == [body["id"]]
    assert prog["points"][0]["n"] == sum(b["n_cycles"] for b in bouts if b["activity"] == "running")
