"""The whole live flow over a real server: still -> aa -> review -> accept -> live -> stop,
watched by several viewers (one stuck), live angle checked against offline processing and truth."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from kneetrack.calibration import Calibration
from kneetrack.estimators.fusion import StreamingKneeEstimator
from kneetrack.io.native_csv import read_native_csv
from kneetrack.pipeline import process
from kneetrack.service.live.gateway import Gateway

from .conftest import ViewerLog, get_state, post_phase, press, wait_phase
from .synth import continuous_session


async def _stream(srv, sid, rec, **kw):
    return await Gateway(rec, srv.ws(f"/ws/sessions/{sid}/ingest"), rate=0, **kw).run()


async def _stuck_viewer(url: str):
    """Connects and never reads: its TCP window fills and the server's sends to it block."""
    from websockets.asyncio.client import connect

    ws = await connect(url, max_queue=1, max_size=None)
    return ws


async def _calibrate(srv, sid, rec, seg, viewer):
    await _stream(srv, sid, rec.slice_time(0.0, 10.5), once_connected=press(srv.http, sid, "still"))
    await wait_phase(srv.http, sid, "still_done")
    await _stream(srv, sid, rec.slice_time(10.5, 31.5), binary=True, once_connected=press(srv.http, sid, "aa"))
    await wait_phase(srv.http, sid, "review")
    await viewer.wait_for(lambda m: m["type"] == "calibration" and m.get("status") == "review")


def test_full_live_session_matches_offline_processing(live_server):
    rec, seg = continuous_session(rate_hz=500.0, motion_s=12.0, impacts=True)
    sid = 11
    url = live_server.ws(f"/ws/sessions/{sid}/live")

    async def main():
        stuck = await _stuck_viewer(url)
        async with ViewerLog(url) as v1, ViewerLog(url) as v2:
            await _calibrate(live_server, sid, rec, seg, v1)
            r = await post_phase(live_server.http, sid, "live")
            assert r.status_code == 409  # not accepted yet
            assert (await post_phase(live_server.http, sid, "accept")).status_code == 200
            assert (await post_phase(live_server.http, sid, "live")).json()["phase"] == "live"
            await _stream(live_server, sid, rec.slice_time(31.5, 100.0), drop_after_packets=100)
            t_end = float(rec.t_s[-1])
            await v1.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - t_end) < 1e-6)
            await v2.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - t_end) < 1e-6)
            stop = await post_phase(live_server.http, sid, "stop")
            assert stop.status_code == 200 and stop.json()["phase"] == "stopped"
            state = await get_state(live_server.http, sid)
            await stuck.close()
            return v1, v2, state

    v1, v2, state = asyncio.run(main())
    t1, a1 = v1.angles()
    t2, a2 = v2.angles()
    live_t = rec.t_s[rec.t_s >= 31.5]
    np.testing.assert_array_equal(t1, np.round(live_t, 6))  # every live sample once, in order
    np.testing.assert_array_equal(a1, a2)  # both viewers complete despite the stuck one
    assert state["n_viewers"] >= 2 and state["n_samples"] == 0  # a new segment starts after stop

    # offline: the stored stream, processed with the accepted calibration as it is (live keeps its axes;
    # offline review would also refine them with the trial's own motion, docs/method.md item 8)
    stored = read_native_csv(live_server.data_dir / "live" / f"session-{sid}" / "live-000.csv")
    np.testing.assert_allclose(stored.t_s, rec.t_s, atol=1e-6)
    cal = Calibration.from_dict(state["calibration"] | _saved_cal(live_server, sid))
    offline = process(stored, calibration=cal, method="fusion", params={"refine_axes": False})
    m = stored.t_s >= 31.5
    assert np.max(np.abs(offline.knee_flexion_deg[m] - a1)) < 0.1
    # health flags: counted per message, the same samples as offline; the stream began at rest
    est = StreamingKneeEstimator(cal, stored.sampling_rate_hz)
    est.batch(stored)
    sent = [x["flags"] for x in v1.of("angle")]
    assert all(set(f) == {"acc_rejected", "converging", "axis_ill_defined"} for f in sent)
    assert sum(f["acc_rejected"] for f in sent) >= 10 * int(0.006 * 500)  # the shocks (10 cycles)
    assert sum(f["acc_rejected"] for f in sent) == int(est.last_flags["acc_rejected"][m].sum())
    assert sum(f["converging"] for f in sent) == 0
    # and the truth (synthetic hinge; the first seconds of motion include filter settling)
    truth = seg["truth_deg"][rec.t_s >= 31.5]
    assert np.sqrt(np.mean((a1 - truth) ** 2)) < 2.0

    reps = v1.of("stride")  # the synthetic motion has no heel strikes: repetitions, 1.1 s apart
    ends = np.array([x["t_end_s"] for x in reps])
    assert len(reps) >= 8 and np.all(np.diff(ends) > 0)  # each once, in order
    np.testing.assert_allclose(np.diff(ends), 1.1, atol=0.05)
    assert all(55 < x["peak_flexion_deg"] < 65 for x in reps)
    kinds = [m["type"] for m in v1.messages]
    assert kinds[0] == "phase"
    aa_fb = [m for m in v1.of("calibration") if m.get("stage") == "aa" and m.get("amplitude_deg") is not None]
    assert aa_fb and aa_fb[-1]["amplitude_deg"] > 20 and aa_fb[-1]["axis_consistency"] > 0.9
    phases = [m["phase"] for m in v1.of("phase")]
    for p in ("still", "still_done", "aa", "calibrating", "review", "ready", "live", "stopping", "stopped"):
        assert p in phases


