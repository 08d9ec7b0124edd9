"""Reading the columns a recording format uses from a CSV file, within fixed limits.

The header is the first non-blank row; blank rows are skipped. Only the columns a format
asks for are kept, converted to float64 block by block, so memory follows the data used,
not the file. Limits, each refused with an error naming the file and line:

- a file of more than :data:`MAX_CSV_BYTES` (1 GiB);
- a row of more than :data:`MAX_ROW_CHARS` characters (1 MiB), checked while the row is
  read, so an endless line stops there;
- a row of more than :data:`MAX_COLUMNS` cells (10,000);
- more than :data:`~pikupiku_usd.reference.segments.MAX_VALUES` values (20 million) in the
  columns used.

A gzip-compressed CSV (recognised by its first bytes, whatever its name) is read the same
way, decompressed as it is read: no temporary file, and the size limit counts the
decompressed bytes, so a small file that inflates past it stops there.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
import operator
import re
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Callable, Iterable, Iterator, Sequence, TextIO

import numpy as np

from ..errors import ReferenceDataError
from .segments import check_value_count

#: Largest reference CSV read, in bytes (1 GiB).
MAX_CSV_BYTES = 1 << 30
#: Longest row, in characters (1 MiB; tracker rows are a few kB).
MAX_ROW_CHARS = 1 << 20
#: Most cells in a row.
MAX_COLUMNS = 10_000
#: The first bytes of a gzip file.
GZIP_MAGIC = b"\x1f\x8b"
# Rows converted to float64 at a time.
_BLOCK_ROWS = 4096
# NaN as some C runtimes print it (Windows builds of OpenFace, for example).
_NAN_SPELLING = re.compile(r"^\s*[-+]?(nan\(ind\)|nan\(snan\)|-?nan|1\.#qnan|1\.#ind)\s*$", re.IGNORECASE)


@dataclass(frozen=True)
class Column:
    """A column a format reads: its position, how a cell becomes a float, and for messages
    what a cell should be and how to name the column (default: its header and number)."""

    index: int
    parse: Callable[[str], float] | None = None  # None: a number
    expected: str = "a number"
    label: str | None = None


@dataclass(frozen=True)
class CsvColumns:
    """What :func:`read_csv` returns: the header and the asked columns of every data row."""

    header: list[str]
    values: np.ndarray  # (rows, columns) float64, columns in the order asked
    lines: np.ndarray  # (rows,) int64: the file line each row ends on

    @property
    def row_count(self) -> int:
        return int(self.values.shape[0])


def number(text: str) -> float:
    """A cell as a float, NaN in any common spelling; ValueError when it is not a number."""
    return math.nan if _NAN_SPELLING.match(text) else float(text)


def sniff_header(head: bytes) -> list[str] | None:
    """The stripped cells of the first non-blank line of a text file's first bytes, or None."""
    if b"\x00" in head[:4096]:
        return None
    text = head.decode("utf-8-sig", errors="replace")
    for line in text.splitlines():
        if line.strip():
            return [cell.strip() for cell in next(csv.reader([line]))]
    return None


def first_of_each(pairs: Iterable[tuple[str, int]]) -> list[tuple[str, int]]:
    """(name, column) pairs in column order, keeping the first column of a repeated name."""
    first: dict[str, int] = {}
    for name, column in pairs:
        first.setdefault(name, column)
    return list(first.items())


def is_gzip(head: bytes) -> bool:
    """Whether a file's first bytes are those of a gzip file."""
    return head.startswith(GZIP_MAGIC)


class _Inflated(io.RawIOBase):
    """A gzip file's decompressed bytes, refused past :data:`MAX_CSV_BYTES`, and a damaged
    stream as the project's error."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._gzip = gzip.open(path, "rb")
        self.size = 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        try:
            count = self._gzip.readinto(buffer)
        except (OSError, EOFError, zlib.error) as exc:
            raise ReferenceDataError(f"{self.path}: a damaged gzip file ({exc}); compress the CSV again or give it uncompressed") from None
        self.size += count
        if self.size > MAX_CSV_BYTES:
            raise ReferenceDataError(
                f"{self.path}: more than the {MAX_CSV_BYTES} bytes a reference CSV may have once decompressed; split the "
                "recording into shorter files or export only the columns used"
            )
        return count

    def close(self) -> None:
        self._gzip.close()
        super().close()


def _binary(path: Path) -> BinaryIO:
    """The file's bytes, decompressed as they are read when it is gzip-compressed."""
    with open(path, "rb") as f:
        head = f.read(len(GZIP_MAGIC))
    return io.BufferedReader(_Inflated(path)) if is_gzip(head) else open(path, "rb")


def read_head(path: Path, size: int) -> bytes:
    """The first ``size`` bytes of the file, decompressed when it is gzip-compressed (what the sniffs see)."""
    with _binary(path) as f:
        return f.read(size)


