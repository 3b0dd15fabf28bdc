"""The video beside the angle, in Chromium, with a WebM made now by ffmpeg whose frames are known:
a grey picture with its frame number, red on the frames where the simulated athlete lands.

The coach asks for the landing the sensors felt, steps frame by frame (the key ".") until the
picture turns red, and saves the offset: it is the true one within a frame. Then: seeking the
video puts the plot's cursor at the recording time of that frame, clicking the plot seeks the
video, the stride under the cursor is marked, the speed buttons change the playback rate, and
the video's bytes came as 206 answers to range requests."""

from __future__ import annotations

import shutil
import subprocess
import time

import numpy as np
import pytest

from .conftest import SCREENSHOTS, api_call

pytestmark = pytest.mark.browser

FPS = 30
TRUE_OFFSET_S = 0.8  # about: the video starts this long before the sensors (fixed to a frame below)
VIDEO_S = 15.0
RED_FRAMES = 3  # the contact is red on this many frames


def _make_video(path, red_from: int) -> None:
    """VP8 WebM: grey noise (so it is a few MB, not a few kB), the frame number, red from ``red_from``."""
    vf = (f"noise=alls=30:allf=t,drawtext=text='%{{frame_num}}':fontsize=40:fontcolor=white:box=1:boxcolor=black:"
          f"x=8:y=8,drawbox=x=40:y=60:w=240:h=120:color=red:t=fill:"
          f"enable='between(n,{red_from},{red_from + RED_FRAMES - 1})'")
    subprocess.run(["ffmpeg", "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    f"color=c=gray:s=320x240:r={FPS}", "-t", str(VIDEO_S), "-vf", vf, "-c:v", "libvpx",
                    "-deadline", "realtime", "-cpu-used", "8", "-b:v", "3M", "-g", str(FPS), str(path)],
                   check=True, timeout=300)


def _wait_done(req, url, rid, timeout_s=120):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rec = api_call(req, "GET", f"{url}/api/recordings/{rid}").json()
        if rec["status"] in ("done", "failed"):
            return rec
        time.sleep(0.3)
    raise AssertionError(f"recording {rid} not processed in {timeout_s} s")


@pytest.fixture(scope="module")
def jumps(tmp_path_factory):
    """A simulated jumps trial's native CSV, the landing the server will suggest (its true time) and
    the video whose red frames show that landing at TRUE_OFFSET_S (rounded to a frame)."""
    if shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg is not installed (apt-get install ffmpeg; .ci/run installs it)")
    from kneetrack.impacts import best_impact, find_impacts
    from kneetrack.io.native_csv import write_native_csv
    from kneetrack.simulate import simulate_trial

    d = tmp_path_factory.mktemp("video")
    trial = simulate_trial("jumps", 14.0, sampling_rate_hz=200.0, seed=3)
    write_native_csv(trial.recording, d / "jumps.csv")
    found = find_impacts(trial.recording.t_s, trial.recording.shank_acc_m_s2)
    suggested = found[best_impact(found)].contact_t_s
    landings = np.asarray(trial.events["landing_s"])
    landing_s = float(landings[np.argmin(np.abs(landings - suggested))])  # the truth, not the estimate
    red_from = int(round((landing_s + TRUE_OFFSET_S) * FPS))
    _make_video(d / "phone.webm", red_from)
    return {"csv": d / "jumps.csv", "video": d / "phone.webm", "landing_s": landing_s,
            "true_offset_s": red_from / FPS - landing_s}


def _red(page) -> bool:
    """Is the video's current picture red in the middle (the mean of 40 x 40 pixels read back through a canvas)?"""
    r, g, b = page.evaluate("""() => {
        const v = document.getElementById('review-video');
        const c = document.createElement('canvas'); c.width = v.videoWidth; c.height = v.videoHeight;
        const x = c.getContext('2d'); x.drawImage(v, 0, 0);
        const d = x.getImageData(c.width / 2 - 20, c.height / 2 - 20, 40, 40).data, m = [0, 0, 0];
        for (let i = 0; i < d.length; i += 4) { m[0] += d[i]; m[1] += d[i + 1]; m[2] += d[i + 2]; }
        return m.map((s) => s / (d.length / 4)); }""")
    return r > 180 and g < 70 and b < 70


