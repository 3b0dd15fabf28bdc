"""Both knees through `kneetrack gateway line`: four home-made sensors (own clocks, drifts) over UDP
-> --left-thigh/--left-shank/--right-thigh/--right-shank -> a live session of both knees that stores a
native bilateral CSV, each leg's signals where they belong; the status lists the four sensors."""

from __future__ import annotations

import asyncio
import socket
import threading
import time

import numpy as np
from tests.live.conftest import ViewerLog, get_state, post_phase

from kneetrack.io.bilateral import is_bilateral_csv, read_bilateral_csv
from kneetrack.simulate.bilateral import simulate_bilateral_trial

from .conftest import GatewayProcess, free_udp_port

SENSORS = (("left_thigh", 7.3, 250e-6), ("left_shank", 123.0, -90e-6), ("right_thigh", 55.0, 40e-6),
           ("right_shank", 0.5, -150e-6))


def _sender(port, rec, stop):
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in SENSORS]
    t = np.arange(rec.t_s[0], rec.t_s[-1], 0.01)
    start = time.monotonic()
    for k, tk in enumerate(t):
        if stop.is_set():
            break
        delay = start + (tk - t[0]) - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for sock, (role, off, drift) in zip(socks, SENSORS):
            leg, seg = role.split("_")
            r = rec.leg(leg)
            a = [np.interp(tk, rec.t_s, r.acc(seg)[:, j]) for j in range(3)]
            g = [np.interp(tk, rec.t_s, r.gyr(seg)[:, j]) for j in range(3)]
            d = off + (1 + drift) * (tk - t[0])
            battery = ",50" if k % 50 == 0 else ""
            sock.sendto((f"esp-{role},{d:.6f}," + ",".join(f"{x:.6f}" for x in a + g) + battery + "\n").encode(),
                        ("127.0.0.1", port))
    for s in socks:
        s.close()


def test_four_sensors_over_udp_into_a_both_knees_session(live_server):
    rec = simulate_bilateral_trial("walking", 6.0, 1000.0, seed=4).recording
    port, sid = free_udp_port(), 62
    ids = [a for role, _, _ in SENSORS for a in ("--" + role.replace("_", "-"), f"esp-{role}")]

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            gw = GatewayProcess(["line", "--udp-port", str(port), "--listen", "127.0.0.1", *ids,
                                 "--url", live_server.ws(f"/ws/sessions/{sid}/ingest")], wait_udp_ports=[port])
            stop = threading.Event()
            try:
                await asyncio.to_thread(_sender, port, rec, stop)
                await asyncio.sleep(0.3)
            finally:
                stop.set()
                rc, summary, err = await asyncio.to_thread(gw.stop)
            assert rc == 0, err
            await v.wait_for(lambda m: m["type"] == "status" and len(m["sensors"]) == 4)
            state = await get_state(live_server.http, sid)
            await post_phase(live_server.http, sid, "stop")
            await v.wait_for(lambda m: m["type"] == "phase" and m["phase"] == "stopped")
            return v, state, summary

    v, state, summary = asyncio.run(main())
    assert summary["rate_hz"] == 100.0 and state["n_gaps"] == 0 and state["side"] == "both"
    assert summary["samples"] == state["n_samples"] > 5 * 100
    last = v.of("status")[-1]["sensors"]
    assert {k: last[k]["id"] for k in last} == {role: f"esp-{role}" for role, _, _ in SENSORS}
    path = live_server.data_dir / "live" / f"session-{sid}" / "live-000.csv"
    assert is_bilateral_csv(path)
    stored = read_bilateral_csv(path)
    tt = stored.t_s - stored.t_s[0]
    truth_t = rec.t_s - rec.t_s[0]
    # each stored sensor follows its own source (the legs half a stride apart: a swap would not fit)
    for leg in ("left", "right"):
        for seg in ("thigh", "shank"):
            n = np.linalg.norm(stored.leg(leg).gyr(seg), axis=1)
            errs = {src: min(np.sqrt(np.mean((n - np.interp(tt + lag, truth_t,
                                                            np.linalg.norm(rec.leg(src).gyr(seg), axis=1))) ** 2))
                             for lag in np.arange(-0.05, 0.3, 0.002))
                    for src in ("left", "right")}
            other = "right" if leg == "left" else "left"
            assert errs[leg] < 0.05 and errs[other] > 3 * errs[leg], (leg, seg, errs)


def test_gateway_cli_refuses_a_mixed_or_incomplete_set_of_sensors(capsys):
    """Both kinds of ids, three of the four, or --side both with two: one line saying what to give."""
    from kneetrack.cli import main

    url = ["--url", "ws://127.0.0.1:9/ws/sessions/1/ingest"]
    cases = [(["--thigh", "a", "--shank", "b", "--left-thigh", "c"], "not both kinds"),
             (["--left-thigh", "a", "--left-shank", "b", "--right-thigh", "c"], "--right-shank"),
             (["--thigh", "a", "--shank", "b", "--side", "both"], "four sensors"),
             (["--left-thigh", "a", "--left-shank", "b", "--right-thigh", "c", "--right-shank", "d", "--side", "left"],
              "both knees")]
    for ids, words in cases:
        assert main(["gateway", "line", "--udp-port", "9", *ids, *url]) != 0
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err, err
