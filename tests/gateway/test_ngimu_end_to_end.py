"""Two emulated NGIMUs (documented OSC over UDP on loopback; independent clocks with drift, 1 % loss,
reordering, duplicates) -> `kneetrack gateway ngimu` (its own process) -> a real live session that
calibrates from the motion: the live angle equals offline processing of the stored stream and
follows the truth; every hole is a reported gap; the status reaches the viewers."""

from __future__ import annotations

import asyncio
import json

import numpy as np
from tests.live.conftest import ViewerLog, get_state, post_phase, wait_phase

from kneetrack import simulate as sim
from kneetrack.calibration import Calibration
from kneetrack.io.native_csv import read_native_csv
from kneetrack.pipeline import process

from .conftest import GatewayProcess, free_udp_port
from .ngimu_emulator import Device, NgimuEmulator


def _walk():
    trial = sim.simulate_continuous(seed=4, motions=("walking",), sampling_rate_hz=1000.0, motion_s=14.0)
    seg = {label: (t0, t1) for label, t0, t1 in trial.segments}
    t_from = seg["aa"][1] + 0.2  # the standing before the walk
    keep = trial.recording.t_s >= t_from
    return trial.recording.slice_time(t_from, 1e9), trial.knee_flexion_deg[keep]


def _devices(rec, ports):
    thigh = Device(ports[0], rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rate_hz=100.0,
                   offset_s=1.79e9 + 3.21, drift=150e-6, battery_pct=76.0, rssi_dbm=-52.0)
    shank = Device(ports[1], rec.shank_acc_m_s2, rec.shank_gyr_rad_s, rate_hz=200.0,
                   offset_s=1.79e9 - 41.7, drift=-120e-6, battery_pct=12.0, rssi_dbm=-71.0)
    return [thigh, shank]


def _truth_error(t_live, a_live, thigh, truth_t, truth_deg):
    """Live angle against the truth: the session's time stamps are the thigh NGIMU's device time, whose
    true time the emulator knows; the best lag in ±30 ms."""
    best = None
    for lag in np.arange(-0.03, 0.0305, 0.001):
        tt = (t_live - thigh.offset_s) / (1.0 + thigh.drift) + lag
        ok = (tt >= truth_t[0]) & (tt <= truth_t[-1])
        err = a_live[ok] - np.interp(tt[ok], truth_t, truth_deg)
        rms = float(np.sqrt(np.mean((err - err.mean()) ** 2)))
        if best is None or rms < best[1]:
            best = (lag, rms, float(np.sqrt(np.mean(err ** 2))))
    return best


def test_two_ngimus_through_the_gateway_into_a_live_session(live_server):
    rec, truth = _walk()
    ports = [free_udp_port(), free_udp_port()]
    sid = 41
    devices = _devices(rec, ports)
    emu = NgimuEmulator(rec.t_s, devices, loss=0.01, reorder=0.01, duplicate=0.005, seed=7)

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            gw = GatewayProcess(["ngimu", "--thigh-port", str(ports[0]), "--shank-port", str(ports[1]),
                                 "--listen", "127.0.0.1", "--url", live_server.ws(f"/ws/sessions/{sid}/ingest")],
                                wait_udp_ports=ports)
            try:
                emu.start()
                # the coach presses "Find it from the motion" once the page says the sensors are connected
                # (before, the server refuses: nothing would be recorded)
                for _ in range(400):
                    if (await get_state(live_server.http, sid))["connected_gateway"]:
                        break
                    await asyncio.sleep(0.025)
                assert (await post_phase(live_server.http, sid, "motion")).status_code == 200
                await asyncio.to_thread(emu.join, 120)
                await asyncio.sleep(0.5)
            finally:
                rc, summary, err = await asyncio.to_thread(gw.stop)
            assert rc == 0, err
            await wait_phase(live_server.http, sid, "live")
            state = await get_state(live_server.http, sid)
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - state["t_s"]) < 1e-5)
            await post_phase(live_server.http, sid, "stop")
            await v.wait_for(lambda m: m["type"] == "phase" and m["phase"] == "stopped")
            return v, state, summary, err

    v, state, summary, err = asyncio.run(main())
    print(json.dumps(summary), err, {k: state[k] for k in ("n_samples", "n_gaps", "rejected_packets")})
    assert emu.n_lost > 0
    # what the gateway sent is what the session stored; each hole a gap, none invented
    assert summary["samples"] == state["n_samples"], (summary, err)
    assert summary["rate_hz"] == 200.0
    assert summary["gaps_left_out"] >= 1
    assert state["n_gaps"] == summary["gaps_left_out"]
    assert summary["sensors"]["thigh"]["duplicates"] > 0 and summary["sensors"]["shank"]["duplicates"] > 0
    for role, drift in (("thigh", 150.0), ("shank", -120.0)):  # the clocks' drift against the gateway's
        assert abs(summary["sensors"][role]["drift_ppm"] - drift) < 40.0, summary["sensors"]

    stored = read_native_csv(live_server.data_dir / "live" / f"session-{sid}" / "live-000.csv")
    dt = np.diff(stored.t_s)
    assert np.all(dt > 0)
    regular = np.abs(dt - 1 / 200.0 * (1 + 150e-6)) < 2e-5  # on the thigh's clock (150 ppm fast)
    assert regular.mean() > 0.98  # a regular 200 Hz grid, apart from the holes
    assert np.all(dt[~regular] > 1 / 200.0)  # a hole is missing time, never squeezed samples

    t_live, a_live = v.angles()
    cal = Calibration.from_dict(json.loads((live_server.data_dir / "live" / f"session-{sid}" / "state.json")
                                           .read_text())["calibration"])
    offline = process(stored, calibration=cal)
    on_live = np.isin(np.round(stored.t_s, 6), np.round(t_live, 6))
    assert on_live.sum() == len(t_live)
    assert np.max(np.abs(offline.knee_flexion_deg[on_live] - a_live)) < 0.1

    lag, rms_centred, rms = _truth_error(t_live, a_live, devices[0], rec.t_s, truth)
    assert abs(lag) <= 0.01, lag  # the stamps are the thigh's clock within 10 ms
    assert rms_centred < 1.5 and rms < 3.0, (lag, rms_centred, rms)

    status = v.of("status")
    assert status
    last = status[-1]["sensors"]
    assert 75.0 < last["thigh"]["battery_pct"] <= 76.0 and 11.0 < last["shank"]["battery_pct"] <= 12.0
    assert last["thigh"]["rssi_dbm"] == -52.0 and last["shank"]["signal_pct"] == 58.0
    assert abs(last["thigh"]["rate_hz"] - 100.0) < 1.0 and abs(last["shank"]["rate_hz"] - 200.0) < 2.0


