"""The generic line stream end to end over UDP on loopback: two home-made sensors (own clocks in
ms-resolution seconds since their boot, a battery column) -> `kneetrack gateway line` -> a live
session that stores exactly the resampled stream; CSV parsing known answers."""

from __future__ import annotations

import asyncio
import socket
import threading
import time

import numpy as np
from tests.live.conftest import ViewerLog, get_state, post_phase

from kneetrack import simulate as sim
from kneetrack.gateway.sources.line import LineParser
from kneetrack.io.native_csv import read_native_csv

from .conftest import GatewayProcess, free_udp_port


class _Sink:
    def __init__(self):
        self.samples, self.infos = [], []

    def now(self):
        return 0.0

    def sample(self, *args):
        self.samples.append(args)

    def info(self, sensor_id, **kw):
        self.infos.append((sensor_id, kw))


def test_line_parser_known_answers():
    sink = _Sink()
    p = LineParser(sink, acc_unit="g", gyr_unit="deg/s")
    p.feed_text("# comment\n\nesp-a,12.5,0,0,1,90,0,-180,55\nesp-b,3.25,1,0,0,0,45,0\nbad line\nesp-a,x,0,0,1,0,0,0\n")
    assert p.n_bad == 2
    (sid, role, t, acc, gyr), (sid2, _, t2, acc2, gyr2) = sink.samples
    assert (sid, role, t, sid2, t2) == ("esp-a", None, 12.5, "esp-b", 3.25)
    np.testing.assert_allclose(acc, [0, 0, 9.80665])
    np.testing.assert_allclose(gyr, [np.pi / 2, 0, -np.pi])
    np.testing.assert_allclose(gyr2, [0, np.pi / 4, 0])
    assert sink.infos == [("esp-a", {"battery_pct": 55.0})]


def _sender(port, rec, stop):
    """Two ESP32s at 100 Hz, clocks 7.3 s and 123 s since boot, 250 and -90 ppm off, one socket each."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    t = np.arange(rec.t_s[0], rec.t_s[-1], 0.01)
    start = time.monotonic()
    for k, tk in enumerate(t):
        if stop.is_set():
            break
        delay = start + (tk - t[0]) - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for sock, name, off, drift, acc, gyr in ((socks[0], "esp-thigh", 7.3, 250e-6, rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s),
                                                 (socks[1], "esp-shank", 123.0, -90e-6, rec.shank_acc_m_s2, rec.shank_gyr_rad_s)):
            a = [np.interp(tk, rec.t_s, acc[:, j]) for j in range(3)]
            g = [np.interp(tk, rec.t_s, gyr[:, j]) for j in range(3)]
            d = off + (1 + drift) * (tk - t[0])
            battery = f",{64 if name == 'esp-thigh' else 31}" if k % 50 == 0 else ""
            sock.sendto((f"{name},{d:.6f}," + ",".join(f"{x:.6f}" for x in a + g) + battery + "\n").encode(),
                        ("127.0.0.1", port))
    for s in socks:
        s.close()


def test_line_stream_over_udp_into_a_live_session(live_server):
    rec = sim.simulate_trial("walking", 6.0, 1000.0, seed=5).recording
    port, sid = free_udp_port(), 61

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            gw = GatewayProcess(["line", "--udp-port", str(port), "--listen", "127.0.0.1", "--thigh", "esp-thigh",
                                 "--shank", "esp-shank", "--url", live_server.ws(f"/ws/sessions/{sid}/ingest")],
                                wait_udp_ports=[port])
            stop = threading.Event()
            try:
                await asyncio.to_thread(_sender, port, rec, stop)
                await asyncio.sleep(0.3)
            finally:
                stop.set()
                rc, summary, err = await asyncio.to_thread(gw.stop)
            assert rc == 0, err
            await v.wait_for(lambda m: m["type"] == "status" and m["sensors"]["shank"]["battery_pct"] == 31.0)
            state = await get_state(live_server.http, sid)
            await post_phase(live_server.http, sid, "stop")
            await v.wait_for(lambda m: m["type"] == "phase" and m["phase"] == "stopped")
            return v, state, summary

    v, state, summary = asyncio.run(main())
    assert summary["rate_hz"] == 100.0 and state["n_gaps"] == 0
    assert summary["samples"] == state["n_samples"] > 5 * 100
    last = v.of("status")[-1]["sensors"]
    assert last["thigh"]["id"] == "esp-thigh" and last["thigh"]["battery_pct"] == 64.0
    stored = read_native_csv(live_server.data_dir / "live" / f"session-{sid}" / "live-000.csv")
    np.testing.assert_allclose(np.diff(stored.t_s), 0.01, atol=3e-5)  # on the thigh's clock (250 ppm fast)
    # the shank's values are the sender's signals at the thigh's grid times: compare the gyro norms'
    # time courses (both sensors on one base: the best lag against the truth is ~0)
    n = np.linalg.norm(stored.shank_gyr_rad_s, axis=1)
    tt = stored.t_s - stored.t_s[0]
    truth_t = rec.t_s - rec.t_s[0]
    truth = np.linalg.norm(rec.shank_gyr_rad_s, axis=1)
    lags = np.arange(-0.05, 0.3, 0.002)
    errs = [np.sqrt(np.mean((n - np.interp(tt + lag, truth_t, truth)) ** 2)) for lag in lags]
    lag_thigh = [np.sqrt(np.mean((np.linalg.norm(stored.thigh_gyr_rad_s, axis=1)
                                  - np.interp(tt + lag, truth_t, np.linalg.norm(rec.thigh_gyr_rad_s, axis=1))) ** 2))
                 for lag in lags]
    assert abs(lags[int(np.argmin(errs))] - lags[int(np.argmin(lag_thigh))]) <= 0.004  # thigh and shank in step
    assert min(errs) < 0.05  # rad/s
