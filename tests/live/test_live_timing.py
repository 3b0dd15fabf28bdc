"""A gateway that bridges Xsens-like sensors sends interval means (``sample_timing: interval_mean``
in its hello): the live angle keeps time with the motion, the stored recording holds the values
moved to their time stamps, and its review gives the live angle (docs/protocol.md)."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from kneetrack.calibration import Calibration
from kneetrack.io.native_csv import read_native_csv
from kneetrack.io.timing import AT_TIME_STAMPS, INTERVAL_MEAN, interval_means_to_time_stamps
from kneetrack.pipeline import process
from kneetrack.service.live import protocol as P
from kneetrack.service.live.gateway import Gateway
from kneetrack.simulate import as_interval_means

from .conftest import ViewerLog, get_state, post_phase, press, wait_phase
from .synth import continuous_session

RATE_HZ = 100.0


def _lag_ms(t_s: np.ndarray, angle_deg: np.ndarray, truth_deg: np.ndarray) -> float:
    """How late the angle runs (ms): least squares of its error on the truth's rate."""
    rate = np.gradient(truth_deg, t_s)
    err = angle_deg - truth_deg
    a = np.column_stack([-rate, np.ones_like(rate)])
    return 1000.0 * float(np.linalg.lstsq(a, err, rcond=None)[0][0])


def _live_session(srv, sid: int, rec, timing: str):
    async def stream(part, **kw):
        return await Gateway(part, srv.ws(f"/ws/sessions/{sid}/ingest"), rate=0, sample_timing=timing, **kw).run()

    async def main():
        async with ViewerLog(srv.ws(f"/ws/sessions/{sid}/live")) as v:
            await stream(rec.slice_time(0.0, 10.5), once_connected=press(srv.http, sid, "still"))
            await wait_phase(srv.http, sid, "still_done")
            await stream(rec.slice_time(10.5, 31.5), binary=True, once_connected=press(srv.http, sid, "aa"))
            await wait_phase(srv.http, sid, "review")
            assert (await post_phase(srv.http, sid, "accept")).status_code == 200
            assert (await post_phase(srv.http, sid, "live")).json()["phase"] == "live"
            await stream(rec.slice_time(31.5, 100.0))
            last = rec.t_s[-1 - 2] if timing == INTERVAL_MEAN else rec.t_s[-1]  # the mover holds two
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - last) < 1e-6)
            state = await get_state(srv.http, sid)
            assert (await post_phase(srv.http, sid, "stop")).json()["phase"] == "stopped"
            return v.angles(), state

    return asyncio.run(main())


@pytest.mark.parametrize("timing, lag_range_ms", [(INTERVAL_MEAN, (-1.0, 1.0)), (AT_TIME_STAMPS, (4.0, 6.0))])
def test_interval_means_from_a_gateway_are_moved_and_the_review_gives_the_live_angle(live_server, timing,
                                                                                      lag_range_ms):
    fine, seg = continuous_session(rate_hz=1000.0, motion_s=12.0)
    rec = as_interval_means(fine, int(1000.0 / RATE_HZ))  # as an Xsens exports them, 100 Hz
    sid = 31 if timing == INTERVAL_MEAN else 32
    (live_t, live_deg), state = _live_session(live_server, sid, rec, timing)
    session_dir = live_server.data_dir / "live" / f"session-{sid}"
    assert state["sample_timing"] == timing

    # the stored recording: every sample at its time stamp, moved as a whole stream (the raw one is archived)
    stored = read_native_csv(session_dir / "live-000.csv")
    np.testing.assert_allclose(stored.t_s, rec.t_s, atol=1e-6)
    expected = rec.shank_gyr_rad_s
    if timing == INTERVAL_MEAN:
        expected = interval_means_to_time_stamps(rec.t_s, rec.shank_gyr_rad_s, 1.0 / RATE_HZ)
        assert not np.allclose(stored.shank_gyr_rad_s, rec.shank_gyr_rad_s, atol=1e-3)
    np.testing.assert_allclose(stored.shank_gyr_rad_s, expected, atol=1e-5)  # AA went as float32
    assert (session_dir / "stream-000.bin").exists()

    # live: every sample from the live start once, but the last two (they wait for the next samples)
    live = stored.t_s >= 31.5
    n_held = 2 if timing == INTERVAL_MEAN else 0
    np.testing.assert_array_equal(live_t, np.round(stored.t_s[live][:len(stored.t_s[live]) - n_held], 6))
    # the review of the stored recording, with the live calibration, gives the live angle
    cal = Calibration.from_dict(state["calibration"] | _saved_cal(session_dir))
    offline = process(stored, calibration=cal, method="fusion", params={"refine_axes": False})
    np.testing.assert_allclose(offline.knee_flexion_deg[live][:len(live_deg)], live_deg, atol=1e-3)

    # and it keeps time with the motion only when the means are moved (half a sample = 5 ms)
    truth = np.interp(rec.t_s, fine.t_s, seg["truth_deg"])[live][:len(live_deg)]
    moving = live_t >= 33.0  # after the filters settle into the motion
    lag = _lag_ms(live_t[moving], live_deg[moving], truth[moving])
    assert lag_range_ms[0] < lag < lag_range_ms[1], lag