def _saved_cal(srv, sid) -> dict:
    import json

    return json.loads((srv.data_dir / "live" / f"session-{sid}" / "state.json").read_text())["calibration"]


def test_moving_during_still_aborts_with_a_message(live_server):
    rec, _ = continuous_session(rate_hz=200.0, motion_s=1.0, still_moves=True)
    sid = 12

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            await _stream(live_server, sid, rec.slice_time(0.0, 10.5), once_connected=press(live_server.http, sid, "still"))
            err = await v.wait_for(lambda m: m["type"] == "error" and m["code"] == "still_moved")
            return err, await get_state(live_server.http, sid)

    err, state = asyncio.run(main())
    assert "moved" in err["message"] and state["phase"] == "idle"


def test_phase_conflicts_are_409_with_a_reason(live_server):
    async def main():
        out = {}
        for p in ("aa", "accept", "live", "stop"):
            r = await post_phase(live_server.http, 13, p)
            out[p] = (r.status_code, r.json()["detail"])
        bad = await post_phase(live_server.http, 13, "dance")
        return out, bad.status_code

    out, bad = asyncio.run(main())
    assert all(code == 409 and len(detail) > 20 for code, detail in out.values())
    assert bad == 422


def test_restart_during_live_rebuilds_estimator(tmp_path):
    from kneetrack.service.live.app import create_live_app

    from .conftest import running

    rec, _ = continuous_session(rate_hz=200.0, motion_s=6.0)
    data = tmp_path / "data"
    sid = 14

    async def first(srv):
        async with ViewerLog(srv.ws(f"/ws/sessions/{sid}/live")) as v:
            await _calibrate(srv, sid, rec, None, v)
            await post_phase(srv.http, sid, "accept")
            await post_phase(srv.http, sid, "live")
            await _stream(srv, sid, rec.slice_time(31.5, 34.0))
            await v.wait_for(lambda m: m["type"] == "angle" and m["t"][-1] >= 33.99)
            return v.angles()

    async def second(srv):
        async with ViewerLog(srv.ws(f"/ws/sessions/{sid}/live")) as v:
            st = await get_state(srv.http, sid)
            assert st["phase"] == "live"
            await _stream(srv, sid, rec.slice_time(34.0, 100.0))
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - rec.t_s[-1]) < 1e-6)
            r = await post_phase(srv.http, sid, "stop")
            return v.angles(), r.json()

    with running(create_live_app(data)) as srv:
        ta, aa = asyncio.run(first(srv))
        port = srv.port
    with running(create_live_app(data), port=port) as srv:
        (tb, ab), stopped = asyncio.run(second(srv))
    assert stopped["phase"] == "stopped"
    stored = read_native_csv(data / "live" / f"session-{sid}" / "live-000.csv")
    st = __import__("json").loads((data / "live" / f"session-{sid}" / "state.json").read_text())
    offline = process(stored, calibration=Calibration.from_dict(st["calibration"]), params={"refine_axes": False})
    live_t = np.concatenate([ta, tb])
    live_a = np.concatenate([aa, ab])
    np.testing.assert_allclose(live_t, np.round(stored.t_s[stored.t_s >= 31.5], 6), atol=1e-9)
    assert np.max(np.abs(offline.knee_flexion_deg[stored.t_s >= 31.5] - live_a)) < 0.1


def test_simulated_running_angles_and_strides(live_server):
    _simulated_running(live_server)


def test_simulated_running_strides_with_a_segmentation_slower_than_the_stream(live_server, monkeypatch):
    """The flaky case made certain: each 8 s window takes 0.3 s to segment (a loaded machine) while
    the stream comes as fast as it is acked; the windows that fall due meanwhile, and the tail at
    Stop, are still segmented, so the same strides come out."""
    import time

    from kneetrack.service.live import strides_live

    def slow_segment(*args, **kwargs):
        time.sleep(0.3)
        return strides_live.segment_window(*args, **kwargs)

    real_init = strides_live.LiveStrides.__init__
    monkeypatch.setattr(strides_live.LiveStrides, "__init__",
                        lambda self, publish, **kw: real_init(self, publish, segment=slow_segment, **kw))
    _simulated_running(live_server)


