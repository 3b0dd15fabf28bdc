"""Results are written through a temporary file of their own (``storage.write_atomic``), so two
writers of one result at once (two claims of one job) do not rename each other's file away."""

from __future__ import annotations

import json

import numpy as np

from kneetrack.service.storage import FileStore, write_atomic


def test_a_second_writer_in_between_does_not_take_the_first_ones_file(tmp_path):
    path = tmp_path / "results" / "knee_angle.npy"

    def first(tmp):
        np.save(tmp, np.zeros(3))
        write_atomic(path, lambda t2: np.save(t2, np.ones(3)), ".npy")  # the other claim, meanwhile

    write_atomic(path, first, ".npy")  # (with one shared temporary name its rename found no file)
    assert np.array_equal(np.load(path), np.zeros(3))  # the last rename wins, whole
    assert sorted(p.name for p in path.parent.iterdir()) == ["knee_angle.npy"]  # no temporary left


def test_a_failed_write_leaves_the_old_result_and_no_temporary(tmp_path):
    path = tmp_path / "r.json"
    FileStore._save_json(path, {"a": 1})

    def broken(tmp):
        tmp.write_text("{half")
        raise OSError("disk full")

    try:
        write_atomic(path, broken)
    except OSError:
        pass
    assert json.loads(path.read_text()) == {"a": 1} and [p.name for p in tmp_path.iterdir()] == ["r.json"]
