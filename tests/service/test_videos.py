"""Videos of a recording: the upload (streamed, type checked by content, size bounded, nothing
lost), the bytes served with HTTP range requests, access by club, the offset, the impact to
synchronise on (a simulated landing with a known contact time), and deletion with the recording."""

from __future__ import annotations

import hashlib
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from kneetrack.service.models import Video

from .conftest import new_session, upload

FPS = 30
# a minimal ISO base media header (ftyp isom) and padding: a valid type, no readable track
FAKE_MP4 = b"\x00\x00\x00\x18ftypisom\x00\x00\x02\x00isomiso2" + bytes(range(256)) * 40


@pytest.fixture(scope="module")
def jumps(tmp_path_factory):
    """A simulated jumps trial at 200 Hz (its native CSV and its true landing times)."""
    from kneetrack.simulate import simulate_trial

    from . import synth

    trial = simulate_trial("jumps", 14.0, sampling_rate_hz=200.0, seed=3)
    path = synth.write(trial.recording, tmp_path_factory.mktemp("jumps") / "jumps.csv")
    return path, [float(t) for t in trial.events["landing_s"]]


@pytest.fixture(scope="module")
def webm(tmp_path_factory) -> Path:
    """A 4 s, 30 fps VP8 WebM made by ffmpeg now (skips without ffmpeg)."""
    if shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg is not installed (apt-get install ffmpeg; .ci/run installs it)")
    out = tmp_path_factory.mktemp("video") / "clip.webm"
    subprocess.run(["ffmpeg", "-hide_banner", "-loglevel", "error", "-f", "lavfi", "-i",
                    f"testsrc2=size=160x120:rate={FPS}", "-t", "4", "-c:v", "libvpx", "-b:v", "200k", str(out)],
                   check=True, timeout=120)
    return out


def _recording(client, jumps) -> int:
    sid = new_session(client)
    r = upload(client, sid, jumps[0], "trial", "jumps")
    assert r.status_code in (201, 202), r.text
    return r.json()["id"]


def _post_video(client, rid: int, name: str, data: bytes, ctype: str = "video/webm"):
    return client.post(f"/api/recordings/{rid}/videos", files={"file": (name, data, ctype)})


def _data_dir(client) -> Path:
    return Path(client.app.state.settings.data_dir)


def _incoming_empty(client) -> bool:
    incoming = _data_dir(client) / "incoming"
    return not incoming.exists() or not any(incoming.iterdir())


# ------------------------------------------------------------------ upload
def test_upload_stores_the_bytes_as_received_and_reads_the_frame_rate(client, jumps, webm):
    rid = _recording(client, jumps)
    data = webm.read_bytes()
    r = _post_video(client, rid, "phone clip.webm", data)
    assert r.status_code == 201, r.text
    v = r.json()
    assert v["recording_id"] == rid and v["container"] == "webm" and v["media_type"] == "video/webm"
    assert v["size_bytes"] == len(data) and v["sha256"] == hashlib.sha256(data).hexdigest()
    assert v["frame_rate_hz"] == pytest.approx(FPS, abs=1e-3)
    assert v["duration_s"] == pytest.approx(4.0, abs=0.05)
    assert (v["width_px"], v["height_px"]) == (160, 120)
    assert v["offset_s"] == 0.0 and v["synced_at"] is None and v["uploaded_by"] == "coach-a"
    assert client.get(v["content_url"]).content == data
    assert [x["id"] for x in client.get(f"/api/recordings/{rid}/videos").json()] == [v["id"]]
    assert _incoming_empty(client)


