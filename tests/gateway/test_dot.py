"""Movella DOT: the notification payloads decoded byte by byte against the documented layouts
(known answers written out as bytes, not built with the decoder's own struct calls), and the adapter
driven through a fake BLE client that replays payloads, including a disconnect, into a live session."""

from __future__ import annotations

import asyncio
import math
import struct

import numpy as np
import pytest

from kneetrack.gateway.sources import dot_ble as B
from kneetrack.gateway.sources.dot import DotSource

# rate quantities (payload mode 21, medium payload): timestamp 1 234 567 us = 0x0012D687,
# acc (1.0, -9.8125, 0.5) m/s^2, gyr (90.0, -45.0, 0.0) deg/s, then 12 bytes of padding
RATE_QUANTITIES_HEX = (
    "87 d6 12 00"  # timestamp, uint32 LE
    " 00 00 80 3f  00 00 1d c1  00 00 00 3f"  # acc x 1.0, y -9.8125, z 0.5 (float32 LE)
    " 00 00 b4 42  00 00 34 c2  00 00 00 00"  # gyr x 90.0, y -45.0, z 0.0
    " 00 00 00 00  00 00 00 00  00 00 00 00"  # padding to 40 bytes
)
# custom mode 5 (payload mode 26, long payload): timestamp 0xFFFFFFF0, quaternion (1, 0, 0, 0),
# acc (0, 0, 9.75), gyr (-1.5, 2.25, 180.0)
CUSTOM_MODE_5_HEX = (
    "f0 ff ff ff"
    " 00 00 80 3f  00 00 00 00  00 00 00 00  00 00 00 00"  # quaternion w x y z
    " 00 00 00 00  00 00 00 00  00 00 1c 41"  # acc z 9.75 = 0x411C0000
    " 00 00 c0 bf  00 00 10 40  00 00 34 43"  # gyr -1.5 = 0xBFC00000, 2.25 = 0x40100000, 180 = 0x43340000
)


def test_rate_quantities_known_answer():
    m = B.decode_measurement(bytes.fromhex(RATE_QUANTITIES_HEX), B.RATE_QUANTITIES)
    assert m.timestamp_us == 1_234_567
    assert m.acc_m_s2 == (1.0, -9.8125, 0.5)
    assert m.gyr_deg_s == (90.0, -45.0, 0.0)


def test_custom_mode_5_known_answer():
    m = B.decode_measurement(bytes.fromhex(CUSTOM_MODE_5_HEX), B.CUSTOM_MODE_5)
    assert m.timestamp_us == 0xFFFFFFF0
    assert m.acc_m_s2 == (0.0, 0.0, 9.75)
    assert m.gyr_deg_s == (-1.5, 2.25, 180.0)


def test_short_payload_and_battery_and_control_messages():
    with pytest.raises(B.PayloadError):
        B.decode_measurement(bytes(20), B.RATE_QUANTITIES)
    assert B.decode_battery(bytes([87, 1])) == (87, True)
    assert B.start_message() == bytes([0x01, 0x01, 21]) and B.stop_message() == bytes([0x01, 0x00, 21])
    control = bytes(range(32))
    new = B.with_output_rate(control, 120)
    assert new[0] == 0x10 and new[24:26] == bytes([120, 0]) and new[1:24] == control[1:24] and new[26:] == control[26:]
    assert B.output_rate(new) == 120
    with pytest.raises(ValueError):
        B.with_output_rate(control, 100)
    assert B.MEDIUM_PAYLOAD == "15172003-4947-11e9-8646-d663bd873d93"
    assert B.BATTERY == "15173001-4947-11e9-8646-d663bd873d93"


def test_timestamp_unwraps():
    u = B.TimestampUnwrapper()
    s = [u.seconds(x) for x in (2**32 - 20_000, 2**32 - 3_334, 13_332, 29_998)]
    np.testing.assert_allclose(np.diff(s), [0.016666, 0.016666, 0.016666], atol=1e-6)


