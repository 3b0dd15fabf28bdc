"""kneetrack's native CSV: one row per sample, columns exactly
``t, thigh_acc_x..z, thigh_gyr_x..z, shank_acc_x..z, shank_gyr_x..z``
(t in s, acc in m/s^2, gyr in rad/s). See docs/formats.md."""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any

import numpy as np

from kneetrack.columns import ANGLE_COLUMNS, NATIVE_COLUMNS, segment_columns
from kneetrack.errors import FormatError
from kneetrack.io.cut_end import cut_end_warning, cut_time_s, trailing_cut_rows
from kneetrack.io.reader import Files, Head, Reader, SensorRequest
from kneetrack.io.stream import SensorStream
from kneetrack.recording import Recording, Side


def _read_table(path: Path):
    import pandas as pd

    try:
        return pd.read_csv(path, engine="pyarrow", comment=None)
    except FileNotFoundError:
        raise FormatError("file not found.", source=str(path)) from None
    except Exception:
        pass  # fall back to the C engine for its line-numbered error messages
    try:
        return pd.read_csv(path)
    except pd.errors.EmptyDataError:
        raise FormatError("the file is empty; expected a header line and one row per sample.", source=str(path)) from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise FormatError(f"not a readable CSV ({exc}).", source=str(path)) from None


def _read_fast(path: Path) -> dict[str, np.ndarray] | None:
    """All-numeric native CSV via pyarrow (multi-threaded, no pandas): {"t": (N,), "thigh_acc":
    (N, 3), ...}, read-only arrays straight from the Arrow buffers. None if anything is unusual
    (blanks, text, missing columns), so the careful pandas path can give a line-numbered error."""
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv

        table = pacsv.read_csv(
            path, read_options=pacsv.ReadOptions(block_size=4 << 20),
            convert_options=pacsv.ConvertOptions(column_types={c: pa.float64() for c in NATIVE_COLUMNS}))
    except Exception:
        return None
    names = [str(c).strip() for c in table.column_names]
    if any(c not in names for c in NATIVE_COLUMNS) or table.num_rows == 0 or len(set(names)) != len(names):
        return None
    if any(table.column(names.index(c)).type != pa.float64() or table.column(names.index(c)).null_count
           for c in NATIVE_COLUMNS):
        return None  # blanks/NaN: the careful path reports where
    n = table.num_rows
    table = table.rename_columns(names)
    _release_arrow_memory()  # the parser's buffers, before the copies below
    groups = {"t": ["t"]} | {f"{s}_{k}": segment_columns(s, k) for s in ("thigh", "shank") for k in ("acc", "gyr")}
    out = {}
    for key, cols in groups.items():
        arr = _columns_to_rows([table.column(name).chunks for name in cols], n)
        table = table.drop_columns(cols)  # each group's Arrow memory goes back as soon as it is copied
        _release_arrow_memory()
        arr = arr[:, 0] if key == "t" else arr
        arr.setflags(write=False)  # owned by nobody else: Recording takes it without a copy
        out[key] = arr
    return out


def _columns_to_rows(chunked: list[list], n: int) -> np.ndarray:
    """(n, k) float64 array from k float64 Arrow columns (lists of chunks), copied block by block
    so each block of rows is written while it is in cache (3x faster than column by column)."""
    arr = np.empty((n, len(chunked)))
    start = 0
    for row_block in zip(*chunked):
        m = len(row_block[0])
        if any(len(ch) != m for ch in row_block):  # chunked differently: one column at a time
            start = -1
            break
        for j, ch in enumerate(row_block):
            arr[start:start + m, j] = _float64_values(ch)
        start += m
    if start != n:
        for j, chunks in enumerate(chunked):
            arr[:, j] = np.concatenate([_float64_values(ch) for ch in chunks])
    return arr


def _float64_values(chunk) -> np.ndarray:
    """A float64 Arrow array's values as a read-only numpy view (no nulls: checked by the caller)."""
    return np.frombuffer(chunk.buffers()[1], dtype=np.float64, count=len(chunk), offset=chunk.offset * 8)


def _release_arrow_memory() -> None:
    """Arrow's allocator keeps the parser's memory (about 3x the data) for reuse; hand it back
    once the table is gone, or every array allocated afterwards is fresh memory on top of it
    (on these machines memory past ~200 MB of a process is slow to fault in)."""
    import pyarrow as pa

    pa.default_memory_pool().release_unused()


