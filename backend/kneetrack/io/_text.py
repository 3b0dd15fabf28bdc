"""Low-level reading of delimited text exports: decoding, preamble, header line,
delimiter, and numeric columns with error messages that name the file, line and
column. Used by every text-format reader; knows nothing about any device."""

from __future__ import annotations

import io
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from kneetrack.errors import FormatError
from kneetrack.io.cut_end import CUT_NOTE

if TYPE_CHECKING:
    import pandas as pd

_DELIMITERS = ("\t", ";", ",", "|")
_NUMBER_RE = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
_DECIMAL_COMMA_RE = re.compile(r"^[+-]?\d+,\d+([eE][+-]?\d+)?$")
_MISSING = {"", "nan", "NaN", "NAN", "-nan", "NA", "N/A", "null", "NULL", "-"}


def delimiter_name(delim: str) -> str:
    return {"\t": "TAB", ";": "semicolon", ",": "comma", "|": "pipe", " ": "space", r"\s+": "whitespace"}.get(
        delim, repr(delim)
    )


def read_bytes(path: str | Path, what: str = "a sensor export") -> bytes:
    """The file's bytes; a clear error when it is missing, a folder or empty (``what`` it should be)."""
    p = Path(path)
    if not p.exists():
        raise FormatError("file not found.", source=str(path))
    if p.is_dir():
        raise FormatError(f"is a folder, not a file; give the path of {what}.", source=str(path))
    data = p.read_bytes()
    if not data.strip():
        raise FormatError(
            f"the file is empty; expected {what} with a header line and one row per sample.",
            source=str(path),
        )
    return data


def read_start(path: str | Path, n_bytes: int, what: str = "a sensor export") -> tuple[bytes, bool]:
    """The first ``n_bytes`` of the file and whether it is longer, with :func:`read_bytes`' errors
    (without reading a long file whole)."""
    p = Path(path)
    if not p.exists() or p.is_dir():
        read_bytes(path, what)  # raises
    with open(p, "rb") as fh:
        data = fh.read(n_bytes + 1)
    if not data.strip():
        data = read_bytes(path, what)  # raises unless blanks come before the data
    return data[:n_bytes], len(data) > n_bytes