def test_a_file_that_is_not_a_video_is_refused_by_its_content_and_nothing_is_kept(client, jumps, webm):
    rid = _recording(client, jumps)
    kept = _post_video(client, rid, "first.webm", webm.read_bytes()).json()
    for name, data in (("jumps.mp4", jumps[0].read_bytes()),  # a CSV named .mp4, sent as video/mp4
                       ("photo.mp4", b"\x00\x00\x00\x18ftypheic" + bytes(64)),
                       ("clip.mkv", b"\x1a\x45\xdf\xa3\x9f\x42\x86\x81\x01\x42\x82\x88matroska" + bytes(64))):
        r = _post_video(client, rid, name, data, "video/mp4")
        assert r.status_code == 415, r.text
        assert name in r.json()["detail"] and ("MP4" in r.json()["detail"])
    assert _post_video(client, rid, "empty.webm", b"").status_code == 400
    assert [x["id"] for x in client.get(f"/api/recordings/{rid}/videos").json()] == [kept["id"]]
    files = sorted(p.name for p in (_data_dir(client) / "recordings" / str(rid) / "video").iterdir())
    assert files == [f"{kept['id']}__first.webm"]
    assert _incoming_empty(client)
    assert client.get(kept["content_url"]).content == webm.read_bytes()  # the stored one is untouched


def test_a_video_whose_headers_give_no_frame_rate_is_kept(client, jumps):
    rid = _recording(client, jumps)
    r = _post_video(client, rid, "clip.mp4", FAKE_MP4, "video/mp4")
    assert r.status_code == 201, r.text
    assert r.json()["container"] == "mp4" and r.json()["frame_rate_hz"] is None
    assert client.get(r.json()["content_url"]).content == FAKE_MP4


@pytest.mark.parametrize("chunked", [False, True])
def test_the_size_limit_refuses_a_larger_video_and_keeps_nothing(settings_factory, jumps, chunked):
    from fastapi.testclient import TestClient

    from kneetrack.service.app import create_app

    from .conftest import signed_in

    with TestClient(create_app(settings_factory(max_video_mb=0.05, max_upload_mb=100))) as anon:
        client = signed_in(TestClient(anon.app))
        rid = _recording(client, jumps)
        small = FAKE_MP4[:20_000]
        assert _post_video(client, rid, "small.mp4", small, "video/mp4").status_code == 201
        big = FAKE_MP4 * 10  # 100 kB > 50 kB
        if chunked:  # no Content-Length: the limit is enforced while the body streams in
            boundary = "videoboundary"
            head = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"big.mp4\"\r\n"
                    "Content-Type: video/mp4\r\n\r\n").encode()

            def body():
                yield head
                for i in range(0, len(big), 8192):
                    yield big[i:i + 8192]
                yield f"\r\n--{boundary}--\r\n".encode()

            r = client.post(f"/api/recordings/{rid}/videos", content=body(),
                            headers={"Content-Type": f"multipart/form-data; boundary={boundary}"})
        else:
            r = _post_video(client, rid, "big.mp4", big, "video/mp4")
        assert r.status_code == 413, r.text
        assert "video" in r.json()["detail"] and "0.05 MB" in r.json()["detail"]
        assert [v["name"] for v in client.get(f"/api/recordings/{rid}/videos").json()] == ["small.mp4"]
        assert _incoming_empty(client)


# ------------------------------------------------------------------ range requests
def test_range_requests(client, jumps, webm):
    rid = _recording(client, jumps)
    data = webm.read_bytes()
    n = len(data)
    url = _post_video(client, rid, "clip.webm", data).json()["content_url"]
    whole = client.get(url)
    assert whole.status_code == 200 and whole.headers["accept-ranges"] == "bytes"
    assert whole.headers["content-type"] == "video/webm" and whole.headers["content-length"] == str(n)
    assert whole.headers["content-disposition"].startswith("inline")
    cases = {"bytes=0-99": (0, 99), "bytes=0-": (0, n - 1), f"bytes={n - 10}-{n - 1}": (n - 10, n - 1),
             "bytes=-25": (n - 25, n - 1), "bytes=1000-1499": (1000, 1499), f"bytes={n - 5}-{n + 100}": (n - 5, n - 1)}
    for header, (first, last) in cases.items():
        r = client.get(url, headers={"Range": header})
        assert r.status_code == 206, (header, r.status_code)
        assert r.headers["content-range"] == f"bytes {first}-{last}/{n}", header
        assert r.headers["content-length"] == str(last - first + 1) and r.content == data[first:last + 1], header
    for header in (f"bytes={n}-", f"bytes={n + 10}-{n + 20}"):
        r = client.get(url, headers={"Range": header})
        assert r.status_code == 416, header
        assert r.headers["content-range"] == f"bytes */{n}"