def rate_payload(ts_us: int, acc, gyr_deg_s) -> bytes:
    return struct.pack("<I3f3f", ts_us % 2**32, *acc, *gyr_deg_s) + bytes(12)


class FakeDot:
    """What a DOT does over BLE, for one address: its device control, battery, and a script of
    measurement payloads replayed at ``rate_hz`` once the stream is started; after ``drop_after``
    payloads of the first connection it disconnects (out of range), and the rest follow the next."""

    def __init__(self, payloads: list[bytes], *, battery=77, rate_hz=60, drop_after: int | None = None):
        self.payloads = payloads
        self.battery = battery
        self.control = bytearray(32)
        struct.pack_into("<H", self.control, 24, 30)  # set to 30 Hz: the adapter must set its rate
        self.rate_hz = rate_hz
        self.drop_after = drop_after
        self.sent = 0
        self.writes: list[tuple[str, bytes]] = []
        self.connects = 0


class FakeClient:
    def __init__(self, dot: FakeDot, disconnected_callback):
        self.dot, self.on_gone = dot, disconnected_callback
        self.is_connected = False
        self.notify: dict = {}
        self._task = None

    async def connect(self):
        self.dot.connects += 1
        self.is_connected = True

    async def disconnect(self):
        self.is_connected = False
        if self._task:
            self._task.cancel()

    async def read_gatt_char(self, uuid):
        if uuid == B.DEVICE_CONTROL:
            return bytearray(self.dot.control)
        if uuid == B.BATTERY:
            return bytearray([self.dot.battery, 0])
        raise AssertionError(uuid)

    async def write_gatt_char(self, uuid, data, response=False):
        self.dot.writes.append((uuid, bytes(data)))
        if uuid == B.DEVICE_CONTROL:
            self.dot.control[24:26] = data[24:26]
        if uuid == B.MEASUREMENT_CONTROL and data[1] == 1:
            self._task = asyncio.get_running_loop().create_task(self._replay())

    async def start_notify(self, uuid, cb):
        self.notify[uuid] = cb

    async def stop_notify(self, uuid):
        self.notify.pop(uuid, None)

    async def _replay(self):
        first = self.dot.connects == 1
        while self.dot.sent < len(self.dot.payloads):
            if first and self.dot.drop_after is not None and self.dot.sent >= self.dot.drop_after:
                self.is_connected = False
                self.dot.sent += 6  # what it measured while out of range never arrives
                self.on_gone(self)
                return
            self.notify[B.MEDIUM_PAYLOAD](None, bytearray(self.dot.payloads[self.dot.sent]))
            self.dot.sent += 1
            await asyncio.sleep(1.0 / self.dot.rate_hz)


def _payloads(rec, t0_us: int, rate_hz: int, drift: float):
    """A DOT's rate-quantities notifications of the simulated signals at ``rate_hz`` on its own clock."""
    t = np.arange(rec.t_s[0], rec.t_s[-1], 1.0 / rate_hz)
    acc = np.column_stack([np.interp(t, rec.t_s, rec.thigh_acc_m_s2[:, j]) for j in range(3)])
    gyr = np.column_stack([np.interp(t, rec.t_s, rec.thigh_gyr_rad_s[:, j]) for j in range(3)]) / math.pi * 180
    ts = (t0_us + (t - t[0]) * (1 + drift) * 1e6).astype(np.int64)
    return [rate_payload(int(a), acc[k], gyr[k]) for k, a in enumerate(ts)], acc, gyr