def decode_text(data: bytes, source: str) -> str:
    """Decode an export: UTF-8 (with or without BOM), UTF-16 (spreadsheet 'Unicode text'), else cp1252."""
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        try:
            return data.decode("utf-16")
        except UnicodeDecodeError:
            raise FormatError("the file starts like UTF-16 text but does not decode as UTF-16.", source=source) from None
    if b"\x00" in data[:4096]:
        raise FormatError(
            "this is a binary file, not a text export. If it is a NilsPod .bin pass --format nilspod; "
            "otherwise export the recording as CSV/TXT from the sensor's app.",
            source=source,
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("cp1252", errors="replace")


def is_number(s: str) -> bool:
    return bool(_NUMBER_RE.match(s.strip()))


def split_fields(line: str, delim: str) -> list[str]:
    if delim == r"\s+":
        return line.split()
    return [f.strip().strip('"').strip() for f in line.split(delim)]


def guess_delimiter(header: str, sample_lines: list[str]) -> str:
    """The delimiter that splits the header and the data lines into the same, largest number of fields."""
    best, best_score = None, 0
    for d in _DELIMITERS:
        n = header.count(d)
        if n == 0:
            continue
        counts = [ln.count(d) for ln in sample_lines[:20] if ln.strip()]
        consistent = sum(c == n for c in counts)
        score = n + 1000 * consistent
        if score > best_score:
            best, best_score = d, score
    if best is not None:
        return best
    if " " in header.strip():
        n = len(header.split(" "))
        if all(len(ln.split(" ")) == n for ln in sample_lines[:20] if ln.strip()):
            return " "
        return r"\s+"
    return ","


@dataclass
class TextTable:
    """A delimited table found in a text file; ``cells`` holds raw strings."""

    source: str
    preamble: list[str]
    columns: list[str]
    delimiter: str
    cells: pd.DataFrame
    line_numbers: np.ndarray  # (N,) 1-based line number in the file of each row
    notes: list[str] = field(default_factory=list)
    decimal_comma: bool = False

    def has(self, name: str) -> bool:
        return name in self.columns

    def numeric(self, name: str, *, allow_missing: bool = True) -> np.ndarray:
        """Column ``name`` as float64; missing cells (empty, NaN) become NaN.

        Any other non-numeric cell raises a FormatError naming its line and column.
        """
        import pandas as pd

        raw = self.cells[name].astype(str).str.strip().str.strip('"')
        if self.decimal_comma:
            raw = raw.str.replace(",", ".", regex=False)
        values = pd.to_numeric(raw, errors="coerce").to_numpy(np.float64)
        bad = np.isnan(values) & ~raw.isin(_MISSING).to_numpy()
        if bad.any():
            i = int(np.argmax(bad))
            hint = ""
            if "," in raw.iloc[i] and self.delimiter != ",":
                hint = " It looks like a decimal comma; re-export with a decimal point, or save as CSV with ';' between fields."
            elif any(d in raw.iloc[i] for d in _DELIMITERS if d != self.delimiter):
                hint = (
                    f" The value contains another delimiter than the {delimiter_name(self.delimiter)} the header uses;"
                    " the file mixes delimiters (was it re-saved by a spreadsheet?)."
                )
            raise FormatError(
                f"line {int(self.line_numbers[i])}, column {name!r}: expected a number, found {raw.iloc[i]!r}.{hint}",
                source=self.source,
            )
        if not allow_missing and np.isnan(values).any():
            i = int(np.argmax(np.isnan(values)))
            raise FormatError(
                f"line {int(self.line_numbers[i])}, column {name!r}: the value is missing.", source=self.source
            )
        return values

    def __len__(self) -> int:
        return len(self.cells)


def find_header(lines: list[str], is_header: Callable[[list[str]], bool], delim: str | None) -> int | None:
    for i, line in enumerate(lines[:400]):
        if not line.strip():
            continue
        d = delim or guess_delimiter(line, lines[i + 1 : i + 21])
        if is_header(split_fields(line, d)):
            return i
    return None


def parse_table(
    text: str,
    source: str,
    header_index: int,
    delimiter: str | None = None,
    *,
    n_header_lines: int = 1,
) -> TextTable:
    """Parse the table whose header is on line ``header_index`` (0-based) of ``text``.

    ``n_header_lines`` > 1 skips further header rows (e.g. a units row).
    """
    lines = text.splitlines()
    header = lines[header_index]
    body_start = header_index + n_header_lines
    delim = delimiter or guess_delimiter(header, lines[body_start : body_start + 20])
    columns = unique_names(split_fields(header, delim))
    kept = [(i + 1, ln) for i, ln in enumerate(lines[body_start:], start=body_start) if ln.strip()]
    notes: list[str] = []
    if len(kept) >= 2 and text and text[-1] not in "\r\n" and _looks_cut(kept[-1][1], kept[-2][1], delim):
        # no line break at the end and a shorter last number: the file was cut inside that number
        notes.append(f"the last line ({kept[-1][0]}) has no line break and a shortened value ({CUT_NOTE}); dropped")
        kept = kept[:-1]
    if not kept:
        raise FormatError(
            f"the header (line {header_index + 1}) is followed by no samples; the file is truncated or the export "
            "was stopped before recording.",
            source=source,
        )
    line_numbers = np.array([k for k, _ in kept], dtype=np.int64)
    ncol = len(columns)
    fast = _fast_cells(kept, delim, ncol, columns)
    if fast is not None:
        table = TextTable(source, lines[:header_index], columns, delim, fast, line_numbers, notes)
        table.decimal_comma = delim != "," and _looks_decimal_comma(fast)
        return table
    rows = [split_fields(ln, delim) for _, ln in kept]
    lengths = np.array([len(r) for r in rows])
    # trailing empty fields (spreadsheet padding, trailing delimiter) are harmless
    rows = [_trim_trailing_empty(r, ncol) for r in rows]
    lengths = np.array([len(r) for r in rows])
    too_long = np.flatnonzero(lengths > ncol)
    if len(too_long):
        i = int(too_long[0])
        raise FormatError(
            f"line {int(line_numbers[i])} has {lengths[i]} fields but the header (line {header_index + 1}) has {ncol} "
            f"{delimiter_name(delim)}-separated columns. Check that the whole file uses one delimiter.",
            source=source,
        )
    short = np.flatnonzero(lengths < ncol)
    for i in short[:1000]:
        other = [d for d in _DELIMITERS if d != delim and d in kept[i][1] and not (d == "," and delim == ";")]
        if other and lengths[i] < ncol / 2:
            raise FormatError(
                f"line {int(line_numbers[i])} is split by {delimiter_name(other[0])} but the header (line "
                f"{header_index + 1}) uses {delimiter_name(delim)} as delimiter. Use one delimiter in the whole file "
                "(re-export it, or fix the line).",
                source=source,
            )
    if len(short):
        if len(short) == 1 and short[0] == len(rows) - 1:
            notes.append(f"last line {int(line_numbers[-1])} is incomplete ({CUT_NOTE}); it was dropped")
        else:
            notes.append(
                f"{len(short)} line(s) have fewer fields than the header (first: line {int(line_numbers[short[0]])}); "
                "their missing values are treated as missing samples"
            )
        keep = lengths >= ncol
        if short[-1] == len(rows) - 1:
            keep[-1] = False
        # a line break inside a row leaves a complete-looking first part ("...,0" of "...,0.8365"):
        # where the two lines read as one row, the row before the fragment goes too
        broken = [i - 1 for i in short if i > 0 and lengths[i - 1] == ncol
                  and len(split_fields(kept[i - 1][1] + kept[i][1], delim)) == ncol]
        if broken:
            keep[broken] = False
            notes.append(f"{len(broken)} line(s) look broken in two by a line break (first: line "
                         f"{int(line_numbers[broken[0]])}); both parts were dropped")
        rows = [r if len(r) == ncol else r + [""] * (ncol - len(r)) for r, k in zip(rows, keep)]
        rows = [r for r, k in zip(rows, keep) if k]
        line_numbers = line_numbers[keep]
    if not rows:
        raise FormatError("no complete data line after the header; the file is truncated.", source=source)
    import pandas as pd

    cells = pd.DataFrame(rows, columns=columns, dtype=str)
    table = TextTable(source, lines[:header_index], columns, delim, cells, line_numbers, notes)
    table.decimal_comma = delim != "," and _looks_decimal_comma(cells)
    return table


def _fast_cells(kept: list[tuple[int, str]], delim: str, ncol: int, columns: list[str]) -> pd.DataFrame | None:
    """pandas' C parser for the common case: every line has exactly the header's number of fields and no quotes.
    None sends the table down the careful line-by-line path (with its line-numbered messages)."""
    if len(kept) < 200 or len(delim) != 1 or delim == " ":
        return None
    body = "\n".join(ln for _, ln in kept)
    if '"' in body:
        return None
    counts = np.fromiter((ln.count(delim) for _, ln in kept), dtype=np.int64, count=len(kept))
    if not (counts == ncol - 1).all():
        return None
    import pandas as pd

    try:
        df = pd.read_csv(io.StringIO(body), sep=delim, header=None, names=list(range(ncol)), dtype=str,
                         na_filter=False, engine="c", quoting=3, skip_blank_lines=False)
    except Exception:
        return None
    if len(df) != len(kept):
        return None
    df.columns = columns
    return df


def _decimals(field: str) -> int:
    f = field.strip()
    return len(f.split(".", 1)[1]) if "." in f else -1


def _looks_cut(last: str, previous: str, delim: str) -> bool:
    """True if a field of ``last`` has fewer decimals (or digits) than the same field of ``previous``."""
    a, b = split_fields(last, delim), split_fields(previous, delim)
    if len(a) < len(b):
        return True
    if not a:
        return False
    x, y = a[min(len(a), len(b)) - 1], b[min(len(a), len(b)) - 1]
    if is_number(x) and is_number(y):
        return _decimals(x) < _decimals(y) or (_decimals(y) < 0 and len(x.lstrip("+-")) < len(y.lstrip("+-")))
    return False


def unique_names(names: list[str]) -> list[str]:
    """Column names made unique: blanks named ``_emptyN``, repeats suffixed ``.1``, ``.2`` ..."""
    seen: dict[str, int] = {}
    out = []
    for i, n in enumerate(names):
        n = n or f"_empty{i}"
        if n in seen:
            seen[n] += 1
            n = f"{n}.{seen[n]}"
        else:
            seen[n] = 0
        out.append(n)
    return out


def _trim_trailing_empty(row: list[str], ncol: int) -> list[str]:
    while len(row) > ncol and row[-1] == "":
        row = row[:-1]
    return row


def _looks_decimal_comma(cells: pd.DataFrame) -> bool:
    sample = cells.head(50).to_numpy().ravel()
    n_dc = sum(bool(_DECIMAL_COMMA_RE.match(str(s).strip())) for s in sample)
    n_dot = sum(bool(_NUMBER_RE.match(str(s).strip())) and "." in str(s) for s in sample)
    return n_dc > 0 and n_dc >= n_dot


def preamble_values(lines: list[str]) -> dict[str, str]:
    """``Key: value`` / ``Key:,value`` / ``// Key: value`` preamble lines as a dict (keys lower-case, stripped)."""
    out: dict[str, str] = {}
    for line in lines:
        s = line.strip().lstrip("/").strip().strip('"')
        if ":" not in s:
            continue
        key, _, value = s.partition(":")
        value = value.strip().strip(",;\t").strip()
        value = re.split(r"[,;\t]{1,}", value)[0].strip().strip('"') if value else value
        out[key.strip().lower()] = value
    return out


def rate_from_text(value: str | None) -> float | None:
    """'100.0Hz' -> 100.0; None when absent or not a positive number."""
    if not value:
        return None
    m = re.search(r"(\d+(?:[.,]\d+)?)", value)
    if not m:
        return None
    rate = float(m.group(1).replace(",", "."))
    return rate if 0 < rate < 100000 else None


# ------------------------------------------------------------------ column names
def norm_name(name: str) -> str:
    """'Acc_X' -> 'accx', 'Mat[1][1]' -> 'mat11', 'Gyr X (deg/s)' -> 'gyrxdegs'."""
    return re.sub(r"[^0-9a-z]", "", name.lower())


def unit_in_name(name: str) -> str | None:
    """The unit a column header states, e.g. 'Gyr_X (deg/s)' -> 'deg/s', 'AccX_g' -> 'g'; None if none."""
    n = name.lower().replace(" ", "")
    for pat, unit in (
        (r"\(g\)|\[g\]|_g$", "g"), (r"\(mg\)|\[mg\]|_mg$", "mg"),
        (r"m/s\^?2|m/s²|m\.s-2|ms-2|m_s2|mps2", "m/s2"),
        (r"deg/s|°/s|dps|deg_s|degs\b|degpersec", "deg/s"), (r"rad/s|rad_s|rads\b|radpersec", "rad/s"),
    ):
        if re.search(pat, n):
            return unit
    return None
