"""The logger formats kneetrack reads: every reader module's ``READERS``
(:class:`~kneetrack.io.reader.Reader`), their names and aliases, and detection of a file's
format from its content.

A new format is one module ending with ``READERS = (Reader(...),)`` plus its line in
``_MODULES`` below (docs/formats.md, "Adding a format"). :func:`register` adds a reader from
outside the package (a plug-in, a test)."""

from __future__ import annotations

import importlib
from pathlib import Path

from kneetrack.errors import FormatError, InputError
from kneetrack.io import _text
from kneetrack.io.reader import Head, Reader

# listed in this order (--format choices, error messages); asked in each reader's sniff_order
_MODULES = (
    "native_csv",
    "xsens_dot",
    "mtmanager",
    "nilspod",
    "axivity",
    "ngimu",
    "apdm",
    "opensense",
    "generic",
)

_HEAD_BYTES = 65536
_READERS: list[Reader] = [r for m in _MODULES for r in importlib.import_module(f"kneetrack.io.{m}").READERS]


def readers() -> tuple[Reader, ...]:
    """Every registered reader, in listing order."""
    return tuple(_READERS)


def format_names() -> tuple[str, ...]:
    """The ``--format`` values besides "auto"."""
    return tuple(r.name for r in _READERS)


def format_aliases() -> dict[str, str]:
    """Other spellings of the format names: alias -> name."""
    return {a: r.name for r in _READERS for a in r.aliases}


def is_format_name(fmt: str) -> bool:
    """True for a reader's name or alias, as written (no normalisation)."""
    return fmt in format_names() or fmt in format_aliases()


def get(name: str) -> Reader:
    """The reader called ``name`` (a canonical name: see :func:`canonical_format`)."""
    for r in _READERS:
        if r.name == name:
            return r
    raise KeyError(name)


def canonical_format(fmt: str | None) -> str:
    """'auto' or a reader's name, from a name or alias in any case ('-' for '_'); InputError otherwise."""
    f = (fmt or "auto").strip().lower().replace("-", "_")
    f = format_aliases().get(f, f)
    if f != "auto" and f not in format_names():
        raise InputError(f"unknown format {fmt!r}; use auto or one of {', '.join(format_names())}.")
    return f


def register(reader: Reader) -> None:
    """Add a reader (after the built-in ones); its name and aliases must be new."""
    taken = set(format_names()) | set(format_aliases()) | {"auto"}
    clash = sorted(({reader.name, *reader.aliases}) & taken)
    if clash:
        raise ValueError(f"format name(s) {', '.join(clash)} already taken")
    _READERS.append(reader)


def unregister(name: str) -> None:
    """Remove the reader called ``name``."""
    _READERS.remove(get(name))


# ------------------------------------------------------------------ detection
def read_head(path: str | Path) -> Head:
    """The start of ``path`` as the readers' ``sniff`` sees it."""
    src = str(path)
    head, longer = _text.read_start(path, _HEAD_BYTES)
    if head[:2] not in (b"\xff\xfe", b"\xfe\xff") and b"\x00" in head[:4096]:
        return Head(Path(path), head, binary=True)
    lines = _text.decode_text(head, src).splitlines()
    if longer and lines:
        lines = lines[:-1]  # the cut may split the last line
    return Head(Path(path), head, binary=False, lines=lines, low=[ln.strip().lower() for ln in lines[:200]])


def detect_format(path: str | Path) -> str:
    """The format of ``path`` judged from its content (never from its name)."""
    head = read_head(path)
    for reader in sorted((r for r in _READERS if r.binary == head.binary), key=lambda r: r.sniff_order):
        if reader.sniff(head):
            return reader.name
    if head.binary:
        raise FormatError(
            "binary file of an unknown format. kneetrack reads NilsPod .bin and Axivity AX6 .cwa files and text exports "
            "(CSV/TXT); "
            "export the recording as text from the sensor's app.",
            source=str(path),
        )
    raise FormatError("no reader recognises this text file; give its layout with --format generic --columns ...",
                      source=str(path))