def read_native_csv(path: str | Path, side: Side = "right") -> Recording:
    """Read a native kneetrack CSV into a validated :class:`Recording`."""
    path = Path(path)
    fast = _read_fast(path)
    if fast is not None:
        rec = Recording(
            t_s=fast["t"],
            thigh_acc_m_s2=fast["thigh_acc"], thigh_gyr_rad_s=fast["thigh_gyr"],
            shank_acc_m_s2=fast["shank_acc"], shank_gyr_rad_s=fast["shank_gyr"],
            side=side,
            meta={"source": str(path), "format": "native"},
        )
        _release_arrow_memory()
        return rec
    import pandas as pd

    df = _read_table(path)
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in NATIVE_COLUMNS if c not in df.columns]
    if missing:
        raise FormatError(
            f"missing column(s) {', '.join(missing)}. A native kneetrack CSV has exactly the columns "
            f"{','.join(NATIVE_COLUMNS)}; for other files use --format or a column mapping (see docs/formats.md).",
            source=str(path),
        )
    if len(df) == 0:
        raise FormatError("the file has a header but no samples.", source=str(path))
    non_numeric = [c for c in NATIVE_COLUMNS if not pd.api.types.is_numeric_dtype(df[c])]
    if non_numeric:
        col = non_numeric[0]
        bad = pd.to_numeric(df[col], errors="coerce").isna() & df[col].notna()
        line = int(np.argmax(bad.to_numpy())) + 2 if bad.any() else "?"
        raise FormatError(
            f"column {col} is not numeric (first bad value {df[col][bad].iloc[0]!r} on line {line}).",
            source=str(path),
        )
    arrays = {"t": df["t"].to_numpy(np.float64)} | {
        f"{s}_{k}": df[segment_columns(s, k)].to_numpy(np.float64) for s in ("thigh", "shank") for k in ("acc", "gyr")}
    meta: dict[str, Any] = {"source": str(path), "format": "native"}
    n_cut = trailing_cut_rows(arrays["t"], [v for k, v in arrays.items() if k != "t"])
    if n_cut:  # the logger stopped mid-line: keep everything before it
        meta["cut_end"] = {"t_s": cut_time_s(arrays["t"], n_cut), "rows_dropped": n_cut}
        arrays = {k: v[:-n_cut] for k, v in arrays.items()}
    return Recording(
        t_s=arrays["t"], thigh_acc_m_s2=arrays["thigh_acc"], thigh_gyr_rad_s=arrays["thigh_gyr"],
        shank_acc_m_s2=arrays["shank_acc"], shank_gyr_rad_s=arrays["shank_gyr"], side=side, meta=meta,
    )


def write_native_csv(rec: Recording, path: str | Path) -> None:
    """Write ``rec`` as a native CSV, every value exactly (the shortest text that reads back as the
    same float64).

    Written with pyarrow, which formats without holding the GIL: a live session's calibration or
    stream written at accept or stop no longer holds up the event loop of the other sessions on the
    process (pandas' formatter held the GIL for long stretches; docs/performance.md)."""
    data = [rec.t_s, *rec.thigh_acc_m_s2.T, *rec.thigh_gyr_rad_s.T, *rec.shank_acc_m_s2.T, *rec.shank_gyr_rad_s.T]
    _write_columns(list(NATIVE_COLUMNS), [np.ascontiguousarray(c, dtype=np.float64) for c in data], path)


def write_angle_csv(t_s: np.ndarray, knee_flexion_deg: np.ndarray, path: str | Path) -> None:
    """Write ``t,knee_flexion_deg`` (one row per sample; t to 1 us, the angle to 1e-6 deg)."""
    cols = [np.ascontiguousarray(np.round(np.asarray(v, dtype=np.float64), 6)) for v in (t_s, knee_flexion_deg)]
    _write_columns(list(ANGLE_COLUMNS), cols, path)