def test_a_server_restart_mid_stream_loses_nothing(tmp_path):
    """The server goes away for 2 s and comes back (same port, same data): the gateway keeps what the
    sensors deliver meanwhile, reconnects, resumes from resume_from_seq; the session holds every sample
    the gateway made, and no gaps but the sensors' own."""
    from tests.live.conftest import Server

    from kneetrack.service.live.app import create_live_app

    trial = sim.simulate_trial("walking", 9.0, 1000.0, seed=3)
    rec = trial.recording
    ports = [free_udp_port(), free_udp_port()]
    emu = NgimuEmulator(rec.t_s, _devices(rec, ports), loss=0.01, reorder=0.01, duplicate=0.0, seed=3)
    data = tmp_path / "data"
    srv = Server(create_live_app(data)).start()
    port, sid = srv.port, 42
    gw = GatewayProcess(["ngimu", "--thigh-port", str(ports[0]), "--shank-port", str(ports[1]), "--listen",
                         "127.0.0.1", "--url", srv.ws(f"/ws/sessions/{sid}/ingest")], wait_udp_ports=ports)
    try:
        emu.start()
        import time

        time.sleep(3.5)
        srv.stop()
        time.sleep(2.0)
        srv = Server(create_live_app(data), port).start()
        emu.join(60)
        time.sleep(0.5)
        rc, summary, err = gw.stop()
        state = asyncio.run(get_state(srv.http, sid))
    finally:
        gw.stop()
        srv.stop()
    assert rc == 0, err
    assert summary["reconnects"] >= 1, summary
    assert summary["samples"] == state["n_samples"] > 8 * 200 - 100, (summary, state["n_samples"])
    assert state["n_gaps"] == summary["gaps_left_out"]


def test_list_shows_the_ngimus_with_battery_and_rate():
    trial = sim.simulate_trial("walking", 4.0, 1000.0, seed=6)
    rec = trial.recording
    ports = [free_udp_port(), free_udp_port()]
    emu = NgimuEmulator(rec.t_s, _devices(rec, ports), loss=0.0, reorder=0.0, duplicate=0.0, seed=1)
    gw = GatewayProcess(["ngimu", "--list", "--list-s", "2.5", "--thigh-port", str(ports[0]), "--shank-port",
                         str(ports[1]), "--listen", "127.0.0.1"], wait_udp_ports=ports)
    emu.start()
    try:
        out, err = gw.proc.communicate(timeout=30)
    finally:
        emu.stop()
    assert gw.proc.returncode == 0, err
    rows = {line.split()[0]: line.split() for line in out.splitlines()[1:]}
    thigh, shank = rows[f"ngimu-{ports[0]}@127.0.0.1"], rows[f"ngimu-{ports[1]}@127.0.0.1"]
    assert thigh[1:3] == ["thigh", "76%"] and shank[1:3] == ["shank", "12%"]
    assert thigh[3] == "-52dBm" and abs(float(thigh[4].rstrip("Hz")) - 100.0) < 2.0
    assert abs(float(shank[4].rstrip("Hz")) - 200.0) < 4.0
