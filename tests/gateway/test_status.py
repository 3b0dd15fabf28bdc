"""The `status` message: the server checks and bounds what the gateway says of its sensors, fans it
out to the viewers and gives the last one to a viewer that joins later; the gateway builds it."""

from __future__ import annotations

import asyncio
import json

import pytest
from tests.live.conftest import ViewerLog

from kneetrack.gateway.status import SensorStatus
from kneetrack.service.live import protocol as P
from kneetrack.service.live.status_message import parse_status

GOOD = {"id": "ngimu-8001@10.0.0.7", "connected": True, "battery_pct": 76.5, "signal_pct": 58.0,
        "rssi_dbm": -71.0, "rate_hz": 100.0}


def test_parse_status_keeps_checked_fields():
    st = parse_status({"type": "status", "sensors": {"thigh": GOOD, "shank": {"id": None, "battery_pct": None}}})
    assert st.sensors["thigh"] == GOOD
    assert st.sensors["shank"] == {"id": None, "connected": None, "battery_pct": None, "signal_pct": None,
                                   "rssi_dbm": None, "rate_hz": None}
    assert json.loads(st.message()) == {"type": "status", "sensors": st.sensors}


@pytest.mark.parametrize("sensors, words", [
    ({"thigh": {**GOOD, "battery_pct": 101}}, "battery_pct must be a number from 0 to 100"),
    ({"thigh": {**GOOD, "battery_pct": float("nan")}}, "battery_pct"),
    ({"thigh": {**GOOD, "rate_hz": True}}, "rate_hz"),
    ({"thigh": {**GOOD, "rssi_dbm": 20}}, "rssi_dbm"),
    ({"thigh": {**GOOD, "id": "x" * 65}}, "at most 64"),
    ({"thigh": {**GOOD, "id": "<script>\n"}}, "printable"),
    ({"thigh": {**GOOD, "html": "<b>"}}, "unknown field"),
    ({"knee": GOOD}, "'thigh' and/or 'shank'"),
    ({}, "'thigh' and/or 'shank'"),
    ({"thigh": [1, 2]}, "must be an object"),
    ({"thigh": {**GOOD, "connected": "yes"}}, "true or false"),
])
def test_parse_status_refuses_what_it_cannot_vouch_for(sensors, words):
    with pytest.raises(P.ProtocolError) as exc:
        parse_status({"type": "status", "sensors": sensors})
    assert exc.value.code == "bad_status" and words in str(exc.value)


def test_status_before_hello_is_refused():
    with pytest.raises(P.ProtocolError) as exc:
        P.parse_ingest_text(json.dumps({"type": "status", "sensors": {"thigh": GOOD}}), None)
    assert exc.value.code == "no_hello"


def test_sensor_status_signal_from_rssi_or_delivery():
    st = SensorStatus(sensor_id="a", battery_pct=50.0)
    for k in range(100):
        if k % 10 != 3:  # one sample in ten never arrives
            st.note_sample(k * 0.01, k * 0.01, 5.0)
    d = st.to_dict(now_s=1.0, dt_s=0.01)
    assert d["signal_pct"] == pytest.approx(100 * 89 / 99, abs=0.1) and d["connected"] and d["rssi_dbm"] is None
    st.rssi_dbm = -60.0
    assert st.to_dict(now_s=1.0, dt_s=0.01)["signal_pct"] == 80.0  # -100 dBm 0 %, -50 dBm 100 %
    assert not st.to_dict(now_s=10.0, dt_s=0.01)["connected"]  # silent for 9 s


def test_status_reaches_the_viewers_and_a_late_one(live_server):
    from websockets.asyncio.client import connect

    sid = 51

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as early, \
                connect(live_server.ws(f"/ws/sessions/{sid}/ingest")) as ws:
            await ws.send(P.hello_message(100.0))
            assert json.loads(await ws.recv())["type"] == "welcome"
            await ws.send(json.dumps({"type": "status", "sensors": {"thigh": GOOD, "shank": {**GOOD, "battery_pct": 9}}}))
            await ws.send(json.dumps({"type": "status", "sensors": {"thigh": {**GOOD, "battery_pct": 900}}}))
            err = json.loads(await ws.recv())
            await early.wait_for(lambda m: m["type"] == "status")
            async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as late:
                await late.wait_for(lambda m: m["type"] == "status")
                return early, late, err

    early, late, err = asyncio.run(main())
    assert err["type"] == "error" and err["code"] == "bad_status" and not err["fatal"]
    statuses = early.of("status")
    assert len(statuses) == 1 and statuses[0]["sensors"]["shank"]["battery_pct"] == 9.0  # the bad one never went out
    assert [m["type"] for m in late.messages][:2] == ["phase", "status"]
