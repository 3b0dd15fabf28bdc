"""What a video file is, from its own bytes: the container from its first bytes (never from the
name or the browser's word), then its frame rate, duration and size from the headers, read with
hachoir (pure Python, reads only the header boxes: an MP4's ``mdat`` or a WebM's clusters are
skipped by their sizes, never read). No ffmpeg needed.

- MP4 / MOV (ISO base media): the video track's ``mdhd`` time scale and its ``stts`` table (the
  mean rate: frames / duration, for a phone's variable frame rate too);
- WebM: the video track's ``DefaultDuration`` (ns per frame); a WebM without it (a browser's
  MediaRecorder writes none) from the timestamps of its first ``_MAX_BLOCKS`` frames (the block
  headers: 4 bytes each are read, not the pictures).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger("kneetrack.service.video")

MIN_FRAME_RATE_HZ, MAX_FRAME_RATE_HZ = 1.0, 1000.0
MEDIA_TYPES = {"mp4": "video/mp4", "mov": "video/quicktime", "webm": "video/webm"}
SNIFF_BYTES = 64
# ISO base media brands that are not videos (still images, audio only)
_NOT_VIDEO_BRANDS = {b"heic", b"heix", b"heim", b"heis", b"hevc", b"mif1", b"msf1", b"avif", b"avis",
                     b"M4A ", b"M4B ", b"M4P ", b"jp2 ", b"crx "}
_QUICKTIME_ATOMS = {b"moov", b"mdat", b"wide", b"free", b"skip", b"pnot"}  # an old QuickTime file without ftyp
EBML_MAGIC = b"\x1a\x45\xdf\xa3"
_MATROSKA_VIDEO_TRACK = 1  # TrackType of a video track
_MAX_BLOCKS = 300  # frames whose timestamps give a WebM's rate when its header does not say it


def sniff_container(head: bytes) -> str | None:
    """'mp4', 'mov' or 'webm' from a file's first bytes (at least 12, ``SNIFF_BYTES`` is plenty);
    None for anything else."""
    if len(head) >= 12 and head[4:8] == b"ftyp":
        brand = head[8:12]
        if brand in _NOT_VIDEO_BRANDS:
            return None
        return "mov" if brand == b"qt  " else "mp4"
    if len(head) >= 8 and head[4:8] in _QUICKTIME_ATOMS:
        return "mov"
    if head.startswith(EBML_MAGIC) and b"webm" in head[:SNIFF_BYTES]:
        return "webm"
    return None


def not_a_video_message(name: str, head: bytes) -> str:
    """Why ``name`` (first bytes ``head``) is refused, in the coach's words."""
    if head.startswith(EBML_MAGIC):
        return (f"{name} is a Matroska (MKV) file; kneetrack plays MP4, MOV and WebM videos. Export or convert "
                "it to MP4 or WebM and upload that.")
    if len(head) >= 12 and head[4:8] == b"ftyp":
        return (f"{name} is a photo or a sound file, not a video. Upload the video as the phone saved it "
                "(MP4, MOV or WebM).")
    return (f"{name} is not a video kneetrack can play: upload an MP4, MOV or WebM file as the phone or "
            "camera saved it.")


@dataclass(frozen=True)
class VideoInfo:
    frame_rate_hz: float | None = None
    duration_s: float | None = None
    width_px: int | None = None
    height_px: int | None = None


def probe(path: Path, container: str) -> VideoInfo:
    """The frame rate, duration and picture size of a stored video; fields the headers do not give
    (or a file hachoir cannot read) are None: the video is kept and played all the same."""
    try:
        from hachoir.core import config as hachoir_config
        from hachoir.parser import createParser
    except ImportError:
        log.warning("hachoir is not installed: the frame rate of %s is left unknown", path.name)
        return VideoInfo()
    hachoir_config.quiet = True
    try:
        parser = createParser(str(path))
        if parser is None:
            return VideoInfo()
        with parser:
            info = _webm(parser) if container == "webm" else _iso(parser)
    except Exception as exc:  # a damaged or unusual header: not a reason to lose the upload
        log.info("could not read the headers of %s: %s", path.name, exc)
        return VideoInfo()
    rate = info.frame_rate_hz
    if rate is not None and not MIN_FRAME_RATE_HZ <= rate <= MAX_FRAME_RATE_HZ:
        info = VideoInfo(None, info.duration_s, info.width_px, info.height_px)
    return info