class _RowBudget:
    """Feeds the csv reader lines, refusing a row that grows past :data:`MAX_ROW_CHARS`."""

    def __init__(self, path: Path, f: TextIO) -> None:
        self.path, self._file = path, f
        self.chars = 0  # of the row being read; reset by the caller after each row
        self.line = 0

    def __iter__(self) -> Iterator[str]:
        while line := self._file.readline(MAX_ROW_CHARS + 1):
            self.line += 1
            self.chars += len(line)
            if self.chars > MAX_ROW_CHARS:
                raise ReferenceDataError(
                    f"{self.path}: line {self.line}: a row longer than {MAX_ROW_CHARS} characters, where a recording's "
                    "rows have a few thousand; give the CSV the tracker wrote, or remove the line"
                )
            yield line


def read_csv(path: Path, pick: Callable[[list[str]], Sequence[Column]]) -> CsvColumns:
    """Read the columns ``pick(header)`` names from every non-blank data row.

    ``pick`` raises the format's own error when the header lacks what it needs (it gets
    ``[]`` for a file without a header).

    Raises
    ------
    ReferenceDataError
        A limit passed, malformed quoting, a row cut short, or a cell that does not parse,
        each naming the line (and the column).
    """
    size = path.stat().st_size
    if size > MAX_CSV_BYTES:
        raise ReferenceDataError(
            f"{path}: {size} bytes, more than the {MAX_CSV_BYTES} a reference CSV may have; split the recording into "
            "shorter files or export only the columns used (OpenFace: FeatureExtraction -aus)"
        )
    header: list[str] | None = None
    columns: Sequence[Column] = ()
    cells_of: Callable[[list[str]], Sequence[str]] = list
    width = 0
    blocks: list[np.ndarray] = []
    block: list[Sequence[str]] = []
    lines: list[int] = []
    # Undecodable bytes can only sit in text columns we do not use (the sniffed header is
    # CSV); in a used column they fail as a cell that does not parse, with its line.
    with io.TextIOWrapper(_binary(path), encoding="utf-8-sig", errors="replace", newline="") as f:
        budget = _RowBudget(path, f)
        reader = csv.reader(budget)
        try:
            for row in reader:
                budget.chars = 0
                if not any(cell.strip() for cell in row):
                    continue
                if len(row) > MAX_COLUMNS:
                    raise ReferenceDataError(
                        f"{path}: line {reader.line_num}: {len(row)} cells, more than the {MAX_COLUMNS} a reference CSV "
                        "may have; export only the columns used"
                    )
                if header is None:
                    header = [cell.strip() for cell in row]
                    columns = pick(header)
                    indices = [c.index for c in columns]
                    width = max(indices) + 1
                    cells_of = operator.itemgetter(*indices) if len(indices) > 1 else (lambda row: (row[indices[0]],))
                    continue
                if len(row) < width:
                    raise ReferenceDataError(
                        f"{path}: line {reader.line_num} has {len(row)} cells but column {header[width - 1]!r} is number "
                        f"{width}; the row is cut short: fix or remove it"
                    )
                check_value_count(
                    (len(lines) + 1) * len(columns), where=f"{path}: line {reader.line_num}", what=f"the {len(columns)} columns read"
                )
                block.append(cells_of(row))
                lines.append(reader.line_num)
                if len(block) == _BLOCK_ROWS:
                    blocks.append(_convert(path, header, columns, block, lines[-len(block):]))
                    block = []
        except csv.Error as exc:
            raise ReferenceDataError(f"{path}: line {reader.line_num}: malformed CSV ({exc}); fix the quoting") from exc
    if header is None:
        pick([])  # raises: the file has no header
        header = []
    if block:
        blocks.append(_convert(path, header, columns, block, lines[-len(block):]))
    values = np.concatenate(blocks) if blocks else np.empty((0, len(columns)), dtype=np.float64)
    return CsvColumns(header, values, np.asarray(lines, dtype=np.int64))


def _convert(path: Path, header: list[str], columns: Sequence[Column], block: list[Sequence[str]], lines: list[int]) -> np.ndarray:
    """One block of rows as float64, (rows, columns); an error names the first bad cell."""
    numbers = [j for j, c in enumerate(columns) if c.parse is None]
    out = np.empty((len(block), len(columns)), dtype=np.float64)
    try:
        cells = block if len(numbers) == len(columns) else [[row[j] for j in numbers] for row in block]
        out[:, numbers] = np.array(cells, dtype=np.float64).reshape(len(block), len(numbers))
        slow = [j for j, c in enumerate(columns) if c.parse is not None]
    except ValueError:
        slow = list(range(len(columns)))  # NaN spelled otherwise, or a bad cell to find
    for r, (row, line) in enumerate(zip(block, lines)):
        for j in slow:
            column = columns[j]
            try:
                out[r, j] = (column.parse or number)(row[j])
            except ValueError:
                label = column.label or f"{header[column.index]!r} (number {column.index + 1})"
                raise ReferenceDataError(
                    f"{path}: line {line}, column {label}: {row[j].strip()!r} is not {column.expected}; "
                    "fix or remove the row"
                ) from None
    return out
