"""The live page with real-sensor traffic: two emulated NGIMUs -> `kneetrack gateway ngimu` -> the
session; the page shows the gateway connected, both sensors' battery, signal and rate beside their
names, warns about the low battery, and gives the exact `kneetrack gateway ...` command with a token."""

from __future__ import annotations

import pytest
from tests.gateway.conftest import GatewayProcess, free_udp_port
from tests.gateway.ngimu_emulator import Device, NgimuEmulator

from .conftest import SCREENSHOTS, log_in, module_runner
from .test_live_page import live_session

pytestmark = pytest.mark.browser


def test_live_page_shows_both_sensors_battery(server, page):
    from kneetrack import simulate as sim

    page.set_default_timeout(90_000)  # (a machine shared with other test runs can take 30 s for a page)
    sid = live_session(server, page, "Gateway Athlete", "2026-12-20")
    page.goto(f"{server.url}/#/sessions/{sid}/live")
    page.wait_for_selector("#sensors-panel")
    assert page.locator("#sensors-gateway").get_attribute("data-connected") == "false"
    page.locator("#gateway-setup summary").click()  # the command, for whoever starts the sensors, is behind Details
    command = page.locator("#gateway-command").inner_text()
    assert command.startswith("kneetrack gateway ngimu --thigh-port 8001 --shank-port 8002 --url ws://")
    assert f"/ws/sessions/{sid}/ingest --token=TOKEN" in command

    page.locator("#gateway-tokens summary").click()
    page.locator("#gateway-token-form button[type=submit]").click()
    token = page.locator("#new-token-text").inner_text()
    page.wait_for_function("t => document.getElementById('gateway-command').textContent.endsWith('--token=' + t)", arg=token)

    rec = sim.simulate_trial("walking", 8.0, 1000.0, seed=2).recording
    ports = [free_udp_port(), free_udp_port()]
    devices = [Device(ports[0], rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rate_hz=100.0, offset_s=5000.0,
                      drift=80e-6, battery_pct=76.0, rssi_dbm=-52.0),
               Device(ports[1], rec.shank_acc_m_s2, rec.shank_gyr_rad_s, rate_hz=100.0, offset_s=90.0,
                      drift=-50e-6, battery_pct=12.0, rssi_dbm=-71.0)]
    emu = NgimuEmulator(rec.t_s, devices, loss=0.01, seed=1)
    gw = GatewayProcess(["ngimu", "--thigh-port", str(ports[0]), "--shank-port", str(ports[1]), "--listen", "127.0.0.1",
                         "--url", f"ws://127.0.0.1:{server.port}/ws/sessions/{sid}/ingest", f"--token={token}"],
                        wait_udp_ports=ports)
    try:
        emu.start()
        page.wait_for_selector("#sensors-gateway[data-connected=true]", timeout=20_000)
        page.wait_for_selector("#sensor-list li[data-role=thigh]:has-text('battery 76 %')", timeout=20_000)
        page.wait_for_selector("#sensor-list li[data-role=shank]:has-text('battery 12 %')", timeout=20_000)
        thigh = page.locator("#sensor-list li[data-role=thigh]").inner_text()
        assert "signal 96 %" in thigh and "100 Hz" in thigh and f"ngimu-{ports[0]}@127.0.0.1" in thigh
        assert "Shank sensor battery 12 %" in page.locator("#battery-warning").inner_text()
        assert page.locator("#sensor-list li[data-role=thigh].sensor-low").count() == 0
        page.wait_for_selector("#sensor-gaps:has-text('in the stream so far')", timeout=20_000)  # 1 % lost
        assert page.locator(".big-error").count() == 0  # holes are counted there, not shouted
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.locator("#sensors-panel").screenshot(path=str(SCREENSHOTS / "live-sensors.png"))
        emu.join(30)
    finally:
        emu.stop()
        rc, summary, err = gw.stop()
    assert rc == 0, err
    page.wait_for_selector("#sensors-gateway[data-connected=false]", timeout=20_000)


def test_sensor_panel_pure_functions_and_status_dispatch(server, browser):
    context = log_in(browser.new_context(), server)
    page = context.new_page()
    page.set_default_timeout(90_000)
    page.goto(f"{server.url}/#/athletes")
    page.wait_for_selector("h1")

    js = module_runner(page)

    try:
        line = js("components/sensors.js", "return m.sensorLine('Thigh', arg);",
                  {"id": "D1", "battery_pct": 14.6, "signal_pct": 80.2, "rate_hz": 60.0, "connected": True})
        assert line == {"name": "Thigh (D1)", "text": "battery 15 % · signal 80 % · 60.0 Hz", "low": True, "connected": True}
        off = js("components/sensors.js", "return m.sensorLine('Shank', arg);",
                 {"id": None, "battery_pct": None, "signal_pct": None, "rate_hz": 200.0, "connected": False})
        assert off["text"] == "battery – · signal – · 200 Hz · not sending" and not off["connected"]
        warns = js("components/sensors.js", "return m.batteryWarnings(arg);",
                   {"sensors": {"thigh": {"battery_pct": 15.0}, "shank": {"battery_pct": 3.0}}})
        assert len(warns) == 1 and warns[0].startswith("Shank sensor battery 3 %")
        assert js("components/sensors.js", "return m.gatewayCommand('ws://h:1/ws/sessions/3/ingest', null);") == (
            "kneetrack gateway ngimu --thigh-port 8001 --shank-port 8002 --url ws://h:1/ws/sessions/3/ingest --token=TOKEN")
        assert js("components/sensors.js", "return m.gatewayCommand('ws://h/x', 'abc', 'dot');") == (
            "kneetrack gateway dot --thigh ID --shank ID --url ws://h/x --token=abc")
        got = js("live.js", """
            const seen = [];
            const c = new m.LiveClient(1, {onStatus: (msg) => seen.push(msg.sensors.thigh.battery_pct),
                                           onUnknown: (msg) => seen.push('unknown ' + msg.type)});
            c.dispatch(JSON.stringify({type: 'status', sensors: {thigh: {battery_pct: 50}}}));
            c.dispatch(JSON.stringify({type: 'bogus'}));
            return [seen, m.MESSAGE_TYPES.includes('status')];""")
        assert got == [[50, "unknown bogus"], True]
    finally:
        context.close()
