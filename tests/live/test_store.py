"""Raw stream store: append, reopen after a crash, torn last write, archive."""

from __future__ import annotations

import numpy as np

from kneetrack.service.live.store import StreamStore


def _packet(i: int, n: int = 20):
    t = (i * n + np.arange(n)) / 1000.0
    v = np.random.default_rng(i).normal(size=(n, 12))
    return t, v


def test_append_then_reopen_keeps_every_sample(tmp_path):
    s = StreamStore(tmp_path)
    for i in range(5):
        s.append(i, *_packet(i))
    # no close(): a crash after the write syscall
    s2 = StreamStore(tmp_path)
    assert s2.n_samples == 100 and s2.last_seq == 4
    rows = s2.read_rows()
    t, v = _packet(3)
    np.testing.assert_array_equal(rows[60:80, 0], t)
    np.testing.assert_array_equal(rows[60:80, 1:], v)


def test_torn_last_record_is_cut_off(tmp_path):
    s = StreamStore(tmp_path)
    for i in range(3):
        s.append(i, *_packet(i))
    s.close()
    with open(tmp_path / "stream.bin", "ab") as fh:  # half of a fourth record
        fh.write(b"KTR1" + b"\x03" * 30)
    s2 = StreamStore(tmp_path)
    assert s2.n_samples == 60 and s2.last_seq == 2
    s2.append(3, *_packet(3))
    assert len(StreamStore(tmp_path).read_rows()) == 80


def test_corrupted_payload_detected_by_crc(tmp_path):
    s = StreamStore(tmp_path)
    for i in range(3):
        s.append(i, *_packet(i))
    s.close()
    data = bytearray((tmp_path / "stream.bin").read_bytes())
    data[-5] ^= 0xFF
    (tmp_path / "stream.bin").write_bytes(bytes(data))
    assert StreamStore(tmp_path).n_samples == 40


def test_archive_starts_a_new_segment_and_state_roundtrip(tmp_path):
    s = StreamStore(tmp_path)
    s.append(0, *_packet(0))
    target = s.archive("stream-000.bin")
    assert target.exists() and s.n_samples == 0 and s.last_seq == 0
    s.save_state({"phase": "stopped", "last_seq": 0})
    assert StreamStore(tmp_path).load_state()["phase"] == "stopped"