def _simulated_running(live_server):
    from kneetrack import simulate as sim
    from kneetrack import strides as S

    trial = sim.simulate_continuous(seed=3, motions=("running",), sampling_rate_hz=500.0, motion_s=14.0)
    rec = trial.recording
    seg = {label: (t0, t1) for label, t0, t1 in trial.segments}
    sid = 15
    still_end, aa_end = seg["still"][1], seg["aa"][1]

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            await _stream(live_server, sid, rec.slice_time(seg["still"][0], still_end), once_connected=press(live_server.http, sid, "still"))
            await wait_phase(live_server.http, sid, "still_done")
            await _stream(live_server, sid, rec.slice_time(still_end, aa_end + 0.5), once_connected=press(live_server.http, sid, "aa"))
            await wait_phase(live_server.http, sid, "review")
            await post_phase(live_server.http, sid, "accept")
            await post_phase(live_server.http, sid, "live")
            await _stream(live_server, sid, rec.slice_time(aa_end + 0.5, 1e9), binary=True)
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - rec.t_s[-1]) < 1e-6)
            await asyncio.sleep(0.5)
            st = (await post_phase(live_server.http, sid, "stop")).json()
            await v.wait_for(lambda m: m["type"] == "phase" and m["phase"] == "stopped")  # all sent before it
            return v, st

    v, st = asyncio.run(main())
    assert st["phase"] == "stopped"
    t_live, a_live = v.angles()
    m = rec.t_s >= aa_end + 0.5
    np.testing.assert_allclose(t_live, np.round(rec.t_s[m], 6))
    run = (rec.t_s >= seg["running"][0] + 3.0) & (rec.t_s < seg["running"][1])
    err = a_live[run[m]] - trial.knee_flexion_deg[run]
    assert np.sqrt(np.mean(err ** 2)) < 5.0  # the estimator's accuracy is tested elsewhere; this catches wiring
    # strides: each once, and the same as the offline segmentation of the live angle
    live_strides = [x for x in v.of("stride") if x["kind"] == "gait"]
    assert len(live_strides) >= 6
    cal = Calibration.from_dict(_saved_cal(live_server, sid))
    off = S.analyse("gait", rec.t_s[m], a_live, rec.shank_gyr_rad_s[m], shank_acc_m_s2=rec.shank_acc_m_s2[m],
                    shank_axis=cal.flexion_axis_shank)
    off_ends = np.array([x["t_end_s"] for x in off["items"]])
    for x in live_strides:
        j = int(np.argmin(np.abs(off_ends - x["t_end_s"])))
        assert abs(off_ends[j] - x["t_end_s"]) < 0.02
        assert abs(off["items"][j]["peak_swing_flexion_deg"] - x["peak_swing_flexion_deg"]) < 2.0


@pytest.mark.parametrize("side, told", [("left", True), ("right", False)])
def test_a_live_angle_that_bends_the_wrong_way_is_told(live_server, side, told):
    """The synthetic leg is a right one: streamed as a left leg, the still + AA calibration mirrors
    flexion, and the viewers are told once (non-fatal) which side it looks like and what to do."""
    rec, seg = continuous_session(rate_hz=200.0, motion_s=12.0)
    sid = 17 if told else 18
    url = live_server.ws(f"/ws/sessions/{sid}/live")

    async def main():
        async with ViewerLog(url) as v:
            await _stream(live_server, sid, rec.slice_time(0.0, 10.5), side=side, once_connected=press(live_server.http, sid, "still"))
            await wait_phase(live_server.http, sid, "still_done")
            await _stream(live_server, sid, rec.slice_time(10.5, 31.5), side=side, once_connected=press(live_server.http, sid, "aa"))
            await wait_phase(live_server.http, sid, "review")
            assert (await post_phase(live_server.http, sid, "accept")).status_code == 200
            assert (await post_phase(live_server.http, sid, "live")).status_code == 200
            await _stream(live_server, sid, rec.slice_time(31.5, 100.0), side=side)
            t_end = float(rec.t_s[-1])
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - t_end) < 1e-6)
            await asyncio.sleep(0.3)
            return v

    v = asyncio.run(main())
    _, angle = v.angles()
    said = [m for m in v.of("error") if m["code"] == "side_mismatch"]
    if told:
        assert np.percentile(angle, 1) < -25  # mirrored, as the message says
        assert len(said) == 1 and not said[0]["fatal"] and "right leg processed as left" in said[0]["message"]
    else:
        assert np.percentile(angle, 99) > 50 and not said