def test_dot_adapter_replays_reconnects_and_stops_cleanly():
    from kneetrack import simulate as sim

    rec = sim.simulate_trial("walking", 3.0, 1000.0, seed=1).recording
    payloads, acc, gyr = _payloads(rec, 2**32 - 1_000_000, 60, 0.0)  # wraps after 1 s
    dot = FakeDot(payloads, drop_after=60)
    got, infos = [], []

    class Sink:
        def now(self):
            return 0.0

        def sample(self, sid, role, t, a, g):
            got.append((sid, role, t, a, g))

        def info(self, sid, **kw):
            infos.append((sid, kw))

    src = DotSource({"thigh": "AA:BB"}, rate_hz=60, client_factory=lambda addr, cb: FakeClient(dot, cb))

    async def main():
        task = asyncio.create_task(src.run(Sink()))
        while dot.sent < len(payloads):
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.1)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)

    import kneetrack.gateway.sources.dot as dotmod

    dotmod.RECONNECT_S = 0.05
    asyncio.run(main())
    assert dot.connects == 2
    assert ({"connected": False}) in [kw for _, kw in infos] and ("AA:BB", {"battery_pct": 77.0}) in infos
    # every payload that reached the gateway, decoded, in the thigh role; the 6 lost ones missing
    assert len(got) == len(payloads) - 6
    t = np.array([g[2] for g in got])
    assert np.all(np.diff(t) > 0)
    assert np.isclose(np.diff(t).max(), 7 / 60, atol=2e-6)  # the hole: 6 samples never delivered
    kept = np.r_[0:60, 66:len(payloads)]
    np.testing.assert_allclose([g[3] for g in got], acc[kept], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.degrees([g[4] for g in got]), gyr[kept], rtol=1e-5, atol=1e-4)
    rate_writes = [w for u, w in dot.writes if u == B.DEVICE_CONTROL]
    assert len(rate_writes) == 1 and rate_writes[0][0] == 0x10 and rate_writes[0][24:26] == bytes([60, 0])
    starts = [w for w in dot.writes if w == (B.MEASUREMENT_CONTROL, B.start_message())]
    assert len(starts) == 2 and dot.writes[-1] == (B.MEASUREMENT_CONTROL, B.stop_message())  # stopped cleanly


def test_two_fake_dots_through_the_gateway_into_a_live_session(live_server):
    """The whole gateway in this process with two fake DOTs (own clocks; the shank drops out for 0.1 s
    and reconnects): the session gets an interval-mean stream at 60 Hz with the drop-out as a gap."""
    from tests.live.conftest import ViewerLog, get_state

    import kneetrack.gateway.sources.dot as dotmod
    from kneetrack import simulate as sim
    from kneetrack.gateway.runner import GatewayOptions, Runner

    dotmod.RECONNECT_S = 0.05
    rec = sim.simulate_trial("walking", 5.0, 1000.0, seed=4).recording
    thigh, _, _ = _payloads(rec, 5_000_000, 60, 100e-6)
    shank, _, _ = _payloads(rec, 4_000_000_000, 60, -80e-6)  # wraps during the stream
    dots = {"D1:00": FakeDot(thigh, battery=81), "D2:00": FakeDot(shank, battery=9, drop_after=150)}
    sid = 71
    runner = Runner(GatewayOptions(urls=[live_server.ws(f"/ws/sessions/{sid}/ingest")], thigh_id="D1:00",
                                   shank_id="D2:00", sample_timing="interval_mean"))
    src = DotSource({"thigh": "D1:00", "shank": "D2:00"}, rate_hz=60,
                    client_factory=lambda addr, cb: FakeClient(dots[addr], cb))

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            task = asyncio.create_task(runner.run(src))
            while any(d.sent < len(d.payloads) for d in dots.values()):
                await asyncio.sleep(0.05)
            await asyncio.sleep(0.6)
            runner.stop()
            report = await task
            await v.wait_for(lambda m: m["type"] == "status" and m["sensors"]["shank"]["battery_pct"] == 9.0)
            return report, await get_state(live_server.http, sid), v

    report, state, v = asyncio.run(main())
    assert dots["D2:00"].connects == 2 and dots["D1:00"].connects == 1
    assert state["sample_rate_hz"] == 60.0 and state["sample_timing"] == "interval_mean"
    assert report.n_samples == state["n_samples"] > 4 * 60
    assert state["n_gaps"] == runner.aligner.n_gaps >= 1
    for d in dots.values():
        assert d.writes[-1] == (B.MEASUREMENT_CONTROL, B.stop_message())  # both stopped cleanly
