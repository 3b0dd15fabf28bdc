"""Ingest over a real server: storage, acks, duplicates, reordering, gaps, resume, restart."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest

from kneetrack.recording import Recording
from kneetrack.service.live import protocol as P
from kneetrack.service.live.gateway import Gateway
from kneetrack.service.live.store import StreamStore

from .conftest import ViewerLog, get_state, running


def _rec(n: int = 2000, rate: float = 1000.0, seed: int = 0) -> Recording:
    r = np.random.default_rng(seed)
    t = 5.0 + np.arange(n) / rate
    acc = np.tile([0.0, 0.0, 9.81], (n, 1)) + r.normal(0, 0.05, (n, 3))
    gyr = r.normal(0, 0.05, (n, 3))
    return Recording(t, acc, gyr, acc[::-1].copy(), gyr[::-1].copy())


def _stored(data_dir, sid: int) -> np.ndarray:
    return StreamStore(data_dir / "live" / f"session-{sid}").read_rows()


def _values(rec: Recording) -> np.ndarray:
    return np.column_stack([rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s])


@pytest.mark.parametrize("binary", [False, True])
def test_stream_is_stored_exactly(live_server, binary):
    rec = _rec()
    report = asyncio.run(Gateway(rec, live_server.ws("/ws/sessions/1/ingest"), rate=0, binary=binary).run())
    assert report.last_acked_seq == report.n_packets - 1 and report.server_n_samples == len(rec)
    rows = _stored(live_server.data_dir, 1)
    np.testing.assert_array_equal(rows[:, 0], rec.t_s)
    if binary:  # float32 on the wire
        np.testing.assert_allclose(rows[:, 1:], _values(rec), rtol=1e-6, atol=1e-6)
    else:
        np.testing.assert_array_equal(rows[:, 1:], _values(rec))


def test_dropped_connection_resumes_without_loss_or_duplicates(live_server):
    rec = _rec(3000)
    url = live_server.ws("/ws/sessions/2/ingest")

    async def main():
        async with ViewerLog(live_server.ws("/ws/sessions/2/live")) as viewer:
            report = await Gateway(rec, url, rate=0, drop_after_packets=37).run()
            await asyncio.sleep(0.1)
            return report, viewer.of("phase")

    report, phases = asyncio.run(main())
    assert report.reconnects == 1
    rows = _stored(live_server.data_dir, 2)
    np.testing.assert_array_equal(rows[:, 0], rec.t_s)  # every sample once, in order
    assert [p["connected_gateway"] for p in phases].count(False) >= 2  # viewers saw the drop


async def _raw_session(url: str, frames: list, n_replies: int | None = None, until=None) -> list[dict]:
    """Send ``frames``, then read replies: ``n_replies`` of them or until ``until(reply)``."""
    from websockets.asyncio.client import connect

    async with connect(url) as ws:
        out = []
        for f in frames:
            await ws.send(f)
        while n_replies is None or len(out) < n_replies:
            out.append(json.loads(await asyncio.wait_for(ws.recv(), 5)))
            if until is not None and until(out[-1]):
                break
        return out


def _pkt(seq: int, t0: float, n: int = 4, binary: bool = False):
    t = t0 + np.arange(n) * 0.001
    v = np.tile([0, 0, 9.81, 0, 0, 0, 0, 0, 9.81, 0, 0, 0], (n, 1)).astype(float)
    return P.encode_binary_samples(seq, t, v) if binary else P.encode_samples_json(seq, t, v)


def test_duplicates_reordering_gaps_and_bad_time(live_server):
    url = live_server.ws("/ws/sessions/3/ingest")
    hello = P.hello_message(1000.0)
    frames = [hello, _pkt(0, 0.0), _pkt(0, 0.0),  # duplicate
              _pkt(2, 0.008), _pkt(1, 0.004),      # out of order -> reordered
              _pkt(3, 0.001),                      # time goes back -> refused
              _pkt(6, 0.030, binary=True)]         # 4, 5 never come -> gap after 200 ms
    replies = asyncio.run(_raw_session(url, frames, until=lambda r: r["type"] == "ack" and r["seq"] == 6))
    assert replies[0]["type"] == "welcome" and replies[0]["resume_from_seq"] is None
    acks = [r for r in replies if r["type"] == "ack"]
    # frames waiting together are handled as one group, so how many acks come depends on timing
    assert len([a for a in acks if a.get("duplicate")]) == 1
    assert [a["seq"] for a in acks] == sorted(a["seq"] for a in acks)  # cumulative
    assert all(a["n_samples"] <= 12 for a in acks if a["seq"] <= 3)  # 6 only after the gap
    err = next(r for r in replies if r["type"] == "error")
    assert err["code"] == "bad_time" and err["seq"] == 3
    gap = next(r for r in replies if r["type"] == "gap")
    assert (gap["first_missing_seq"], gap["last_missing_seq"]) == (4, 5)
    assert replies.index(gap) < replies.index(acks[-1]) and acks[-1]["n_samples"] == 16
    st = asyncio.run(get_state(live_server.http, 3))
    assert st["n_gaps"] == 1 and st["gaps"][0]["n_packets"] == 2 and st["rejected_packets"] == 1
    rows = _stored(live_server.data_dir, 3)
    assert np.all(np.diff(rows[:, 0]) > 0) and len(rows) == 16
    np.testing.assert_allclose(rows[4:8, 0], 0.004 + np.arange(4) * 0.001)  # packet 1 before packet 2


def test_acks_are_coalesced_but_never_late(live_server):
    url = live_server.ws("/ws/sessions/8/ingest")
    frames = [P.hello_message(1000.0)] + [_pkt(k, k * 0.004) for k in range(200)]
    replies = asyncio.run(_raw_session(url, frames, until=lambda r: r["type"] == "ack" and r["seq"] == 199))
    acks = [r for r in replies if r["type"] == "ack"]
    assert acks[-1]["n_samples"] == 800 and len(acks) < 200  # fewer acks than packets, the last one sent


def test_protocol_errors_are_answered_not_ignored(live_server):
    url = live_server.ws("/ws/sessions/4/ingest")
    frames = [_pkt(0, 0.0), "not json", json.dumps({"type": "teleport"}), P.hello_message(100.0),
              json.dumps({"type": "samples", "seq": 0, "t": [0.0]})]
    replies = asyncio.run(_raw_session(url, frames, n_replies=5))
    codes = [r.get("code", r["type"]) for r in replies]
    assert codes == ["no_hello", "bad_message", "unknown_type", "welcome", "bad_samples"]


def test_restart_keeps_everything_and_gateway_resumes(tmp_path):
    from kneetrack.service.live.app import create_live_app

    rec = _rec(4000)
    half = rec.take(np.arange(2000))
    data = tmp_path / "data"
    with running(create_live_app(data)) as srv:
        r1 = asyncio.run(Gateway(half, srv.ws("/ws/sessions/5/ingest"), rate=0).run())
        port = srv.port
    assert r1.last_acked_seq == 99
    with running(create_live_app(data), port=port) as srv:  # a new process on the same data dir
        st = asyncio.run(get_state(srv.http, 5))
        assert st["n_samples"] == 2000 and st["last_seq"] == 99
        gw = Gateway(rec, srv.ws("/ws/sessions/5/ingest"), rate=0)
        gw.report.first_seq = 0  # the same gateway, still counting from 0: it resumes at 100
        r2 = asyncio.run(gw.run())
        assert r2.packets_sent == 100 and r2.last_acked_seq == 199
    np.testing.assert_array_equal(_stored(data, 5)[:, 0], rec.t_s)


def test_hello_mismatch_is_refused(live_server):
    url = live_server.ws("/ws/sessions/6/ingest")
    asyncio.run(Gateway(_rec(200), url, rate=0).run())
    replies = asyncio.run(_raw_session(url, [P.hello_message(500.0)], n_replies=1))
    assert replies[0]["code"] == "hello_mismatch" and replies[0]["fatal"]


def test_stream_cli_replays_a_file(live_server, tmp_path, capsys):
    from kneetrack.cli import main
    from kneetrack.io.native_csv import write_native_csv

    rec = _rec(1000)
    path = tmp_path / "rec.csv"
    write_native_csv(rec, path)
    url = live_server.ws("/ws/sessions/7/ingest")
    assert main(["stream", str(path), "--url", url, "--rate", "0", "--binary"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["server_n_samples"] == 1000 and summary["gaps"] == 0
    # the same file again: time is shifted to continue the session's stream
    assert main(["stream", str(path), "--url", url, "--rate", "0"]) == 0
    rows = _stored(live_server.data_dir, 7)
    assert len(rows) == 2000 and np.all(np.diff(rows[:, 0]) > 0)
    assert main(["stream", str(path), "--url", "http://x"]) == 1


def test_a_new_gateway_connection_replaces_the_old_one(live_server):
    from websockets.asyncio.client import connect

    url = live_server.ws("/ws/sessions/9/ingest")

    async def main():
        old = await connect(url)
        await old.send(P.hello_message(1000.0))
        json.loads(await old.recv())
        await old.send(_pkt(0, 0.0))
        assert json.loads(await old.recv())["seq"] == 0
        async with connect(url) as new:
            await new.send(P.hello_message(1000.0))
            welcome = json.loads(await new.recv())
            replaced = json.loads(await asyncio.wait_for(old.recv(), 5))
            await old.wait_closed()
            await new.send(_pkt(1, 0.004))
            ack = json.loads(await new.recv())
        return welcome, replaced, old.close_code, ack

    welcome, replaced, code, ack = asyncio.run(main())
    assert welcome["resume_from_seq"] == 1
    assert replaced["code"] == "replaced" and code == 4409
    assert ack["seq"] == 1 and ack["n_samples"] == 8


@pytest.mark.realdata
def test_stream_cli_replays_a_real_sensor_pair(live_server, shared_data, capsys):
    from kneetrack.cli import main

    d = shared_data / "real" / "gaittoolbox-S02-walk"
    if not d.is_dir():
        pytest.skip("the gaittoolbox S02 walking files are not in ../shared/data")
    thigh, shank = d / "S02-Trial-Walk-1-000_00B40C3C.txt", d / "S02-Trial-Walk-1-000_00B40C35.txt"
    url = live_server.ws("/ws/sessions/20/ingest")
    assert main(["stream", "--thigh", str(thigh), "--shank", str(shank), "--url", url, "--rate", "0",
                 "--drop-after", "100"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    rows = _stored(live_server.data_dir, 20)
    assert summary["reconnects"] == 1 and summary["server_n_samples"] == summary["samples"] == len(rows)
    assert np.all(np.diff(rows[:, 0]) > 0)
