"""The report's figures as SVG (vector in the PDF): the knee-angle trace, the normalised cycle's
mean ± SD, the athlete's progress. matplotlib with its Agg/SVG backend, no window; the numbers
drawn are the ones the API answers (content.py), nothing is recomputed."""

from __future__ import annotations

import io
import threading

import matplotlib

matplotlib.use("Agg")  # never a window, whatever the environment says
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

_LOCK = threading.Lock()  # pyplot's state is global: one figure at a time in this process
_LINE = "#1f5fa8"
_BAND = "#9ec3ea"
_STYLE = {"font.size": 8, "axes.spines.top": False, "axes.spines.right": False, "svg.fonttype": "path",
          "axes.grid": True, "grid.alpha": 0.3, "svg.hashsalt": "kneetrack"}


def _svg(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="svg", bbox_inches="tight", metadata={"Date": None})
    plt.close(fig)
    return buf.getvalue()


def _floats(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def trace_svg(t_s: list, knee_deg: list, width_in: float = 7.0) -> bytes:
    with _LOCK, plt.rc_context(_STYLE):
        fig, ax = plt.subplots(figsize=(width_in, 1.6))
        ax.plot(_floats(t_s), _floats(knee_deg), color=_LINE, lw=0.7)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("knee flexion (°)")
        return _svg(fig)


def cycle_svg(cycle: dict, kind: str, width_in: float = 3.4) -> bytes:
    pct, mean, sd = _floats(cycle["pct"]), _floats(cycle["mean_deg"]), _floats(cycle["sd_deg"])
    with _LOCK, plt.rc_context(_STYLE):
        fig, ax = plt.subplots(figsize=(width_in, 2.2))
        ax.fill_between(pct, mean - sd, mean + sd, color=_BAND, lw=0, label="± 1 SD")
        ax.plot(pct, mean, color=_LINE, lw=1.2, label="mean")
        ax.set_xlabel("gait cycle (%)" if kind == "gait" else "repetition (%)")
        ax.set_ylabel("knee flexion (°)")
        ax.set_xlim(0, 100)
        ax.legend(loc="upper left", frameon=False)
        return _svg(fig)


def progress_svg(points: list[dict], ylabel: str, width_in: float = 3.4) -> bytes:
    dates = [p["date"] for p in points]
    x = np.arange(len(points))
    mean, sd = _floats([p["mean"] for p in points]), _floats([p["sd"] for p in points])
    with _LOCK, plt.rc_context(_STYLE):
        fig, ax = plt.subplots(figsize=(width_in, 1.9))
        ax.errorbar(x, mean, yerr=sd, color=_LINE, marker="o", ms=4, capsize=3, lw=1)
        ax.set_xticks(x, dates, rotation=30, ha="right")
        ax.set_xlim(-0.5, max(len(points) - 0.5, 0.5))
        ax.set_ylabel(ylabel)
        return _svg(fig)