# ------------------------------------------------------------------ access, offset
def test_another_club_sees_nothing_and_an_athlete_only_reads(client, coach_b_client, anon_client, jumps):
    rid = _recording(client, jumps)
    v = _post_video(client, rid, "clip.mp4", FAKE_MP4, "video/mp4").json()
    for path in (f"/api/videos/{v['id']}", v["content_url"], f"/api/recordings/{rid}/videos"):
        assert coach_b_client.get(path).status_code == 404, path
        assert anon_client.get(path).status_code == 401, path
    assert coach_b_client.patch(f"/api/videos/{v['id']}", json={"offset_s": 1.0}).status_code == 404
    assert _post_video(coach_b_client, rid, "x.mp4", FAKE_MP4).status_code == 404
    assert coach_b_client.delete(f"/api/videos/{v['id']}").status_code == 404


def test_the_athlete_reads_their_video_but_cannot_change_it(client, athlete_client, jumps):
    sid = client.post("/api/sessions", json={"athlete_id": athlete_client.athlete_id, "date": "2026-03-02"}).json()["id"]
    rid = upload(client, sid, jumps[0], "trial", "jumps").json()["id"]
    v = _post_video(client, rid, "clip.mp4", FAKE_MP4, "video/mp4").json()
    r = athlete_client.get(v["content_url"], headers={"Range": "bytes=0-9"})
    assert r.status_code == 206 and r.content == FAKE_MP4[:10]
    assert athlete_client.patch(f"/api/videos/{v['id']}", json={"offset_s": 2.0}).status_code == 403
    assert _post_video(athlete_client, rid, "mine.mp4", FAKE_MP4).status_code == 403
    assert athlete_client.delete(f"/api/videos/{v['id']}").status_code == 403


def test_the_offset_is_saved(client, jumps):
    rid = _recording(client, jumps)
    vid = _post_video(client, rid, "clip.mp4", FAKE_MP4, "video/mp4").json()["id"]
    r = client.patch(f"/api/videos/{vid}", json={"offset_s": -1.2345, "frame_rate_hz": 59.94})
    assert r.status_code == 200, r.text
    assert r.json()["offset_s"] == -1.2345 and r.json()["frame_rate_hz"] == 59.94 and r.json()["synced_at"]
    assert client.get(f"/api/videos/{vid}").json()["offset_s"] == -1.2345
    assert client.patch(f"/api/videos/{vid}", json={"offset_s": "soon"}).status_code == 422
    assert client.patch(f"/api/videos/{vid}", json={"frame_rate_hz": 0}).status_code == 422
    assert client.patch(f"/api/videos/{vid}", json={"offset": 1}).status_code == 422


# ------------------------------------------------------------------ synchronisation
def test_the_suggested_event_is_the_simulated_landing(client, jumps):
    rid = _recording(client, jumps)
    vid = _post_video(client, rid, "clip.mp4", FAKE_MP4, "video/mp4").json()["id"]
    client.patch(f"/api/videos/{vid}", json={"offset_s": 0.75})
    r = client.get(f"/api/videos/{vid}/sync")
    assert r.status_code == 200, r.text
    s = r.json()
    landings = np.array(jumps[1])
    assert np.min(np.abs(landings - s["event_t_s"])) < 0.005  # within one sample at 200 Hz
    assert s["video_t_s"] == pytest.approx(s["event_t_s"] + 0.75) and s["offset_s"] == 0.75
    found = [i["contact_t_s"] for i in s["impacts"] if i["landing"]]
    assert len(found) == len(landings)
    assert np.max(np.abs(np.sort(found) - landings)) < 0.005
    assert client.get(f"/api/videos/{vid}/sync").json() == s  # the cached answer is the same