# ------------------------------------------------------------------ ISO base media (MP4, MOV)
def _payload(atom: Any) -> Any:
    """An atom's content (its last field, after size and tag)."""
    return atom[atom.current_length - 1]


def _atoms(container: Any, tag: str) -> list[Any]:
    return [a for a in container if a.name.startswith("atom[") and a["tag"].value == tag]


def _first(container: Any, *path: str) -> Any | None:
    """The payload at the end of a chain of atom tags, e.g. ("mdia", "minf", "stbl")."""
    node = container
    for tag in path:
        found = _atoms(node, tag)
        if not found:
            return None
        node = _payload(found[0])
    return node


def _iso(parser: Any) -> VideoInfo:
    moov = _first(parser, "moov")
    if moov is None:
        return VideoInfo()
    for trak in _atoms(moov, "trak"):
        track = _payload(trak)
        hdlr = _first(track, "mdia", "hdlr")
        if hdlr is None or hdlr["subtype"].value != "vide":
            continue
        mdhd = _first(track, "mdia", "mdhd")
        stts = _first(track, "mdia", "minf", "stbl", "stts")
        scale = int(mdhd["time_scale"].value) if mdhd is not None else 0
        duration_s = int(mdhd["duration"].value) / scale if scale else None
        rate = None
        if stts is not None and scale:
            n = int(stts["count"].value)
            frames = sum(int(stts[f"sample_count[{i}]"].value) for i in range(n))
            ticks = sum(int(stts[f"sample_count[{i}]"].value) * int(stts[f"sample_delta[{i}]"].value) for i in range(n))
            rate = frames * scale / ticks if ticks else None
        width, height = _iso_size(track)
        return VideoInfo(rate, duration_s, width, height)
    return VideoInfo()


def _iso_size(track: Any) -> tuple[int | None, int | None]:
    tkhd = _first(track, "tkhd")
    try:
        return int(tkhd["frame_size_width/int_part"].value), int(tkhd["frame_size_height/int_part"].value)
    except (KeyError, TypeError, ValueError):
        return None, None


# ------------------------------------------------------------------ WebM (EBML)
def _value(node: Any, path: str) -> Any | None:
    try:
        return node[path].value
    except (KeyError, LookupError, ValueError):
        return None


def _webm(parser: Any) -> VideoInfo:
    segment = parser["Segment[0]"]
    tracks = next((f for f in segment if f.name.startswith("Tracks")), None)
    if tracks is None:
        return VideoInfo()
    scale_ns = _value(segment, "Info[0]/TimecodeScale/unsigned") or 1_000_000
    duration = _value(segment, "Info[0]/Duration/double")
    duration_s = float(duration) * scale_ns / 1e9 if duration else None
    for entry in (f for f in tracks if f.name.startswith("TrackEntry")):
        if _value(entry, "TrackType/enum") != _MATROSKA_VIDEO_TRACK:
            continue
        per_frame_ns = _value(entry, "DefaultDuration/unsigned")
        rate = 1e9 / per_frame_ns if per_frame_ns else _block_rate_hz(parser, segment, _value(
            entry, "TrackNumber/unsigned") or 1, scale_ns)
        width, height = _value(entry, "Video/PixelWidth/unsigned"), _value(entry, "Video/PixelHeight/unsigned")
        return VideoInfo(rate, duration_s, int(width) if width else None, int(height) if height else None)
    return VideoInfo(duration_s=duration_s)


def _block_rate_hz(parser: Any, segment: Any, track: int, scale_ns: int) -> float | None:
    """The rate from the timestamps of the track's first frames (SimpleBlock headers: the track
    number as a 1-byte EBML number, then the time relative to the cluster as a signed 16-bit)."""
    times: list[int] = []
    for cluster in (f for f in segment if f.name.startswith("Cluster")):
        base = _value(cluster, "Timecode/unsigned") or 0
        for block in (f for f in cluster if f.name.startswith("SimpleBlock")):
            head = parser.stream.readBytes(block["block"].absolute_address, 3)
            if head[0] & 0x80 and head[0] & 0x7F == track:
                times.append(base + int.from_bytes(head[1:3], "big", signed=True))
            if len(times) >= _MAX_BLOCKS:
                break
        if len(times) >= _MAX_BLOCKS:
            break
    times = sorted(set(times))
    if len(times) < 3 or times[-1] == times[0]:
        return None
    return (len(times) - 1) / ((times[-1] - times[0]) * scale_ns / 1e9)
