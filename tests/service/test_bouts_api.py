"""Bouts through the API: a continuous treadmill session labelled only "live" is analysed by its
bouts, its running counts as running on Progress, and a coach's corrections (relabel, split,
merge, trim) change the statistics, are stored beside the result and survive reprocessing."""

from __future__ import annotations

import pytest

from kneetrack.bouts import Span
from kneetrack.io.native_csv import write_native_csv
from kneetrack.service.processing import label_warnings
from kneetrack.simulate.treadmill import simulate_treadmill_session

from .conftest import new_session, upload, wait_for


@pytest.fixture(scope="module")
def treadmill_file(tmp_path_factory):
    trial, truth = simulate_treadmill_session(seed=2, parts=(("walking", 14.0), ("running", 14.0), ("squats", 12.0)),
                                              pauses_s=(3.0, 3.0, 3.0))
    path = tmp_path_factory.mktemp("bouts") / "treadmill.csv"
    write_native_csv(trial.recording, path)
    return path, truth


def _processed(client, treadmill_file, motion="live"):
    sid = new_session(client)
    rid = upload(client, sid, treadmill_file[0], "continuous", motion=motion).json()["id"]
    assert wait_for(client, rid, timeout_s=120)["status"] == "done"
    return sid, rid


def test_a_live_session_is_analysed_by_its_bouts_and_counts_on_progress(client, treadmill_file):
    sid, rid = _processed(client, treadmill_file)
    body = client.get(f"/api/recordings/{rid}/bouts").json()
    truth = treadmill_file[1]
    assert [b["activity"] for b in body["bouts"]] == [b.activity for b in truth]
    walk = next(b for b in body["bouts"] if b["activity"] == "walking")
    for key in ("index", "activity", "t_start_s", "t_end_s", "duration_s", "cycle_kind", "n_cycles",
                "cadence_steps_per_min", "peak_stance_flexion_deg", "peak_swing_flexion_deg", "range_of_motion_deg",
                "peak_flexion_deg", "source", "items", "cycle"):
        assert key in walk
    assert walk["cycle_kind"] == "stride" and walk["n_cycles"] == len(walk["items"]) >= 8
    assert "curves_deg" not in walk["cycle"] and len(walk["cycle"]["mean_deg"]) == 101
    assert set(body["pooled"]) == {"standing", "other", "walking", "running", "squats"}
    strides = client.get(f"/api/recordings/{rid}/strides").json()
    assert strides["kind"] == "bouts"  # strides and repetitions: never one mixed cycle
    assert strides["activity"] in ("walking", "running")
    assert len(strides["items"]) == sum(b["n_cycles"] for b in body["bouts"])
    athlete = client.get(f"/api/sessions/{sid}").json()["athlete_id"]
    run = next(b for b in body["bouts"] if b["activity"] == "running")
    prog = client.get(f"/api/athletes/{athlete}/progress", params={"motion": "running",
                                                                    "metric": "peak_swing_flexion_deg"}).json()
    assert [p["recording_id"] for p in prog["points"]] == [rid] and prog["points"][0]["n"] == run["n_cycles"]
    assert prog["points"][0]["mean"] == pytest.approx(run["peak_swing_flexion_deg"])
    pooled = client.get(f"/api/sessions/{sid}/bouts").json()["pooled"]
    assert pooled["running"]["n_cycles"] == run["n_cycles"] and pooled["running"]["recordings"] == [rid]
    assert pooled["walking"]["cycle"]["mean_deg"] == pytest.approx(body["pooled"]["walking"]["cycle"]["mean_deg"])
    sq = client.get(f"/api/athletes/{athlete}/progress", params={"motion": "squats", "metric": "peak_flexion_deg"})
    assert sq.json()["points"][0]["n"] == next(b for b in body["bouts"] if b["activity"] == "squats")["n_cycles"]


def test_corrections_change_the_statistics_and_survive_reprocessing(client, treadmill_file):
    _, rid = _processed(client, treadmill_file)
    url = f"/api/recordings/{rid}/bouts/corrections"
    bouts = client.get(f"/api/recordings/{rid}/bouts").json()["bouts"]
    k = next(b["index"] for b in bouts if b["activity"] == "walking")
    walk = bouts[k]
    r = client.post(url, json={"op": "relabel", "bout_index": k, "activity": "running", "pace": "jogging"})
    assert r.status_code == 200, r.text
    assert r.json()["bouts"][k]["activity"] == "running" and r.json()["bouts"][k]["source"] == "coach"
    assert r.json()["pooled"]["running"]["n_bouts"] == 2 and "walking" not in r.json()["pooled"]
    mid = 0.5 * (walk["t_start_s"] + walk["t_end_s"])
    r = client.post(url, json={"op": "split", "t_s": mid})
    split = r.json()["bouts"]
    assert split[k]["t_end_s"] == pytest.approx(mid) and split[k + 1]["t_start_s"] == pytest.approx(mid)
    assert split[k]["n_cycles"] + split[k + 1]["n_cycles"] in range(walk["n_cycles"] - 2, walk["n_cycles"] + 1)
    r = client.post(url, json={"op": "merge", "bout_index": k})
    assert len(r.json()["bouts"]) == len(bouts) and r.json()["bouts"][k]["n_cycles"] == walk["n_cycles"]
    r = client.post(url, json={"op": "trim", "t_start_s": 5.0, "t_end_s": bouts[-1]["t_end_s"] - 1.0})
    assert r.json()["bouts"][0]["t_start_s"] == 5.0
    assert r.json()["corrections"]["trim"] == {"t_start_s": 5.0, "t_end_s": bouts[-1]["t_end_s"] - 1.0}

    bad = client.post(url, json={"op": "split", "t_s": walk["t_start_s"] + 0.1})
    assert bad.status_code == 422 and "at least 0.5 s" in bad.json()["detail"]
    assert client.post(url, json={"op": "relabel", "bout_index": 99, "activity": "walking"}).status_code == 422

    assert client.post(f"/api/recordings/{rid}/reprocess", json={}).status_code == 202
    assert wait_for(client, rid, timeout_s=120)["status"] == "done"
    again = client.get(f"/api/recordings/{rid}/bouts").json()
    assert again["bouts"][k]["activity"] == "running" and again["bouts"][k]["source"] == "coach"
    assert again["bouts"][0]["t_start_s"] == 5.0
    r = client.post(url, json={"op": "reset"})
    assert r.json()["bouts"][k]["activity"] == "walking" and r.json()["corrections"] == {"trim": None, "edits": []}


def test_the_raw_file_is_never_changed(client, treadmill_file, tmp_path):
    _, rid = _processed(client, treadmill_file)
    before = client.get(f"/api/recordings/{rid}/files/0").content
    client.post(f"/api/recordings/{rid}/bouts/corrections", json={"op": "relabel", "bout_index": 0, "activity": "other"})
    assert client.get(f"/api/recordings/{rid}/files/0").content == before == treadmill_file[0].read_bytes()


def test_a_label_the_bouts_do_not_show_is_named_in_a_warning():
    spans = [Span("standing", 0, 5), Span("walking", 5, 30), Span("standing", 30, 32)]
    (w,) = label_warnings("squats", "squats", spans)
    assert "Labelled “squats”" in w and "walking (25 s)" in w
    assert label_warnings("walk", "gait", spans) == []
    assert label_warnings("live", "auto", spans) == []
    assert label_warnings("jumps", "jumps", [Span("standing", 0, 5)]) == []  # nothing moved: nothing to say
