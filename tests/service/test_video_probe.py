"""video_probe: the container from the first bytes, and the frame rate, duration and size from the
headers of videos made now by ffmpeg with known rates (skips without ffmpeg)."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from kneetrack.service.video_probe import probe, sniff_container


@pytest.mark.parametrize("head,container", [
    (b"\x00\x00\x00\x20ftypisom\x00\x00\x02\x00", "mp4"),
    (b"\x00\x00\x00\x1cftypmp42\x00\x00\x00\x00", "mp4"),
    (b"\x00\x00\x00\x14ftypqt  \x00\x00\x02\x00", "mov"),
    (b"\x00\x00\x00\x08wide\x00\x00\x00\x00", "mov"),
    (b"\x1a\x45\xdf\xa3\x9f\x42\x86\x81\x01\x42\x82\x84webm", "webm"),
    (b"\x1a\x45\xdf\xa3\x9f\x42\x86\x81\x01\x42\x82\x88matroska", None),
    (b"\x00\x00\x00\x18ftypheic\x00\x00\x00\x00", None),
    (b"\x00\x00\x00\x20ftypM4A \x00\x00\x00\x00", None),
    (b"t,thigh_acc_x,thigh_acc_y\n0.0,1,2\n", None),
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", None),
    (b"", None),
])
def test_sniff_container(head, container):
    assert sniff_container(head) == container


@pytest.fixture(scope="module")
def ffmpeg():
    if shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg is not installed (apt-get install ffmpeg; .ci/run installs it)")


@pytest.mark.parametrize("suffix,codec,rate,expected_hz", [
    ("webm", "libvpx", "30", 30.0), ("webm", "libvpx-vp9", "25", 25.0),
    ("mp4", "mpeg4", "30000/1001", 30000 / 1001), ("mov", "mpeg4", "60", 60.0),
])
def test_probe_reads_the_frame_rate_from_the_headers(ffmpeg, tmp_path, suffix, codec, rate, expected_hz):
    path = tmp_path / f"clip.{suffix}"
    subprocess.run(["ffmpeg", "-hide_banner", "-loglevel", "error", "-f", "lavfi", "-i",
                    f"testsrc2=size=176x144:rate={rate}", "-t", "2", "-c:v", codec, str(path)], check=True, timeout=120)
    container = sniff_container(path.read_bytes()[:64])
    assert container == suffix
    info = probe(path, container)
    assert info.frame_rate_hz == pytest.approx(expected_hz, rel=1e-6)
    assert info.duration_s == pytest.approx(2.0, abs=0.05)
    assert (info.width_px, info.height_px) == (176, 144)


def test_probe_of_a_file_it_cannot_read_gives_nothing(tmp_path):
    path = tmp_path / "broken.mp4"
    path.write_bytes(b"\x00\x00\x00\x18ftypisom\x00\x00\x02\x00isomiso2" + b"\xff" * 100)
    assert probe(path, "mp4").frame_rate_hz is None


def test_a_webm_without_a_frame_duration_gets_its_rate_from_the_frames_timestamps(ffmpeg, tmp_path):
    path = tmp_path / "recorded.webm"
    subprocess.run(["ffmpeg", "-hide_banner", "-loglevel", "error", "-f", "lavfi", "-i",
                    "testsrc2=size=176x144:rate=24", "-t", "6", "-c:v", "libvpx", str(path)], check=True, timeout=120)
    data = bytearray(path.read_bytes())
    # as a browser's MediaRecorder writes it: the track's DefaultDuration (ID 23 E3 83, 4-byte value) is
    # replaced by a Void element of the same 8 bytes
    at = data.index(b"\x23\xe3\x83\x84")
    data[at:at + 8] = b"\xec\x86" + bytes(6)
    assert b"\x23\xe3\x83" not in data
    path.write_bytes(bytes(data))
    info = probe(path, "webm")
    assert info.frame_rate_hz == pytest.approx(24.0, rel=1e-3)
    assert (info.width_px, info.height_px) == (176, 144)