def _seeked(page, action) -> None:
    """Run ``action`` (a seek) and wait until the video has shown the new frame."""
    page.evaluate("() => { window.__seeked = false; document.getElementById('review-video')"
                  ".addEventListener('seeked', () => { window.__seeked = true; }, { once: true }); }")
    action()
    page.wait_for_function("() => window.__seeked === true")
    page.wait_for_timeout(60)  # the cursor is moved on the next animation frame


def _cursor(page) -> float:
    return page.evaluate("() => document.getElementById('angle-plot').layout.shapes"
                         ".find(s => s.name === 'video-cursor').x0")


def _video_time(page) -> float:
    return page.evaluate("() => document.getElementById('review-video').currentTime")


def test_video_synchronised_scrubbed_and_played_beside_the_angle(server, page, jumps):
    req = page.request
    athlete = api_call(req, "POST", f"{server.url}/api/athletes", data={"name": "Jo Jumps", "side": "right"}).json()
    session = api_call(req, "POST", f"{server.url}/api/sessions",
                       data={"athlete_id": athlete["id"], "date": "2026-12-02", "side": "right"}).json()
    resp = api_call(req, "POST", f"{server.url}/api/sessions/{session['id']}/recordings",
                    multipart={"file": {"name": "jumps.csv", "mimeType": "text/csv", "buffer": jumps["csv"].read_bytes()},
                               "role": "trial", "motion": "jumps"})
    rid = resp.json()["id"]
    assert _wait_done(req, server.url, rid)["status"] == "done"
    data = jumps["video"].read_bytes()
    up = api_call(req, "POST", f"{server.url}/api/recordings/{rid}/videos",
                  multipart={"file": {"name": "phone.webm", "mimeType": "video/webm", "buffer": data}})
    assert up.status == 201, up.text()
    video = up.json()
    assert video["frame_rate_hz"] == pytest.approx(FPS, abs=1e-3)

    media = []  # (status, Range header, Content-Range) of every answer for the video's bytes
    page.on("response", lambda r: media.append((r.status, r.request.all_headers().get("range"),
                                                r.headers.get("content-range")))
            if r.url.endswith(video["content_url"]) else None)
    page.set_default_timeout(90_000)  # the machine may be shared with other test runs
    page.goto(f"{server.url}/#/recordings/{rid}", wait_until="domcontentloaded")
    page.wait_for_selector("#review-video")
    page.wait_for_function("() => document.getElementById('review-video').readyState >= 2", )

    # synchronise: the suggested landing, then frame by frame (the "." key) to the first red frame
    page.click("#sync-go")
    page.wait_for_function("() => !document.getElementById('sync-save').disabled")
    page.wait_for_function("() => !document.getElementById('review-video').seeking")
    steps = 0
    page.focus(".video-panel")
    while not _red(page):
        assert steps < 3 * TRUE_OFFSET_S * FPS, "no red frame found after the suggested landing"
        _seeked(page, lambda: page.keyboard.press("."))
        steps += 1
    assert steps > 0, (_video_time(page), page.text_content("#sync-status"))  # the video was not already at the contact: the offset was found by stepping
    _seeked(page, lambda: page.click("#frame-back"))
    assert not _red(page)  # the frame before the contact is grey: this is the first red frame
    _seeked(page, lambda: page.click("#frame-forward"))
    assert _red(page)
    page.click("#sync-save")
    page.wait_for_function("() => document.getElementById('sync-status').textContent.startsWith('Saved')")
    saved = api_call(req, "GET", f"{server.url}/api/videos/{video['id']}").json()
    assert abs(saved["offset_s"] - jumps["true_offset_s"]) < 1 / FPS, (saved["offset_s"], jumps["true_offset_s"])
    assert saved["synced_at"]
    offset = saved["offset_s"]
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.locator("section:has(#angle-plot)").screenshot(path=str(SCREENSHOTS / "video-sync.png"))

    # seeking the video moves the cursor to that frame's recording time (within one frame)
    strides = api_call(req, "GET", f"{server.url}/api/recordings/{rid}/strides").json()
    assert strides["items"], strides
    rep = strides["items"][1]
    target_rec_s = 0.5 * (rep["t_start_s"] + rep["t_end_s"])
    _seeked(page, lambda: page.evaluate(f"() => {{ document.getElementById('review-video').currentTime = "
                                        f"{target_rec_s + offset}; }}"))
    assert abs(_cursor(page) - (_video_time(page) - offset)) < 1 / FPS
    assert abs(_cursor(page) - target_rec_s) < 1 / FPS
    marked = page.eval_on_selector_all("tr.current", "rows => rows.map(r => r.dataset.strideIndex)")
    assert marked == ["1"]

    # clicking the plot at recording time x seeks the video to x + offset
    click_rec_s = 9.0
    x_px, y_px = page.evaluate(f"""() => {{
        const gd = document.getElementById('angle-plot'), xa = gd._fullLayout.xaxis, ya = gd._fullLayout.yaxis;
        const box = gd.getBoundingClientRect();
        return [box.left + xa._offset + xa.l2p({click_rec_s}), box.top + ya._offset + ya._length / 2]; }}""")
    _seeked(page, lambda: page.mouse.click(x_px, y_px))
    assert abs(_video_time(page) - (click_rec_s + offset)) < 1 / FPS
    assert abs(_cursor(page) - click_rec_s) < 1 / FPS

    # playback speed
    for rate in ("0.25", "0.5", "1"):
        page.click(f"button[data-rate='{rate}']")
        assert page.evaluate("() => document.getElementById('review-video').playbackRate") == float(rate)
        assert page.get_attribute(f"button[data-rate='{rate}']", "aria-pressed") == "true"
    page.click("button[data-rate='0.5']")
    played_s, wall_s = page.evaluate("""async () => {
        const v = document.getElementById('review-video'), t0 = v.currentTime;
        await v.play(); const w0 = performance.now();
        await new Promise((r) => setTimeout(r, 1500)); v.pause();
        return [v.currentTime - t0, (performance.now() - w0) / 1000]; }""")
    assert 0 < played_s <= 0.5 * wall_s + 2 / FPS, (played_s, wall_s)  # never faster than half speed
    page.wait_for_timeout(100)
    assert abs(_cursor(page) - (_video_time(page) - offset)) < 1 / FPS  # the cursor followed

    # the bytes came by range requests: 206 answers, and a seek far into the file asked from a later byte
    _seeked(page, lambda: page.evaluate("() => { document.getElementById('review-video').currentTime = 14.5; }"))
    assert media and all(status == 206 for status, _, _ in media), media
    starts = [int(rng.split("=")[1].split("-")[0]) for _, rng, _ in media if rng]
    assert any(s > 0 for s in starts), media
    assert all(cr and cr.endswith(f"/{len(data)}") for _, _, cr in media), media

    # the coach removes the video: the page offers to attach one again
    page.click("#delete-video")
    page.click("#confirm-yes")
    page.wait_for_selector("#video-file", state="attached")
    assert api_call(req, "GET", f"{server.url}/api/recordings/{rid}/videos").json() == []
    assert not page.js_errors, page.js_errors


