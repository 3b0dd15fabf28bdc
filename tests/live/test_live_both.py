"""Both knees live over a real server: a simulated bilateral athlete with a limp (kneetrack.simulate)
streams four sensors; still once -> AA left -> AA right -> review -> accept -> live -> stop. Both legs'
live angles against the truth, the symmetry finds the limp, the stored recording is a native
bilateral CSV with every sample; a one-leg hello to a both-knees session is refused."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from kneetrack.bilateral import LEGS
from kneetrack.io.bilateral import is_bilateral_csv, read_bilateral_csv
from kneetrack.service.live import protocol as P
from kneetrack.service.live.gateway import Gateway, StreamRefused

from .conftest import ViewerLog, get_state, post_phase, press, wait_phase
from .synth import continuous_session, limping_stream

RATE_HZ = 200.0
LIMP_DEG = 15.0


async def _stream(srv, sid, rec, **kw):
    return await Gateway(rec, srv.ws(f"/ws/sessions/{sid}/ingest"), rate=0, **kw).run()


@pytest.fixture(scope="module")
def limping_athlete():
    return limping_stream(RATE_HZ, LIMP_DEG)


def test_both_knees_live_session(live_server, limping_athlete):
    rec, spans, truth = limping_athlete
    sid = 31
    srv = live_server
    aa0, aa1 = spans["aa"]
    aa_mid = 0.5 * (aa0 + aa1)  # the left leg's AA, then the right's
    live_from = spans["walking"][0]

    async def main():
        async with ViewerLog(srv.ws(f"/ws/sessions/{sid}/live")) as v:
            await _stream(srv, sid, rec.slice_time(0.0, aa0), once_connected=press(srv.http, sid, "still"))
            st = await wait_phase(srv.http, sid, "still_done")
            assert st["side"] == "both" and st["aa_leg"] == "left"
            await _stream(srv, sid, rec.slice_time(aa0, aa_mid), binary=True, once_connected=press(srv.http, sid, "aa"))
            st = await wait_phase(srv.http, sid, "still_done")
            assert st["aa_leg"] == "right" and "right" in st["message"].lower()
            await _stream(srv, sid, rec.slice_time(aa_mid, live_from), once_connected=press(srv.http, sid, "aa"))
            await wait_phase(srv.http, sid, "review")
            assert (await post_phase(srv.http, sid, "accept")).status_code == 200
            assert (await post_phase(srv.http, sid, "live")).json()["phase"] == "live"
            await _stream(srv, sid, rec.slice_time(live_from, 1e9), binary=True)
            t_end = float(rec.t_s[-1])
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - t_end) < 1e-6)
            stop = await post_phase(srv.http, sid, "stop")
            assert stop.status_code == 200 and stop.json()["phase"] == "stopped", stop.text
            return v, await get_state(srv.http, sid)

    v, state = asyncio.run(main())
    # the wizard named each leg's AA
    aa_msgs = [m for m in v.of("calibration") if m.get("stage") == "aa" and m.get("amplitude_deg") is not None]
    assert {m["leg"] for m in aa_msgs} == {"left", "right"}
    prompts = [m["message"] for m in v.of("phase") if m["phase"] == "aa"]
    assert any("Left leg" in p for p in prompts) and any("Right leg" in p for p in prompts)
    assert set(state["calibration"]["quality"]) == {"left", "right"}

    # both legs' angles, every live sample once, close to the truth
    live = [m for m in v.of("angle") if not m.get("history")]
    t = np.concatenate([m["t"] for m in live])
    live_t = rec.t_s[rec.t_s >= live_from]
    np.testing.assert_array_equal(t, np.round(live_t, 6))
    settle = live_t >= live_from + 2.0  # the filters' first seconds of gait
    for leg in LEGS:
        deg = np.concatenate([m[f"knee_flexion_{leg}_deg"] for m in live])
        err = deg - truth[leg][rec.t_s >= live_from]
        rmse = float(np.sqrt(np.mean(err[settle] ** 2)))
        assert rmse < 1.5, (leg, rmse)  # measured 0.31 (left) and 0.17 deg (right)

    # strides per leg, and the symmetry sees the limp (left swing peak 15 deg lower)
    strides = v.of("stride")
    assert {s["leg"] for s in strides} == {"left", "right"}
    sym = v.of("symmetry")
    assert sym, "no symmetry message"
    swing = sym[-1]["metrics"]["peak_swing_flexion_deg"]
    assert abs(swing["difference"] - LIMP_DEG) < 3.0  # measured 15.2 deg
    assert swing["si_pct"] > 10 and swing["flagged"] and "peak_swing_flexion_deg" in sym[-1]["flagged"]
    assert abs(sym[-1]["metrics"]["stride_time_s"]["si_pct"]) < 10

    # the stored recording: a native bilateral CSV with every sample of the stream
    path = srv.data_dir / "live" / f"session-{sid}" / "live-000.csv"
    assert is_bilateral_csv(path)
    stored = read_bilateral_csv(path)
    np.testing.assert_allclose(stored.t_s, rec.t_s, atol=1e-6)
    for leg in LEGS:
        np.testing.assert_allclose(stored.leg(leg).shank_gyr_rad_s, rec.leg(leg).shank_gyr_rad_s, atol=1e-5)
        np.testing.assert_allclose(stored.leg(leg).thigh_acc_m_s2, rec.leg(leg).thigh_acc_m_s2, atol=1e-4)


def test_one_leg_hello_to_a_both_session_is_refused(live_server):
    sid = 32
    both, _ = continuous_session(rate_hz=100.0, motion_s=1.0)

    async def main():
        from kneetrack.bilateral import BilateralRecording as BR

        legs = {f"{leg}_{seg}": (both.acc(seg), both.gyr(seg)) for leg in LEGS for seg in ("thigh", "shank")}
        await _stream(live_server, sid, BR.from_arrays(both.t_s[:50], {k: (a[:50], g[:50]) for k, (a, g) in legs.items()}))
        with pytest.raises(StreamRefused) as exc:
            await _stream(live_server, sid, both.slice_time(both.t_s[60], both.t_s[-1]))
        return exc.value

    err = asyncio.run(main())
    assert err.code == "hello_mismatch" and "four" in str(err)


def test_hello_sensors_parse_and_check():
    hello = P.parse_hello({"sample_rate_hz": 100, "sensors": list(reversed(P.BILATERAL_SENSORS))})
    assert hello.bilateral and hello.side == "both" and hello.n_channels == 24
    with pytest.raises(P.ProtocolError, match="four sensors"):
        P.parse_hello({"sample_rate_hz": 100, "side": "both", "sensors": ["thigh", "shank"]})
    with pytest.raises(P.ProtocolError, match="both knees"):
        P.parse_hello({"sample_rate_hz": 100, "side": "left", "sensors": list(P.BILATERAL_SENSORS)})
    one = P.parse_hello({"sample_rate_hz": 100})
    with pytest.raises(P.ProtocolError, match="four sensors") as exc:
        one.check_continues(None, db_side="both", has_samples=False)
    assert exc.value.code == "hello_mismatch"
    with pytest.raises(P.ProtocolError, match="both knees"):
        hello.check_continues(None, db_side="right", has_samples=False)
    # JSON and binary frames of both knees carry the same values; the binary is 16 + 104 n bytes
    t = np.array([1.0, 1.01])
    values = np.arange(48, dtype=float).reshape(2, 24) / 7
    js = P.parse_ingest_text(P.encode_samples_json(3, t, values), hello)
    frame = P.encode_binary_samples(3, t, values)
    assert len(frame) == 16 + 104 * 2
    bi = P.parse_binary_samples(frame, hello)
    np.testing.assert_allclose(js.values, values)
    np.testing.assert_allclose(bi.values, values, rtol=1e-6)
    assert js.rows.shape == (2, 25)
    with pytest.raises(P.ProtocolError, match="24 values"):  # a one-leg frame on a both-knees stream
        P.parse_binary_samples(P.encode_binary_samples(3, t, values[:, :12]), hello)


def test_both_knees_rows_known_answers():
    """A 25-column row is t, the left leg's 12 values, the right's (the bilateral CSV's order); each leg's
    cut is that leg's one-leg row; interval means are moved column by column, the same for both layouts."""
    from kneetrack.columns import BILATERAL_COLUMNS, NATIVE_COLUMNS
    from kneetrack.io.timing import INTERVAL_MEAN
    from kneetrack.service.live.legs import leg_rows, rows_to_bilateral
    from kneetrack.service.live.rows import at_time_stamps

    rng = np.random.default_rng(1)
    rows = np.column_stack([np.arange(50) / 100.0, rng.normal(size=(50, 24))])
    for k, name in enumerate(BILATERAL_COLUMNS[1:], start=1):
        leg, rest = name.split("_", 1)
        assert leg_rows(rows, leg)[:, NATIVE_COLUMNS.index(rest)].tolist() == rows[:, k].tolist()
    rec = rows_to_bilateral(rows)
    np.testing.assert_array_equal(rec.right.shank_gyr_rad_s, rows[:, 22:25])
    np.testing.assert_array_equal(rec.left.thigh_acc_m_s2, rows[:, 1:4])
    moved = at_time_stamps(rows, INTERVAL_MEAN, 100.0)
    assert not np.allclose(moved[:, 13:], rows[:, 13:])  # the right leg's values are moved too
    for leg in LEGS:
        np.testing.assert_allclose(leg_rows(moved, leg), at_time_stamps(leg_rows(rows, leg), INTERVAL_MEAN, 100.0))


def test_stream_cli_side_both_replays_a_bilateral_csv(live_server, tmp_path, capsys):
    """`kneetrack stream FILE --side both`: a native bilateral CSV into a both-knees session, stored
    exactly; without --side both the file is refused with the line that says so."""
    import json

    from kneetrack.cli import main
    from kneetrack.io.bilateral import write_bilateral_csv
    from kneetrack.service.live.store import StreamStore
    from kneetrack.simulate.bilateral import simulate_bilateral_trial

    rec = simulate_bilateral_trial("walking", 2.0, 200.0, seed=2).recording
    path = tmp_path / "both.csv"
    write_bilateral_csv(rec, path)
    url = live_server.ws("/ws/sessions/33/ingest")
    assert main(["stream", str(path), "--side", "both", "--url", url, "--rate", "0", "--binary"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["server_n_samples"] == len(rec) and summary["gaps"] == 0
    rows = StreamStore(live_server.data_dir / "live" / "session-33").read_rows()
    assert rows.shape == (len(rec), 25)
    np.testing.assert_allclose(rows[:, 0], rec.t_s)
    np.testing.assert_allclose(rows[:, 13:16], rec.right.thigh_acc_m_s2, rtol=1e-6, atol=1e-5)  # float32 frames
    assert main(["stream", str(path), "--url", url, "--rate", "0"]) != 0
    assert "--side both" in capsys.readouterr().err


def test_both_knees_calibrated_from_the_motion(live_server):
    """No still/AA: `motion` calibrates each leg from the walk and goes live with both knees' angles
    from the request on."""
    from kneetrack.simulate.bilateral import simulate_bilateral_trial

    trial = simulate_bilateral_trial("walking", 25.0, RATE_HZ, seed=6)
    rec, sid = trial.recording, 34

    async def main():
        async with ViewerLog(live_server.ws(f"/ws/sessions/{sid}/live")) as v:
            await _stream(live_server, sid, rec, once_connected=press(live_server.http, sid, "motion"))
            st = await wait_phase(live_server.http, sid, "live")
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - float(rec.t_s[-1])) < 1e-6)
            return v, st

    v, st = asyncio.run(main())
    assert st["calibration"]["status"] == "accepted" and set(st["calibration"]["quality"]) == {"left", "right"}
    motion = [m for m in v.of("calibration") if m.get("stage") == "motion"]
    assert motion and {m["leg"] for m in motion} <= {"left", "right"}
    live = [m for m in v.of("angle") if not m.get("history")]
    t = np.concatenate([m["t"] for m in live])
    np.testing.assert_array_equal(t, np.round(rec.t_s, 6))  # from the request on: every sample
    late = rec.t_s >= 10.0  # once the fit has settled
    for leg in LEGS:
        deg = np.concatenate([m[f"knee_flexion_{leg}_deg"] for m in live])
        rmse = float(np.sqrt(np.mean((deg - trial.knee_flexion_deg[leg])[late] ** 2)))
        assert rmse < 1.5, (leg, rmse)  # measured 0.13 (left), 0.28 deg (right)


def test_store_keeps_both_knees_rows_across_a_reopen(tmp_path):
    """25-column records (KTR2) are read back as they were, after a reopen too; a torn last one is cut off."""
    from kneetrack.service.live.store import StreamStore

    rows = np.column_stack([np.arange(30) / 100.0, np.arange(30 * 24, dtype=float).reshape(30, 24)])
    store = StreamStore(tmp_path)
    store.append(0, rows[:20, 0], rows[:20, 1:])
    store.append(1, rows[20:, 0], rows[20:, 1:])
    store.close()
    import struct

    with open(tmp_path / "stream.bin", "ab") as fh:  # a write of 5 rows cut short by a crash
        fh.write(struct.pack("<4sQII", b"KTR2", 2, 5, 0) + b"\x00" * 100)
    again = StreamStore(tmp_path)
    assert again.n_samples == 30 and again.last_seq == 1
    np.testing.assert_array_equal(again.read_rows(), rows)
    np.testing.assert_array_equal(again.read_rows(25), rows[25:])


def test_both_knees_page_opened_late_and_a_server_restart(tmp_path):
    """A viewer opening mid-stream gets both knees' last seconds, each leg's strides and the last
    symmetry; after a server restart in live the session rebuilds both estimators and goes on."""
    from kneetrack.service.live.app import create_live_app
    from kneetrack.simulate.bilateral import simulate_bilateral_trial

    from .conftest import running

    trial = simulate_bilateral_trial("walking", 24.0, RATE_HZ, seed=6)
    rec, sid, data = trial.recording, 35, tmp_path / "data"
    split = 12.0

    async def first(srv):
        # the calibration from the motion is tried about once a second of device time, in a thread: a
        # replay at full speed outruns it by a number of attempts that depends on the machine, so the
        # stream goes on in 2 s pieces until the session is live (what is tested here is the restart)
        nonlocal split
        await _stream(srv, sid, rec.slice_time(0.0, split), once_connected=press(srv.http, sid, "motion"))
        while (await get_state(srv.http, sid))["phase"] != "live":
            assert split < 20.0, "the calibration from the motion did not go live within 20 s of walking"
            await asyncio.sleep(0.5)
            if (await get_state(srv.http, sid))["phase"] == "live":
                break
            await _stream(srv, sid, rec.slice_time(split, split + 2.0))
            split += 2.0
        async with ViewerLog(srv.ws(f"/ws/sessions/{sid}/live")) as late:
            await late.wait_for(lambda m: m["type"] == "symmetry")
            return late

    async def second(srv):
        async with ViewerLog(srv.ws(f"/ws/sessions/{sid}/live")) as v:
            assert (await get_state(srv.http, sid))["phase"] == "live"
            await _stream(srv, sid, rec.slice_time(split, 1e9))
            await v.wait_for(lambda m: m["type"] == "angle" and abs(m["t"][-1] - float(rec.t_s[-1])) < 1e-6)
            assert (await post_phase(srv.http, sid, "stop")).json()["phase"] == "stopped"
            return v

    with running(create_live_app(data)) as srv:
        late = asyncio.run(first(srv))
        port = srv.port
    hist = late.of("angle")[0]
    assert hist["history"] and len(hist["knee_flexion_left_deg"]) == len(hist["t"]) == len(hist["knee_flexion_right_deg"])
    assert hist["t"][-1] - hist["t"][0] == pytest.approx(10.0, abs=0.05)
    assert {s["leg"] for s in late.of("stride")} == {"left", "right"}
    with running(create_live_app(data), port=port) as srv:
        v = asyncio.run(second(srv))
    live = [m for m in v.of("angle") if not m.get("history")]
    t = np.concatenate([m["t"] for m in live])
    after = rec.t_s[rec.t_s >= split]
    np.testing.assert_array_equal(t, np.round(after, 6))  # only the new packets' angles
    for leg in LEGS:
        deg = np.concatenate([m[f"knee_flexion_{leg}_deg"] for m in live])
        rmse = float(np.sqrt(np.mean((deg - trial.knee_flexion_deg[leg][rec.t_s >= split]) ** 2)))
        assert rmse < 1.5, (leg, rmse)
    stored = read_bilateral_csv(data / "live" / f"session-{sid}" / "live-000.csv")
    np.testing.assert_allclose(stored.t_s, rec.t_s, atol=1e-6)