def test_a_recording_without_an_impact_says_so(client):
    from kneetrack.simulate import simulate_trial

    from . import synth

    sid = new_session(client)
    path = synth.write(simulate_trial("walking", 8.0, sampling_rate_hz=100.0, seed=2).recording,
                       _data_dir(client).parent / "walk.csv")
    rid = upload(client, sid, path, "trial", "walking").json()["id"]
    vid = _post_video(client, rid, "clip.mp4", FAKE_MP4, "video/mp4").json()["id"]
    r = client.get(f"/api/videos/{vid}/sync")
    assert r.status_code == 404 and "stomp" in r.json()["detail"]


# ------------------------------------------------------------------ deletion
def test_deleting_the_video_the_recording_or_the_athlete_removes_the_file(client, jumps):
    rid = _recording(client, jumps)
    ids = [_post_video(client, rid, f"c{i}.mp4", FAKE_MP4, "video/mp4").json()["id"] for i in range(2)]
    folder = _data_dir(client) / "recordings" / str(rid) / "video"
    assert client.delete(f"/api/videos/{ids[0]}").status_code == 204
    assert client.get(f"/api/videos/{ids[0]}").status_code == 404
    assert [p.name for p in folder.iterdir()] == [f"{ids[1]}__c1.mp4"]
    assert client.delete(f"/api/recordings/{rid}").status_code == 204
    assert client.get(f"/api/videos/{ids[1]}").status_code == 404 and not folder.exists()
    with client.app.state.sessionmaker() as db:
        assert db.query(Video).count() == 0
    rid = _recording(client, jumps)
    vid = _post_video(client, rid, "c.mp4", FAKE_MP4, "video/mp4").json()["id"]
    aid = client.get(f"/api/sessions/{client.get(f'/api/recordings/{rid}').json()['session_id']}").json()["athlete_id"]
    assert client.delete(f"/api/athletes/{aid}").status_code == 204
    assert client.get(f"/api/videos/{vid}").status_code == 404
    assert not (_data_dir(client) / "recordings" / str(rid)).exists()


def test_opening_the_video_is_audited_once_not_at_every_seek(client, jumps):
    from kneetrack.service.models import AuditEvent

    rid = _recording(client, jumps)
    v = _post_video(client, rid, "clip.mp4", FAKE_MP4, "video/mp4").json()
    for header in ("bytes=0-", "bytes=100-199", "bytes=-10", "bytes=5000-"):
        assert client.get(v["content_url"], headers={"Range": header}).status_code == 206
    with client.app.state.sessionmaker() as db:
        views = db.query(AuditEvent).filter(AuditEvent.target == f"video {v['id']}",
                                            AuditEvent.action == "view").count()
    assert views == 1


def test_the_athlete_s_export_holds_the_video_as_received(client, jumps, webm):
    import io
    import json
    import zipfile

    rid = _recording(client, jumps)
    v = _post_video(client, rid, "phone clip.webm", webm.read_bytes()).json()
    client.patch(f"/api/videos/{v['id']}", json={"offset_s": 0.5})
    sid = client.get(f"/api/recordings/{rid}").json()["session_id"]
    aid = client.get(f"/api/sessions/{sid}").json()["athlete_id"]
    z = zipfile.ZipFile(io.BytesIO(client.get(f"/api/athletes/{aid}/export").content))
    (video,) = json.loads(z.read("metadata.json"))["sessions"][0]["recordings"][0]["videos"]
    assert video["offset_s"] == 0.5 and video["sha256"] == v["sha256"]
    assert z.read(video["zip_path"]) == webm.read_bytes()
