"""Live without still/AA: the calibration is found from the first seconds of motion, then the
session goes live with the angles from the request on; they equal offline processing of the
stored stream with that calibration, and the truth."""

from __future__ import annotations

import asyncio
import json

import numpy as np

from kneetrack import simulate as sim
from kneetrack.calibration import Calibration
from kneetrack.io.native_csv import read_native_csv
from kneetrack.pipeline import process
from kneetrack.service.live.gateway import Gateway

from .conftest import ViewerLog, get_state, post_phase, press, wait_phase


async def _stream(srv, sid, rec, **kw):
    return await Gateway(rec, srv.ws(f"/ws/sessions/{sid}/ingest"), rate=0, **kw).run()


def _state_file(srv, sid) -> dict:
    return json.loads((srv.data_dir / "live" / f"session-{sid}" / "state.json").read_text())


def test_live_calibrated_from_the_motion(live_server):
    trial = sim.simulate_continuous(seed=4, motions=("walking",), sampling_rate_hz=200.0, motion_s=16.0)
    seg = {label: (t0, t1) for label, t0, t1 in trial.segments}
    t_from = seg["aa"][1] + 0.2  # the standing before the walk: the stream (and the request) start here
    rec = trial.recording.slice_time(t_from, 1e9)
    sid = 21

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            # asked for before the sensors connect: not timed, it waits for the motion
            r = await post_phase(live_server.http, sid, "motion")
            assert r.status_code == 200 and r.json()["phase"] == "motion_calibrating"
            again = await post_phase(live_server.http, sid, "motion")
            assert again.status_code == 409
            await _stream(live_server, sid, rec)
            await wait_phase(live_server.http, sid, "live")
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - rec.t_s[-1]) < 1e-6)
            state = (await post_phase(live_server.http, sid, "stop")).json()
            await v.wait_for(lambda m: m["type"] == "phase" and m["phase"] == "stopped")
            return v, state

    v, state = asyncio.run(main())
    assert state["phase"] == "stopped"
    progress = [m for m in v.of("calibration") if m.get("stage") == "motion"]
    assert progress and all(0.0 <= m["progress"] <= 1.0 and m["hint"] for m in progress)
    result = [m for m in v.of("calibration") if m.get("stage") == "result"]
    assert result[-1]["status"] == "accepted" and result[-1]["quality"]["source"] == "motion"
    phases = [m["phase"] for m in v.of("phase")]
    assert phases.index("motion_calibrating") < phases.index("live") < phases.index("stopped")

    t_live, a_live = v.angles()
    np.testing.assert_allclose(t_live, np.round(rec.t_s, 6), atol=1e-9)  # every sample since the request, once
    cal = Calibration.from_dict(_state_file(live_server, sid)["calibration"])
    assert "zero_deg" in cal.quality  # the zero is part of the calibration, decided once
    stored = read_native_csv(live_server.data_dir / "live" / f"session-{sid}" / "live-000.csv")
    offline = process(stored, calibration=cal)
    assert np.max(np.abs(offline.knee_flexion_deg - a_live)) < 0.1
    truth = trial.knee_flexion_deg[trial.recording.t_s >= t_from]
    err = a_live - truth
    assert np.sqrt(np.mean(err ** 2)) < 3.0  # absolute: the standing at the start is the zero
    assert np.sqrt(np.mean((err - err.mean()) ** 2)) < 1.5


def test_standing_only_reports_progress_then_gives_up(live_server):
    rec = sim.simulate_trial("still", 95.0, 50.0, seed=2).recording
    sid = 22

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            await _stream(live_server, sid, rec, once_connected=press(live_server.http, sid, "motion"))
            err = await v.wait_for(lambda m: m["type"] == "error" and m["code"] == "calibration_failed")
            return v, err, await get_state(live_server.http, sid)

    v, err, state = asyncio.run(main())
    assert state["phase"] == "idle" and "Still and AA" in err["message"]
    progress = [m for m in v.of("calibration") if m.get("stage") == "motion"]
    assert progress and all(m["moving_s"] < 0.5 and "Start walking" in m["hint"] for m in progress)
    assert not v.of("angle")
    live = asyncio.run(post_phase(live_server.http, sid, "live"))
    assert live.status_code == 409  # nothing was accepted


def test_an_attempt_waits_for_samples_after_the_request(live_server):
    """At 50 Hz in 20 ms packets the first packet after the request is one sample: not yet a
    recording, so no attempt runs on it (one did, crashed, and gave up the calibration)."""
    rec = sim.simulate_trial("still", 3.0, 50.0, seed=3).recording
    sid = 24

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            await Gateway(rec, live_server.ws(f"/ws/sessions/{sid}/ingest"), rate=1.0,  # real time
                          once_connected=press(live_server.http, sid, "motion")).run()
            await v.wait_for(lambda m: m["type"] == "error" or (m["type"] == "calibration" and m.get("stage") == "motion"))
            return v, await get_state(live_server.http, sid)

    v, state = asyncio.run(main())
    assert state["phase"] == "motion_calibrating" and not v.of("error")