def _saved_cal(session_dir) -> dict:
    import json

    return json.loads((session_dir / "state.json").read_text())["calibration"]


def test_a_gateway_cannot_change_the_sample_timing_mid_stream(live_server):
    fine, _ = continuous_session(rate_hz=1000.0, motion_s=1.0)
    rec = as_interval_means(fine, 10).slice_time(0.0, 2.0)
    url = live_server.ws("/ws/sessions/33/ingest")
    asyncio.run(Gateway(rec, url, rate=0, sample_timing=INTERVAL_MEAN).run())

    async def hello_again():
        from websockets.asyncio.client import connect

        async with connect(url) as ws:
            await ws.send(P.hello_message(RATE_HZ))
            return __import__("json").loads(await ws.recv())

    reply = asyncio.run(hello_again())
    assert reply["type"] == "error" and reply["code"] == "hello_mismatch" and "sample_timing" in reply["message"]


def test_interval_means_calibrated_from_the_motion_go_live_from_the_request(live_server):
    """The catch-up path: the first live angles come from the stored stream, moved as a whole."""
    from kneetrack.simulate import simulate_continuous

    trial = simulate_continuous(seed=4, motions=("walking",), sampling_rate_hz=1000.0, motion_s=16.0)
    seg = {label: (t0, t1) for label, t0, t1 in trial.segments}
    t_from = seg["aa"][1] + 0.2
    fine = trial.recording.slice_time(t_from, 1e9)
    rec = as_interval_means(fine, 10)
    sid = 34

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            await Gateway(rec, live_server.ws(f"/ws/sessions/{sid}/ingest"), rate=0, sample_timing=INTERVAL_MEAN,
                          once_connected=press(live_server.http, sid, "motion")).run()
            await wait_phase(live_server.http, sid, "live")
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - rec.t_s[-3]) < 1e-6)
            assert (await post_phase(live_server.http, sid, "stop")).json()["phase"] == "stopped"
            return v.angles()

    live_t, live_deg = asyncio.run(main())
    np.testing.assert_allclose(live_t, np.round(rec.t_s[:-2], 6), atol=1e-9)  # from the request, once
    session_dir = live_server.data_dir / "live" / f"session-{sid}"
    cal = Calibration.from_dict(_saved_cal(session_dir))
    stored = read_native_csv(session_dir / "live-000.csv")
    offline = process(stored, calibration=cal)
    np.testing.assert_allclose(offline.knee_flexion_deg[:-2], live_deg, atol=1e-3)
    truth = np.interp(rec.t_s, trial.recording.t_s, trial.knee_flexion_deg)[:-2]
    moving = live_t >= live_t[0] + 5.0
    assert abs(_lag_ms(live_t[moving], live_deg[moving], truth[moving])) < 1.0


def test_interval_means_at_another_rate_than_declared_are_told(live_server):
    """The move assumes the declared rate: a stream that comes at another one is told when it goes live."""
    from websockets.asyncio.client import connect

    from kneetrack.simulate import simulate_continuous

    trial = simulate_continuous(seed=4, motions=("walking",), sampling_rate_hz=1000.0, motion_s=16.0)
    t_from = {label: t1 for label, _, t1 in trial.segments}["aa"] + 0.2
    rec = as_interval_means(trial.recording.slice_time(t_from, 1e9), 20)  # 50 Hz
    values = np.column_stack([rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s])
    sid = 35

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v, \
                connect(live_server.ws(f"/ws/sessions/{sid}/ingest")) as ws:
            await ws.send(P.hello_message(RATE_HZ, sample_timing=INTERVAL_MEAN))  # says 100 Hz
            await ws.recv()
            assert (await post_phase(live_server.http, sid, "motion")).status_code == 200
            for seq, i in enumerate(range(0, len(rec), 10)):
                await ws.send(P.encode_samples_json(seq, rec.t_s[i:i + 10], values[i:i + 10]))
            await wait_phase(live_server.http, sid, "live")
            return await v.wait_for(lambda m: m["type"] == "error" and m["code"] == "rate_mismatch")

    err = asyncio.run(main())
    assert "50.0 Hz" in err["message"] and "declared 100 Hz" in err["message"] and not err["fatal"]
