"""The real gaittoolbox S02 walk (Xsens MTw on both legs, one Awinda clock, a Vicon reference for
both knees) uploaded through the service as four sensor files with its reference: each knee's
agreement equals that leg's pair uploaded to a session of one leg (the same pipeline). Skips where
../shared is absent (the data is not redistributable)."""

from __future__ import annotations

import pytest

from .conftest import wait_for

pytestmark = pytest.mark.realdata

THIGH = {"right": "00B40C3C", "left": "00B40C45"}
SHANK = {"right": "00B40C35", "left": "00B40BA5"}  # mid-shank sensors


@pytest.fixture(scope="module")
def walk(shared_data):
    folder = shared_data / "real" / "gaittoolbox-S02-walk"
    if not folder.is_dir():
        pytest.skip(f"{folder} is not present")
    return folder


def _post(client, sid, files: dict, **data):
    handles = {k: open(p, "rb") for k, p in files.items()}
    try:
        return client.post(f"/api/sessions/{sid}/recordings", data={"role": "trial", "motion": "walking", **data},
                           files={k: (p.name, handles[k], "text/plain") for k, p in files.items()})
    finally:
        for fh in handles.values():
            fh.close()


def _reference(client, rid, path):
    with open(path, "rb") as fh:
        r = client.post(f"/api/recordings/{rid}/reference", files={"file": (path.name, fh)})
    assert r.status_code == 200, r.text
    return r.json()


def test_real_walk_both_legs_through_the_service(client, walk):
    f = {leg: {seg: walk / f"S02-Trial-Walk-1-000_{(THIGH if seg == 'thigh' else SHANK)[leg]}.txt"
               for seg in ("thigh", "shank")} for leg in ("left", "right")}
    aid = client.post("/api/athletes", json={"name": "S02", "side": "both"}).json()["id"]
    both = client.post("/api/sessions", json={"athlete_id": aid, "date": "2026-03-01", "side": "both"}).json()["id"]
    rid = _post(client, both, {f"{leg}_{seg}": f[leg][seg] for leg in f for seg in f[leg]}).json()["id"]
    body = wait_for(client, rid, timeout_s=300)
    assert body["status"] == "done", body
    metrics = _reference(client, rid, walk / "reference.csv")
    sym = client.get(f"/api/recordings/{rid}/symmetry").json()
    assert sym["symmetry"]["overall"]["n_pairs"] >= 3
    for leg in ("left", "right"):
        one = client.post("/api/sessions", json={"athlete_id": aid, "date": "2026-03-02", "side": leg}).json()["id"]
        one_id = _post(client, one, f[leg]).json()["id"]
        assert wait_for(client, one_id, timeout_s=300)["status"] == "done"
        one_ref = _reference(client, one_id, walk / "reference.csv")
        print(f"{leg}: both legs RMSE {metrics[leg]['rmse_deg']:.2f} r {metrics[leg]['pearson_r']:.3f}; "
              f"one leg RMSE {one_ref['rmse_deg']:.2f} r {one_ref['pearson_r']:.3f}")
        assert metrics[leg]["column"] == f"knee_flexion_{leg}_deg"
        assert sym["legs"][leg]["reference"]["rmse_deg"] == pytest.approx(metrics[leg]["rmse_deg"])
        assert metrics[leg]["rmse_deg"] == pytest.approx(one_ref["rmse_deg"], abs=0.05)
        assert metrics[leg]["pearson_r"] == pytest.approx(one_ref["pearson_r"], abs=0.002)
