"""The live page never hides trouble (issue 25), the server's part: a step that records the sensors
is refused, with why, while none are connected; every timed step can be cancelled; a page opened
mid-stream (a reload) gets the last seconds of angles and the strides so far; while samples arrive
the viewers get the counts twice a second, so a page sees at once when data stops."""

from __future__ import annotations

import asyncio
import json

import numpy as np

from kneetrack.service.live import protocol as P
from kneetrack.service.live.gateway import Gateway
from kneetrack.service.live.recent import HISTORY_S, RecentAngles

from .conftest import ViewerLog, get_state, post_phase, press, wait_phase
from .synth import continuous_session


def test_still_without_sensors_is_refused_with_why_motion_waits_for_them(live_server):
    async def main():
        still = await post_phase(live_server.http, 41, "still")
        idle = await get_state(live_server.http, 41)
        motion = await post_phase(live_server.http, 41, "motion")  # not timed: it waits for the motion
        cancelled = await post_phase(live_server.http, 41, "redo")
        return still, idle, motion, cancelled

    still, idle, motion, cancelled = asyncio.run(main())
    assert still.status_code == 409 and "sensors are not connected" in still.json()["detail"]
    assert idle["phase"] == "idle"  # nothing started, no countdown waiting for ever
    assert motion.status_code == 200 and motion.json()["phase"] == "motion_calibrating"
    assert not motion.json()["connected_gateway"]  # the page says it waits for the sensors
    assert cancelled.json()["phase"] == "idle"  # and Cancel is the way out


def test_a_timed_step_can_be_cancelled_when_the_sensors_stop(live_server):
    from websockets.asyncio.client import connect

    sid = 42

    async def main():
        async with connect(live_server.ws(f"/ws/sessions/{sid}/ingest")) as ws:
            await ws.send(P.hello_message(200.0))
            json.loads(await ws.recv())
            assert (await post_phase(live_server.http, sid, "still")).json()["phase"] == "still"
        # the gateway is gone mid-countdown: the step cannot finish, Cancel (redo) is the way out
        await wait_phase_gateway_gone(live_server, sid)
        cancelled = await post_phase(live_server.http, sid, "redo")
        return cancelled

    cancelled = asyncio.run(main())
    assert cancelled.status_code == 200 and cancelled.json()["phase"] == "idle"


async def wait_phase_gateway_gone(srv, sid: int) -> None:
    for _ in range(200):
        st = await get_state(srv.http, sid)
        if not st["connected_gateway"]:
            assert st["phase"] == "still"
            return
        await asyncio.sleep(0.05)
    raise AssertionError("the gateway stayed connected")


def test_a_page_opened_mid_stream_gets_the_last_seconds_and_the_strides(live_server):
    rec, seg = continuous_session(rate_hz=200.0, motion_s=16.0)
    sid = 43
    url = live_server.ws(f"/ws/sessions/{sid}/live")

    async def main():
        async with ViewerLog(url) as always:
            await Gateway(rec.slice_time(0.0, 10.5), live_server.ws(f"/ws/sessions/{sid}/ingest"), rate=0,
                          once_connected=press(live_server.http, sid, "still")).run()
            await wait_phase(live_server.http, sid, "still_done")
            await Gateway(rec.slice_time(10.5, 31.5), live_server.ws(f"/ws/sessions/{sid}/ingest"), rate=0,
                          once_connected=press(live_server.http, sid, "aa")).run()
            await wait_phase(live_server.http, sid, "review")
            await post_phase(live_server.http, sid, "accept")
            await post_phase(live_server.http, sid, "live")
            await Gateway(rec.slice_time(31.5, 100.0), live_server.ws(f"/ws/sessions/{sid}/ingest"), rate=0).run()
            t_end = float(rec.t_s[-1])
            await always.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - t_end) < 1e-6)
            await always.wait_for(lambda m: m["type"] == "stride", timeout=30)
            await asyncio.sleep(0.5)
            async with ViewerLog(url) as late:  # the coach reloads the page
                await late.wait_for(lambda m: m["type"] == "angle")
                await asyncio.sleep(0.3)
            return always, late

    always, late = asyncio.run(main())
    assert late.messages[0]["type"] == "phase" and late.messages[0]["phase"] == "live"
    assert late.messages[0]["live_t0_s"] == always.angles()[0][0]
    history = [m for m in late.of("angle") if m.get("history")]
    assert len(history) == 1
    t_all, deg_all = always.angles()
    t_h, deg_h = np.asarray(history[0]["t"]), np.asarray(history[0]["knee_flexion_deg"])
    assert t_h[-1] == t_all[-1] and deg_h[-1] == deg_all[-1]  # ends with the current angle
    assert HISTORY_S - 0.05 <= t_h[-1] - t_h[0] <= HISTORY_S  # the page's 10 s window
    assert 90 <= len(t_h) / (t_h[-1] - t_h[0]) <= 101  # decimated to the page's 100 Hz
    idx = np.searchsorted(t_all, t_h)
    np.testing.assert_array_equal(t_all[idx], t_h)  # samples the open page had, unchanged
    np.testing.assert_array_equal(deg_all[idx], deg_h)
    strides_late = [m["index"] for m in late.of("stride")]
    strides_always = [m["index"] for m in always.of("stride")]
    assert strides_late == strides_always[:len(strides_late)] and strides_late[0] == 0
    assert late.messages[0]["n_strides"] >= len(strides_late)


def test_viewers_get_counts_twice_a_second_while_samples_arrive(live_server):
    rec, _ = continuous_session(rate_hz=200.0, motion_s=2.0)
    sid = 44

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            await Gateway(rec.slice_time(0.0, 3.0), live_server.ws(f"/ws/sessions/{sid}/ingest"), rate=1.0).run()
            await asyncio.sleep(0.2)
            return v

    v = asyncio.run(main())
    counts = [m["n_samples"] for m in v.of("phase") if m["connected_gateway"]]
    assert len(counts) >= 5  # 3 s of real-time stream: a tick every 0.5 s
    assert counts == sorted(counts) and counts[-1] >= 500


def test_recent_angles_keep_the_window_and_end_at_the_newest():
    r = RecentAngles(history_s=10.0)
    assert r.message() is None
    t = np.arange(0, 30, 0.001)
    for i in range(0, len(t), 20):
        r.add(t[i:i + 20], np.sin(t[i:i + 20]))
    m = json.loads(r.message())
    assert m["history"] and m["t"][-1] == round(t[-1], 6)
    assert m["t"][0] >= t[-1] - 10.0 and len(m["t"]) in (1000, 1001)
    r.clear()
    assert r.message() is None
