"""What a logger-format reader declares (:class:`Reader`), what it is given to sniff
(:class:`Head`) and to read (:class:`SensorRequest`).

Each reader module (``native_csv``, ``xsens``, ``nilspod``, ``axivity``, ``ngimu``, ``apdm``,
``opensense``, ``generic``) ends with ``READERS = (Reader(...), ...)``; :mod:`kneetrack.io.registry`
collects them, and :mod:`kneetrack.io.loaders` reads through them without naming any format.
See docs/formats.md, "Adding a format"."""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kneetrack.errors import SensorChoiceError
from kneetrack.io.stream import SensorStream

if TYPE_CHECKING:
    from kneetrack.recording import Recording

RAW_DATA_HINT = "export the raw accelerometer and gyroscope channels"


class Files(str, enum.Enum):
    """How a format's files hold a recording's two sensors."""

    ONE_PER_SENSOR = "one_per_sensor"  # one file per sensor: --thigh A --shank B
    ONE_OR_PER_SENSOR = "one_or_per_sensor"  # one file may hold both (--columns says which is which), or one each
    ONE_FOR_BOTH = "one_for_both"  # one file holds both segments (kneetrack's native CSV)


@dataclass(frozen=True)
class Head:
    """The start of a file, as every reader's ``sniff`` sees it.

    ``data`` is the first 64 KiB; ``binary`` is True when it holds NUL bytes (and no UTF-16 byte
    order mark). For text, ``lines`` are its decoded lines (the last dropped when the cut may have
    split it) and ``low`` the first 200 of them stripped and lower-cased. ``memo`` lets the readers
    of one family share a costly look (the two Xsens readers do)."""

    path: Path
    data: bytes
    binary: bool
    lines: list[str] = field(default_factory=list)
    low: list[str] = field(default_factory=list)
    memo: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SensorRequest:
    """What to read from one file: the parsed ``--columns`` mapping, units the user declared, the
    sensor label of a multi-sensor file and the segment ("thigh"/"shank") the file stands for."""

    mapping: dict[str, str] = field(default_factory=dict)
    acc_unit: str | None = None
    gyr_unit: str | None = None
    sensor: str | None = None
    segment: str | None = None


ReadOne = Callable[[Path, SensorRequest], SensorStream]
ReadPair = Callable[[Path, SensorRequest], "tuple[SensorStream, SensorStream]"]


@dataclass(frozen=True)
class Reader:
    """One logger format.

    * ``name``: the ``--format`` value (also ``meta["format"]`` of what it reads); ``aliases``:
      other spellings accepted for it.
    * ``description``: the format in a sentence ("an Xsens DOT export").
    * ``sniff(head) -> bool``: whether a file is this format, from its content only. Readers are
      asked in ``sniff_order`` (lowest first); ``binary`` readers see only binary files, the
      others only text. The first that says yes wins.
    * ``read(path, request) -> SensorStream``: one sensor.
    * ``files``: whether a recording is one file per sensor, one file for both, or either.
      Unless ``ONE_PER_SENSOR``, ``read_pair(path, request) -> (thigh, shank)`` reads both from one
      file (raising a FormatError that says which option is missing when it cannot tell them apart).
    * ``read_whole(path, side) -> (Recording, report)``: a file that is already a recording, read
      as it is when no resampling or timing is asked (the native CSV).
    * ``hint``: how to fix an export of this format that has no raw accelerometer or gyroscope.
    """

    name: str
    description: str
    sniff: Callable[[Head], bool]
    sniff_order: int
    read: ReadOne
    aliases: tuple[str, ...] = ()
    binary: bool = False
    files: Files = Files.ONE_PER_SENSOR
    read_pair: ReadPair | None = None
    read_whole: Callable[[Path, str], tuple[Recording, dict]] | None = None
    hint: str = RAW_DATA_HINT

    def __post_init__(self) -> None:
        if (self.read_pair is None) != (self.files is Files.ONE_PER_SENSOR):
            raise ValueError(f"reader {self.name!r}: read_pair is needed exactly when a file may hold both sensors")


def several_sensors_error(fmt: str, labels: list[str], path: Path | str) -> SensorChoiceError:
    """The error of a file of several sensors read without saying which is which: it lists them."""
    return SensorChoiceError(
        f"this {fmt} file holds {len(labels)} sensors ({', '.join(labels)}); say which is the thigh and which "
        "the shank with --columns thigh=LABEL,shank=LABEL.",
        sensor_labels=labels, file_format=fmt, source=str(path))


def labelled_pair(fmt: str, read: ReadOne, labels: Callable[[Path], list[str]], path: Path,
                  request: SensorRequest) -> tuple[SensorStream, SensorStream]:
    """Thigh and shank from a file of several labelled sensors, named by ``--columns thigh=A,shank=B``
    (for ``read_pair`` of such formats: ``functools.partial(labelled_pair, NAME, read, LABELS)``, where
    ``LABELS(path)`` lists the sensors the file holds)."""
    mapping = request.mapping
    if "thigh" not in mapping or "shank" not in mapping:
        raise several_sensors_error(fmt, labels(path), path)
    units = {"acc_unit": request.acc_unit, "gyr_unit": request.gyr_unit}
    return (read(path, SensorRequest(sensor=mapping["thigh"], **units)),
            read(path, SensorRequest(sensor=mapping["shank"], **units)))
