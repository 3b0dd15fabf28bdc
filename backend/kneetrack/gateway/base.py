"""The sensor-source interface and its registry.

A source is one sensor family (x-io NGIMU over UDP, Movella DOT over Bluetooth LE, a CSV line
stream). It finds the sensors it can reach, and while it runs it hands every sample and every
battery/signal reading to a :class:`Sink`. It knows nothing about sessions, clocks or packets.
A new family is one module in ``kneetrack/gateway/sources/`` that calls :func:`register` and its
name in ``_MODULES`` below.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from kneetrack.errors import InputError

_MODULES = ("ngimu", "dot", "line")


class Sink(Protocol):
    """Where a source puts what its sensors deliver (the runner's)."""

    def now(self) -> float:
        """The gateway's clock (s), for a sample that comes without a device time."""

    def sample(self, sensor_id: str, role: str | None, device_s: float, acc_m_s2, gyr_rad_s) -> None:
        """One sample: device time (s), acceleration (3,) in m/s^2 (gravity included), angular rate
        (3,) in rad/s. ``role`` is "thigh"/"shank" when the source knows it, else None."""

    def info(self, sensor_id: str, *, battery_pct: float | None = None, rssi_dbm: float | None = None,
             connected: bool | None = None) -> None:
        """A battery level (0-100 %), a radio signal strength (dBm) or a (dis)connection."""


class Source(Protocol):
    """A sensor family's adapter. One that must scan and connect to see its sensors (Bluetooth) may
    also have ``async list(seconds) -> [{"id", "role", "battery_pct", "rssi_dbm", "rate_hz"}]`` for
    ``--list``; otherwise ``--list`` runs it for that long and reports what its sink saw."""

    name: str

    async def run(self, sink: Sink) -> None:
        """Stream until cancelled (stop the sensors cleanly on the way out)."""


@dataclass(frozen=True)
class SourceFamily:
    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    build: Callable[[argparse.Namespace], Source]  # thigh/shank ids are args.thigh / args.shank


_FAMILIES: dict[str, SourceFamily] = {}


def register(family: SourceFamily) -> None:
    _FAMILIES[family.name] = family


def families() -> dict[str, SourceFamily]:
    """Every sensor family, in listing order (their modules imported on first use)."""
    for mod in _MODULES:
        importlib.import_module(f"kneetrack.gateway.sources.{mod}")
    return dict(_FAMILIES)


ONE_LEG_ROLES = ("thigh", "shank")
BILATERAL_ROLES = ("left_thigh", "left_shank", "right_thigh", "right_shank")


def sensor_ids(args: argparse.Namespace) -> dict[str, str]:
    """The sensor ids the command line names, by role: ``--thigh/--shank`` (one leg) or
    ``--left-thigh/--left-shank/--right-thigh/--right-shank`` (both knees); {} when none is given."""
    one = {r: getattr(args, r, None) for r in ONE_LEG_ROLES}
    both = {r: getattr(args, r, None) for r in BILATERAL_ROLES}
    given_one, given_both = [r for r, v in one.items() if v], [r for r, v in both.items() if v]
    if given_one and given_both:
        raise InputError("give either --thigh and --shank (one leg) or the four --left-thigh, --left-shank, "
                         "--right-thigh, --right-shank (both knees), not both kinds.")
    if given_both:
        if len(given_both) < 4:
            missing = ", ".join("--" + r.replace("_", "-") for r in BILATERAL_ROLES if r not in given_both)
            raise InputError(f"both knees need four sensors: also give {missing} (--list shows the ids).")
        return both
    if len(given_one) == 1:
        raise InputError("give both --thigh ID and --shank ID (kneetrack gateway SOURCE --list shows the ids).")
    return one if given_one else {}


def family(name: str) -> SourceFamily:
    fams = families()
    if name not in fams:
        raise InputError(f"unknown sensor source {name!r}; use one of {', '.join(fams)}.")
    return fams[name]
