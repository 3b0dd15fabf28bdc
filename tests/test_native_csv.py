"""The native CSV and the angle CSV: what is written reads back, the same bytes however the
writer splits the work."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kneetrack.io import native_csv
from kneetrack.io.native_csv import read_angle_csv, write_angle_csv


def _angles(n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    return np.arange(n) / 1000.0, np.cumsum(rng.normal(0.0, 0.5, n))


@pytest.mark.parametrize("n", [1, 2, 7, 1000, 12_345])
def test_angle_csv_blocks_give_the_same_bytes_as_one_piece(n: int, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    t, a = _angles(n)
    write_angle_csv(t, a, tmp_path / "one.csv")  # below the block size: one piece
    monkeypatch.setattr(native_csv, "_WRITE_BLOCK_MIN_ROWS", 1)
    monkeypatch.setattr(native_csv, "_usable_cpus", lambda: 3)
    write_angle_csv(t, a, tmp_path / "blocks.csv")
    assert (tmp_path / "blocks.csv").read_bytes() == (tmp_path / "one.csv").read_bytes()
    assert len((tmp_path / "blocks.csv").read_text().splitlines()) == n + 1  # the header, one line per sample


def test_angle_csv_round_trip_to_a_microdegree(tmp_path: Path) -> None:
    t, a = _angles(5000)
    write_angle_csv(t, a, tmp_path / "a.csv")
    t2, a2 = read_angle_csv(tmp_path / "a.csv")
    assert np.max(np.abs(t2 - t)) <= 5e-7 and np.max(np.abs(a2 - a)) <= 5e-7
    assert (tmp_path / "a.csv").read_text().splitlines()[0] == "t,knee_flexion_deg"


def test_a_failing_block_raises_and_writes_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import pyarrow.csv as pacsv

    calls = []

    def failing(table, sink, options=None):
        calls.append(len(table))
        if len(calls) == 2:
            raise ValueError("disk full")
        return real(table, sink, options)

    real = pacsv.write_csv
    monkeypatch.setattr(pacsv, "write_csv", failing)
    monkeypatch.setattr(native_csv, "_WRITE_BLOCK_MIN_ROWS", 1)
    monkeypatch.setattr(native_csv, "_usable_cpus", lambda: 3)
    t, a = _angles(300)
    with pytest.raises(ValueError, match="disk full"):
        write_angle_csv(t, a, tmp_path / "a.csv")
    assert len(calls) == 3 and not (tmp_path / "a.csv").exists()


@pytest.mark.parametrize("chunking", [[(3, 4)] * 3, [(3, 4), (3, 4), (5, 2)], [(7,), (3, 4), (2, 2, 3)]])
def test_columns_to_rows_keeps_every_value_in_place_however_the_columns_are_chunked(chunking) -> None:
    """The block-by-block copy out of Arrow, and its column-by-column fallback for columns that are
    chunked differently: row i, column j is value i of column j."""
    import pyarrow as pa

    values = np.arange(21, dtype=np.float64).reshape(3, 7) + 0.5  # column j: 7 values
    chunked = []
    for j, sizes in enumerate(chunking):
        edges = np.cumsum((0, *sizes))
        chunked.append(pa.chunked_array([pa.array(values[j, a:b]) for a, b in zip(edges[:-1], edges[1:])]).chunks)
    sliced = pa.array(np.r_[99.0, values[0]]).slice(1)  # an array with an offset into its buffer
    chunked[0] = [sliced.slice(0, 3), sliced.slice(3)] if chunking[0] == (3, 4) else chunked[0]
    np.testing.assert_array_equal(native_csv._columns_to_rows(chunked, 7), values.T)


def test_declared_units_are_refused_for_a_native_csv_and_unknown_units_for_every_reader(tmp_path):
    """A native CSV ignored acc_unit (even 'furlong') while its g-units error advised passing it."""
    from kneetrack.errors import InputError
    from kneetrack.io.loaders import read_recording
    from kneetrack.simulate import simulate_trial

    path = tmp_path / "native.csv"
    native_csv.write_native_csv(simulate_trial("walking", 3.0, sampling_rate_hz=100.0, seed=1).recording, path)
    with pytest.raises(InputError, match="acc-unit: unknown accelerometer unit 'furlong'"):
        read_recording(path, acc_unit="furlong")
    with pytest.raises(InputError, match="gyr-unit: unknown gyroscope unit 'rpm'"):
        read_recording(path, gyr_unit="rpm", format="generic")
    for kw in ({"acc_unit": "g"}, {"gyr_unit": "deg/s"}, {"acc_unit": "g", "rate_hz": 50.0}):
        with pytest.raises(InputError, match="native kneetrack CSV is in m/s\\^2 and rad/s"):
            read_recording(path, **kw)
    rec, _ = read_recording(path)
    assert len(rec) == 300


def test_written_native_csv_reads_back_every_value_exactly(tmp_path):
    """Known answer: float64 values (a simulation) and float32 ones (binary live frames) come back
    bit for bit (the old %.9g text did not: 9.80770111 for the float32 9.807701110839844)."""
    from kneetrack.io.loaders import read_recording
    from kneetrack.recording import Recording
    from kneetrack.simulate import simulate_trial

    sim = simulate_trial("running", 2.0, sampling_rate_hz=500.0, seed=3).recording
    f32 = Recording(t_s=sim.t_s, side=sim.side,
                    **{k: getattr(sim, k).astype(np.float32).astype(np.float64)
                       for k in ("thigh_acc_m_s2", "thigh_gyr_rad_s", "shank_acc_m_s2", "shank_gyr_rad_s")})
    for name, rec in (("f64", sim), ("f32", f32)):
        path = tmp_path / f"{name}.csv"
        native_csv.write_native_csv(rec, path)
        assert path.read_text().splitlines()[0] == ",".join(native_csv.NATIVE_COLUMNS)
        back, _ = read_recording(path)
        for k in ("t_s", "thigh_acc_m_s2", "thigh_gyr_rad_s", "shank_acc_m_s2", "shank_gyr_rad_s"):
            assert np.array_equal(getattr(back, k), getattr(rec, k)), (name, k)
