"""What writing a native CSV in a worker thread costs the event loop beside it: the time to write
a recording of N samples (13 columns) and the worst and p99 lag of an asyncio loop that ticks every
millisecond meanwhile — the live sessions of a server process while another session's calibration
(30 s = 30 000 samples at 1 kHz) or stream (10 min = 600 000) is written at accept or stop.

    python benchmarks/csv_write_gil.py                 # kneetrack's writer (pyarrow)
    python benchmarks/csv_write_gil.py --pandas        # pandas' to_csv with %.9g (the old writer), to compare
"""

from __future__ import annotations

import argparse
import asyncio
import tempfile
import time
from pathlib import Path

import numpy as np


def _pandas_write(rec, path) -> None:
    import pandas as pd

    from kneetrack.columns import NATIVE_COLUMNS

    data = np.column_stack([rec.t_s, rec.thigh_acc_m_s2, rec.thigh_gyr_rad_s, rec.shank_acc_m_s2, rec.shank_gyr_rad_s])
    pd.DataFrame(data, columns=list(NATIVE_COLUMNS)).to_csv(path, index=False, float_format="%.9g")


async def _measure(write, rec, path) -> tuple[float, float, float]:
    lags, done = [], asyncio.Event()

    async def ticker():
        while not done.is_set():
            t = time.perf_counter()
            await asyncio.sleep(0.001)
            lags.append(time.perf_counter() - t - 0.001)

    tick = asyncio.create_task(ticker())
    t0 = time.perf_counter()
    await asyncio.to_thread(write, rec, path)
    wall = time.perf_counter() - t0
    done.set()
    await tick
    lag = np.array(lags) * 1e3
    return wall, float(np.percentile(lag, 99)), float(lag.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pandas", action="store_true", help="the old writer (pandas to_csv, %%.9g)")
    args = ap.parse_args()
    from kneetrack.io.native_csv import write_native_csv
    from kneetrack.recording import Recording

    write = _pandas_write if args.pandas else write_native_csv
    rng = np.random.default_rng(0)
    print(f"writer: {'pandas to_csv %.9g' if args.pandas else 'kneetrack write_native_csv (pyarrow)'}")
    print("| samples | write s | loop lag p99 ms | loop lag max ms |")
    print("|---:|---:|---:|---:|")
    for n in (30_000, 600_000):
        arrays = {k: rng.normal(size=(n, 3)).astype(np.float32).astype(np.float64)
                  for k in ("thigh_acc_m_s2", "thigh_gyr_rad_s", "shank_acc_m_s2", "shank_gyr_rad_s")}
        for k in ("thigh_acc_m_s2", "shank_acc_m_s2"):
            arrays[k][:, 2] += 9.81
        rec = Recording(t_s=np.arange(n) / 1000.0, side="right", **arrays)
        with tempfile.TemporaryDirectory() as tmp:
            wall, p99, worst = asyncio.run(_measure(write, rec, Path(tmp) / "r.csv"))
        print(f"| {n} | {wall:.2f} | {p99:.1f} | {worst:.1f} |")


if __name__ == "__main__":
    main()