def _write_columns(names: list[str], cols: list[np.ndarray], path: str | Path) -> None:
    """Write equal-length float columns as CSV with a header, with pyarrow (several times faster than
    pandas' formatter on long recordings, and it releases the GIL); a long one is formatted in row
    blocks on the CPUs this process may use, written in order: the same bytes as in one piece."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    def formatted(rows: slice) -> Any:
        # wrap the numpy buffers directly (pa.array(ndarray) would import pandas, ~0.2 s)
        parts = [np.ascontiguousarray(c[rows]) for c in cols]
        arrays = [pa.Array.from_buffers(pa.float64(), len(c), [None, pa.foreign_buffer(c.ctypes.data, c.nbytes, base=c)])
                  for c in parts]
        sink = pa.BufferOutputStream()
        pacsv.write_csv(pa.Table.from_arrays(arrays, names=names), sink, pacsv.WriteOptions(include_header=False))
        return sink.getvalue()

    n = len(cols[0])
    n_blocks = max(1, min(_usable_cpus(), n // _WRITE_BLOCK_MIN_ROWS))
    edges = np.linspace(0, n, n_blocks + 1).astype(int)
    blocks = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]
    chunks: list[Any] = [None] * n_blocks

    def run(k: int) -> None:
        try:
            chunks[k] = formatted(blocks[k])
        except BaseException as exc:  # handed to the caller below
            chunks[k] = exc

    # plain threads: concurrent.futures would import logging (~5 ms of a ~0.8 s process)
    workers = [threading.Thread(target=run, args=(k,)) for k in range(1, n_blocks)]
    for w in workers:
        w.start()
    run(0)
    for w in workers:
        w.join()
    for c in chunks:
        if isinstance(c, BaseException):
            raise c
    with open(path, "wb") as fh:
        fh.write((",".join(names) + "\n").encode())
        for chunk in chunks:
            fh.write(chunk)


_WRITE_BLOCK_MIN_ROWS = 200_000  # below this, a thread costs more than it saves


def _usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def read_angle_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``t,knee_flexion_deg`` CSV (an estimate or a reference at any rate)."""
    import pandas as pd

    path = Path(path)
    df = _read_table(path)
    df.columns = [str(c).strip() for c in df.columns]
    if list(df.columns[:2]) != list(ANGLE_COLUMNS) and not set(ANGLE_COLUMNS) <= set(df.columns):
        raise FormatError(
            f"expected columns t,knee_flexion_deg, found {','.join(map(str, df.columns))}.", source=str(path)
        )
    t = pd.to_numeric(df["t"], errors="coerce").to_numpy(float)
    a = pd.to_numeric(df["knee_flexion_deg"], errors="coerce").to_numpy(float)
    ok = np.isfinite(t) & np.isfinite(a)
    if ok.sum() < 2:
        raise FormatError("fewer than 2 numeric rows of t,knee_flexion_deg.", source=str(path))
    t, a = t[ok], a[ok]
    if (np.diff(t) <= 0).any():
        raise FormatError("time column t is not strictly increasing; sort the rows.", source=str(path))
    return t, a


# ------------------------------------------------------------------ the reader
def _sniff(head: Head) -> bool:
    """The first non-empty line holds all 13 names (any order; extra columns are ignored)."""
    first = next((ln for ln in head.lines if ln.strip()), "")
    return set(NATIVE_COLUMNS) <= {f.strip().strip('"') for f in first.split(",")}


def _refuse_units(path: Path, request: SensorRequest) -> None:
    if request.acc_unit or request.gyr_unit:
        raise FormatError("a native kneetrack CSV is in m/s^2 and rad/s by definition; drop --acc-unit/--gyr-unit "
                          "(for a file in other units, read it as a generic CSV: --format generic with --columns).",
                          source=str(path))


def _read_segment(path: Path, request: SensorRequest) -> SensorStream:
    _refuse_units(path, request)
    segment = request.segment
    if segment not in ("thigh", "shank"):
        raise FormatError(
            "this is a native kneetrack CSV holding both segments; load it as the recording, not as one sensor.",
            source=str(path),
        )
    rec = read_native_csv(path)
    return SensorStream(rec.t_s, rec.acc(segment), rec.gyr(segment), {
        "format": "native", "source": str(path), "nominal_rate_hz": rec.sampling_rate_hz,
        "clock": {"kind": "native_time", "shared": True}, "gaps": [], "cleaning": [],
        "n_samples": len(rec), "units": {"acc": "m/s2", "gyr": "rad/s"}})


def _read_pair(path: Path, request: SensorRequest) -> tuple[SensorStream, SensorStream]:
    _refuse_units(path, request)
    return _read_segment(path, SensorRequest(segment="thigh")), _read_segment(path, SensorRequest(segment="shank"))


def _read_whole(path: Path, side: str) -> tuple[Recording, dict]:
    rec = read_native_csv(path, side=side)  # type: ignore[arg-type]
    cut = rec.meta.get("cut_end")
    report = {"format": "native", "source": str(path), "side": side, "n_samples": len(rec),
              "rate_hz": rec.sampling_rate_hz, "duration_s": rec.duration_s,
              "warnings": [cut_end_warning(cut["t_s"])] if cut else []}
    if cut:
        report["cut_end"] = cut
    return rec, report


READERS = (
    Reader(
        name="native", description="a native kneetrack CSV", sniff=_sniff, sniff_order=30, read=_read_segment,
        files=Files.ONE_FOR_BOTH, read_pair=_read_pair, read_whole=_read_whole,
    ),
)
