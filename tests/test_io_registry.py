"""The reader registry: every registered reader declares what loaders needs, and a new reader
registered from outside is found by auto-detection and read through the same doors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kneetrack.errors import FormatError, InputError
from kneetrack.io import registry
from kneetrack.io.loaders import detect_format, load_recording, read_recording, read_sensor_file
from kneetrack.io.options import ReadOptions
from kneetrack.io.reader import Files, Head, Reader, SensorRequest
from kneetrack.io.stream import SensorStream, build_stream

DATA = Path(__file__).parent / "data"
SK = DATA / "scikit_kinematics_walking"


def test_every_reader_declares_name_sniff_read_and_hint() -> None:
    names = registry.format_names()
    assert len(set(names)) == len(names)
    assert names == ("native", "xsens_dot", "mtmanager", "nilspod", "axivity", "ngimu", "apdm", "opensense_sto",
                     "generic")  # the listing order of --format and of the error messages
    for r in registry.readers():
        assert r.name and r.description and r.hint, r
        assert callable(r.sniff) and callable(r.read) and isinstance(r.sniff_order, int), r
        assert isinstance(r.files, Files)
        assert (r.read_pair is None) == (r.files is Files.ONE_PER_SENSOR), r
    aliases = registry.format_aliases()
    assert not set(aliases) & set(names)
    assert registry.canonical_format("Movella-DOT") == "xsens_dot" and registry.canonical_format(None) == "auto"
    with pytest.raises(InputError, match="unknown format 'nope'; use auto or one of native, xsens_dot, mtmanager"):
        registry.canonical_format("nope")


def test_a_reader_needs_read_pair_exactly_when_a_file_may_hold_both_sensors() -> None:
    with pytest.raises(ValueError, match="read_pair"):
        Reader(name="x", description="x", sniff=lambda h: False, sniff_order=1, read=lambda p, q: None,
               files=Files.ONE_FOR_BOTH)


# ------------------------------------------------------------------ a reader from outside
MAGIC = "#TOYIMU v1"


def _toy_read(path: Path, request: SensorRequest) -> SensorStream:
    """t, acc (m/s^2), gyr (rad/s) as comma-separated numbers after the magic line."""
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    meta = {"format": "toyimu", "source": str(path), "device_id": request.segment, "nominal_rate_hz": 100.0,
            "clock": {"kind": "toy", "shared": True}, "units": {"acc": "m/s2", "gyr": "rad/s"}}
    return build_stream(rows[:, 0], rows[:, 1:4], rows[:, 4:7], meta, acc_scale=1.0, gyr_scale=1.0)


TOY = Reader(
    name="toyimu", aliases=("toy",), description="a toy IMU export",
    sniff=lambda head: not head.binary and bool(head.lines) and head.lines[0].strip() == MAGIC,
    sniff_order=5, read=_toy_read, hint="tick the toy's raw channels",
)


@pytest.fixture
def toy_reader():
    registry.register(TOY)
    try:
        yield TOY
    finally:
        registry.unregister(TOY.name)
    assert "toyimu" not in registry.format_names()


def _write_toy(path: Path, seed: int, phase: float = 0.0) -> Path:
    t = np.arange(0, 10, 0.01)
    rng = np.random.default_rng(seed)
    gyr = np.column_stack([np.sin(2 * np.pi * t + phase), 0.3 * np.cos(2 * np.pi * t), 0.1 * np.sin(t)])
    acc = np.tile([0.0, 0.0, 9.81], (len(t), 1)) + 0.1 * rng.standard_normal((len(t), 3))
    body = "\n".join(",".join(f"{v:.6f}" for v in row) for row in np.column_stack([t, acc, gyr]))
    path.write_text(f"{MAGIC}\n{body}\n")
    return path


def test_a_registered_reader_is_found_by_auto_detection(toy_reader, tmp_path: Path) -> None:
    thigh, shank = _write_toy(tmp_path / "upper.dat", 1), _write_toy(tmp_path / "lower.dat", 2, 0.5)
    assert "toyimu" in registry.format_names() and registry.canonical_format("toy") == "toyimu"
    assert detect_format(thigh) == "toyimu"
    assert detect_format(SK / "walking_xsens_upperLeg.txt") == "mtmanager"  # the others still win their files
    s = read_sensor_file(thigh, segment="thigh")
    assert s.meta["format"] == "toyimu" and len(s) == 1000
    rec, report = load_recording({"thigh": thigh, "shank": shank}, ReadOptions(side="left"))
    assert report["format"] == "toyimu" and rec.side == "left" and len(rec) > 900
    with pytest.raises(FormatError, match="this is a toy IMU export of a single sensor; give both sensors"):
        read_recording(thigh)


def test_register_refuses_a_name_or_alias_already_taken(toy_reader) -> None:
    with pytest.raises(ValueError, match="already taken"):
        registry.register(Reader(name="other", aliases=("dot",), description="x", sniff=lambda h: False,
                                 sniff_order=1, read=_toy_read))
    with pytest.raises(ValueError, match="already taken"):
        registry.register(TOY)


def test_head_of_a_text_and_a_binary_file(tmp_path: Path) -> None:
    head = registry.read_head(SK / "walking_xsens_upperLeg.txt")
    assert isinstance(head, Head) and not head.binary and head.low[0] == head.lines[0].strip().lower()
    p = tmp_path / "blob"
    p.write_bytes(b"\x00\x01" * 100)
    assert registry.read_head(p).binary
    with pytest.raises(FormatError, match="binary file of an unknown format"):
        detect_format(p)


# ------------------------------------------------------------------ ReadOptions
def test_read_options_round_trip_and_refuse_unknown_keys() -> None:
    o = ReadOptions(format="dot", side="left", columns={"thigh": "A", "shank": "B"}, rate_hz=60.0)
    assert ReadOptions.from_dict(o.to_dict()) == o
    stored = {"columns": "t=Time", "acc_unit": "g", "rate_hz": 100.0, "max_gap_s": 0.2, "on_long_gap": "longest"}
    o = ReadOptions.from_dict({**stored, "format": "auto", "side": "right"})
    assert (o.columns, o.acc_unit, o.rate_hz, o.max_gap_s, o.on_long_gap, o.sync) == (
        "t=Time", "g", 100.0, 0.2, "longest", "auto")
    with pytest.raises(InputError, match="unknown reader option"):
        ReadOptions.from_dict({"colums": "t=Time"})


def test_load_recording_refuses_unknown_file_roles() -> None:
    with pytest.raises(InputError, match="unknown input file role"):
        load_recording({"reference": SK / "walking_xsens_upperLeg.txt"})
