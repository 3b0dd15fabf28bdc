"""How well two separately clocked sensors are put on one time base (``kneetrack.io.sync``).

    python benchmarks/sync_offset.py [--shared ../shared] [--athletes 5]

Real pairs recorded on one clock (so the true offset is 0) and simulated pairs are given to
``synchronise`` as if their clocks were not shared: the shank's clock reads 3.21 s ahead and its
file starts 0.5 s later. Printed: the error of the offset (ms) from the gyroscope correlation
alone, from the correlation refined by the hinge-constrained correlation (what kneetrack did
before), and what ``synchronise`` gives now: the correlation alone where the two rates correlate at
r >= 0.95 (one waveform: squats, jumps), else the hinge-residual scan's offset where its minimum is
sharp (contrast = median / least residual >= 4), else the refined correlation as before.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from kneetrack.io.loaders import read_sensor_file
from kneetrack.io.stream import SensorStream, build_stream
from kneetrack.io.sync import estimate_offset, refine_offset, synchronise
from kneetrack.simulate import random_athlete, simulate_trial

sys.path.insert(0, str(Path(__file__).resolve().parent))
from accuracy_real import PAIRS

SHIFT_S = 3.21
LATE_S = 0.5
MOTIONS = ("walking", "jogging", "running", "squats", "jumps")


def unsynced(t: np.ndarray, acc: np.ndarray, gyr: np.ndarray, rate: float, name: str, shift_s: float = 0.0,
             late_s: float = 0.0) -> SensorStream:
    keep = t - t[0] >= late_s - 1e-9
    meta = {"format": "generic", "source": f"/virtual/{name}", "nominal_rate_hz": rate,
            "clock": {"kind": "file_time", "shared": False}}
    return build_stream(t[keep] - t[0] + shift_s, acc[keep], gyr[keep], meta)


def errors_ms(thigh: SensorStream, shank: SensorStream) -> tuple[float, float, float, float, float]:
    """(correlation, correlation + hinge refinement, now) errors in ms, the correlation's r and the scan's
    contrast (NaN: not scanned)."""
    th = unsynced(thigh.t_s, thigh.acc_m_s2, thigh.gyr_rad_s, thigh.meta["nominal_rate_hz"], "thigh")
    sh = unsynced(shank.t_s, shank.acc_m_s2, shank.gyr_rad_s, shank.meta["nominal_rate_hz"], "shank",
                  shift_s=SHIFT_S, late_s=LATE_S)
    truth = -SHIFT_S  # shank time + offset = thigh time
    base = float(th.t_s[0] - sh.t_s[0])
    coarse = base + estimate_offset(th.t_s, th.gyr_rad_s, sh.t_s + base, sh.gyr_rad_s)["offset_s"]
    before = refine_offset(th.t_s, th.gyr_rad_s, sh.t_s, sh.gyr_rad_s, coarse)
    rep = synchronise(th, sh).report["sync"]
    contrast = rep.get("hinge_contrast")
    return (1e3 * (coarse - truth), 1e3 * ((before["offset_s"] if before["ok"] else coarse) - truth),
            1e3 * (rep["offset_s"] - truth), rep["coarse_r"], float("nan") if contrast is None else contrast)


def _contrast(c: float) -> str:
    return "not scanned" if np.isnan(c) else f"{c:.1f}"


def row(name: str, e: tuple[float, float, float, float, float]) -> str:
    return f"| {name} | {e[0]:+.0f} | {e[1]:+.0f} | {e[2]:+.0f} | {e[3]:.2f} | {_contrast(e[4])} |"


def real_pairs(shared: Path) -> list[tuple[str, SensorStream, SensorStream]]:
    here = Path(__file__).resolve().parents[1] / "tests" / "data"
    out = [("scikit-kinematics walk (Xsens, 120 Hz)",
            read_sensor_file(here / "scikit_kinematics_walking" / "walking_xsens_upperLeg.txt"),
            read_sensor_file(here / "scikit_kinematics_walking" / "walking_xsens_lowerLeg.txt"))]
    g = shared / "data" / "real" / "gaittoolbox-S02-walk"
    if g.is_dir():
        for side, th, sh, where in PAIRS:
            out.append((f"gaittoolbox {side}, {where} (Xsens MTw, 100 Hz)",
                        read_sensor_file(g / f"S02-Trial-Walk-1-000_{th}.txt"),
                        read_sensor_file(g / f"S02-Trial-Walk-1-000_{sh}.txt")))
    u = shared / "data" / "unlabelled"
    for k in (1, 2):
        d = u / f"imt-knee_tracking{k}"
        if d.is_dir():
            out.append((f"imt knee_tracking{k} (Movella DOT, 60 Hz)", read_sensor_file(d / "femur.csv"),
                        read_sensor_file(d / "tibia.csv")))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parents[1]
    ap.add_argument("--shared", default=str(here.parent / "shared"))
    ap.add_argument("--athletes", type=int, default=5)
    args = ap.parse_args()
    print(f"Offset error (ms) with the shank clock {SHIFT_S} s ahead and its file starting {LATE_S} s later.\n")
    header = ("| pair | correlation only ms | + hinge refinement (before) ms | now ms | correlation r | scan contrast |\n"
              "|---|---|---|---|---|---|")
    print("Real pairs recorded on one clock (true offset 0):\n")
    print(header)
    for name, th, sh in real_pairs(Path(args.shared)):
        print(row(name, errors_ms(th, sh)))
    print(f"\nSimulator, 100 Hz, 30 s, {args.athletes} athletes (seeds 101..): mean |error| (worst) per motion.\n")
    print("| motion | correlation only ms | + hinge refinement (before) ms | now ms | correlation r (least) | "
          "scan contrast (least) |")
    print("|---|---|---|---|---|---|")
    for motion in MOTIONS:
        errs = []
        for i in range(args.athletes):
            seed = 101 + i
            tr = simulate_trial(motion, 30.0, 100.0, random_athlete(seed, side="right" if i % 2 == 0 else "left"), seed)
            rec = tr.recording
            th = unsynced(rec.t_s, rec.acc("thigh"), rec.gyr("thigh"), 100.0, "thigh")
            sh = unsynced(rec.t_s, rec.acc("shank"), rec.gyr("shank"), 100.0, "shank")
            th.meta["nominal_rate_hz"] = sh.meta["nominal_rate_hz"] = 100.0
            errs.append(errors_ms(th, sh))
        e = np.array(errs)
        cells = " | ".join(f"{np.abs(e[:, k]).mean():.0f} ({np.abs(e[:, k]).max():.0f})" for k in range(3))
        print(f"| {motion} | {cells} | {e[:, 3].min():.2f} | {_contrast(e[:, 4].min())} |")


if __name__ == "__main__":
    main()