def test_the_video_panel_s_frame_arithmetic(server, page):
    """components/video.js's pure functions, run in Chromium; the expected values computed here."""
    page.set_default_timeout(90_000)
    page.goto(f"{server.url}/#/athletes", wait_until="domcontentloaded")
    page.wait_for_selector("h1")

    def js(body: str, arg=None):
        return page.evaluate(f"async (arg) => {{ const m = await import('/js/components/video.js'); {body} }}", arg)

    fps = 29.97
    for t in (0.0, 1.0, 12.345, 100.0):
        k = js("return m.frameAt(arg[0], arg[1]);", [t, fps])
        assert k / fps <= t + 1e-6 < (k + 1) / fps
        assert js("return m.frameAt(m.frameSeekTime(arg[0], arg[1]), arg[1]);", [k, fps]) == k  # seeking shows frame k
    assert js("return m.frameAt(arg, 30);", 2.0) == 60  # exactly on a frame's start: that frame
    assert js("return m.offsetFor(337, 30, 10.4452);") == pytest.approx(337 / 30 - 10.4452)
    assert js("return [m.toVideo(5, 0.75), m.toRecording(5.75, 0.75)];") == [5.75, 5.0]
    items = [{"t_start_s": 1.0, "t_end_s": 2.0}, {"t_start_s": 2.0, "t_end_s": 3.5}]
    assert js("return [0.5, 1.0, 1.99, 2.0, 3.5].map(t => m.strideAt(arg, t));", items) == [-1, 0, 0, 1, -1]
    assert not page.js_errors, page.js_errors

