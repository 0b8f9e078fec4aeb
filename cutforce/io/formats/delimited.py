r"""Generic delimited text (CSV): the dialect from the first 64 KiB, the data in pieces.

Dialect
    Delimiter ``,``, ``;``, tab or runs of whitespace (csv.Sniffer, checked for a consistent
    field count, with fallbacks; ``;`` and tab win over ``,``, so a decimal comma is not taken
    for the delimiter). Blank lines and lines starting with ``#`` or ``//`` are skipped. The
    first remaining line is the header unless every cell is a number; without a header,
    columns are named ``"1"``, ``"2"``, ... A decimal comma is accepted when the delimiter is
    not ``,``. Quoted cells follow the CSV rules; a quoted cell may not span lines. Encodings:
    UTF-8 (with or without BOM), UTF-16 (BOM, or told by its zero bytes), else Latin-1.
Speed
    A file with a one-character delimiter is read by pyarrow's CSV reader
    (``pyarrow.csv.open_csv`` block by block; ``read_csv``, multithreaded, when everything is
    asked for at once), only the columns asked for, as float64. Anything it refuses (comment
    lines among the data, a trailing delimiter, a bad cell) is read again, from where it
    stopped, by the line parser, which also names the row of any error. Whitespace-delimited
    files always use the line parser.
"""

from __future__ import annotations

import contextlib
import csv
import os
import re
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from cutforce.io.errors import BadValueError, TraceFormatError, Where, parse_float
from cutforce.io.formats.base import (
    HEAD_BYTES,
    ChannelInfo,
    Piece,
    Source,
    decode_head,
    detect_encoding,
    is_number,
    one_line,
    open_text,
    read_head,
    unique_key,
)

__all__ = ["DelimitedSource"]

_NEWLINE = re.compile(r"(\r\n|\r|\n)")
_DECIMAL_COMMA = re.compile(r"^\s*[+-]?\d*,\d+(?:[eE][+-]?\d+)?\s*$")
_DELIMITER_NAMES = {None: "whitespace", "\t": "tab"}
_COMMENTS = ("#", "//")
_MIN_BLOCK = 1 << 16


class DelimitedSource(Source):
    """A generic CSV file (see the module docstring).

    Parameters
    ----------
    path : str or path-like
        The file.
    fmt : str
        Format name for messages and metadata (``"csv"``, or ``"cutforce-csv"``).
    """

    def __init__(self, path: str | os.PathLike[str], fmt: str = "csv") -> None:
        super().__init__(path, fmt)
        head = read_head(path)
        self.encoding = detect_encoding(head)
        text = decode_head(head, self.encoding)
        parts = _NEWLINE.split(text)  # as the line reader splits: CR LF, CR or LF
        lines, ends = parts[0::2], parts[1::2]
        if len(head) >= HEAD_BYTES and len(lines) > 1:
            lines.pop()  # cut mid-line
        if lines:
            lines[0] = lines[0].lstrip("\ufeff")
        numbered = [
            (number, line.rstrip("\r"))
            for number, line in enumerate(lines, start=1)
            if line.strip() and not line.lstrip().startswith(_COMMENTS)
        ]
        if not numbered:
            raise TraceFormatError(f"{path}: no data (only blank or comment lines)")
        sample = [line for _, line in numbered]
        self.delimiter = _sniff_delimiter(self.path, sample[:64])
        records = _split(sample, self.delimiter, self.path)
        header = records[0]
        if any(cell.strip() and not is_number(cell) for cell in header):
            names: list[str] = []
            for i, cell in enumerate(header):
                names.append(unique_key(names, cell.strip() or f"column {i + 1}"))
            body = records[1:]
            self.first_line = numbered[1][0] if len(numbered) > 1 else numbered[0][0] + 1
        else:
            names = [str(i + 1) for i in range(len(header))]
            body = records
            self.first_line = numbered[0][0]
        if not body:
            raise TraceFormatError(f"{path}: a header but no data rows")
        self.names = names
        self.decimal_comma = self.delimiter != "," and _decimal_comma(body, len(names))
        # pyarrow reads the file unless the head shows what it cannot read.
        first_body = self.first_line - 1
        after_header = lines[first_body:]
        self._arrow = (
            self.delimiter is not None
            and not any(line.lstrip().startswith(_COMMENTS) for line in after_header)
            and not any(line.strip() == "" and line != "" for line in after_header)
            and all(len(record) == len(names) for record in body)
        )
        base, bom = _base_encoding(self.encoding, head)
        self._arrow_encoding = base
        prefix = "".join(line + end for line, end in zip(lines[:first_body], ends, strict=False))
        self._data_offset = len(bom) + len(prefix.encode(base, errors="replace"))
        self._row_bytes = max(1.0, (len(head) - self._data_offset) / max(1, len(body)))
        numeric = [
            all(not c.strip() or is_number(c, self.decimal_comma) for c in column)
            for column in zip(*(r for r in body if len(r) == len(names)), strict=True)
        ] or [True] * len(names)
        self.channels = {n: ChannelInfo(n, numeric=k) for n, k in zip(names, numeric, strict=True)}
        self.meta = {"delimiter": self.delimiter or "whitespace"}
        if self.decimal_comma:
            self.meta["decimal"] = ","

    # -----------------------------------------------------------------------------------------

    def pieces(
        self, names: Sequence[str], chunk_size: int | None = None
    ) -> Iterator[dict[str, Piece]]:
        """Yield the columns ``names`` as float64 pieces (see :meth:`Source.pieces`)."""
        emitted = 0
        if self._arrow:
            try:
                for piece in self._arrow_pieces(names, chunk_size, emitted):
                    emitted += len(next(iter(piece.values())).values) if piece else 0
                    yield piece
                return
            except (pa.ArrowException, UnicodeDecodeError):
                pass  # the line parser reads on from here and names the row
        yield from self._line_pieces(names, chunk_size, emitted)

    def _arrow_pieces(
        self, names: Sequence[str], chunk_size: int | None, offset: int
    ) -> Iterator[dict[str, Piece]]:
        block = _MIN_BLOCK if chunk_size is None else int(chunk_size * self._row_bytes)
        read = pacsv.ReadOptions(
            column_names=self.names,
            encoding=self._arrow_encoding,
            block_size=max(_MIN_BLOCK, block),
            use_threads=chunk_size is None,
        )
        parse = pacsv.ParseOptions(delimiter=self.delimiter, ignore_empty_lines=True)
        convert = pacsv.ConvertOptions(
            include_columns=list(names),
            column_types=dict.fromkeys(names, pa.float64()),
            null_values=[""],
            strings_can_be_null=False,
            decimal_point="," if self.decimal_comma else ".",
        )
        with pa.OSFile(self.path) as raw:
            raw.seek(self._data_offset)
            if chunk_size is None:
                table = pacsv.read_csv(raw, read, parse, convert)
                batches: Any = [table]
            else:
                batches = pacsv.open_csv(raw, read, parse, convert)
            for batch in batches:
                if batch.num_rows == 0:
                    continue
                where = Where(self.path, offset=offset, locate=self._locate)
                piece = {}
                for name in names:
                    column = batch.column(name)
                    if column.null_count:
                        i = pc.index(column.is_null(), True).as_py()
                        raise BadValueError(
                            f"{self.path}: empty cell in column {name!r} at {where.row(i)}"
                        )
                    piece[name] = Piece(np.asarray(column.to_numpy(), dtype=np.float64), where)
                offset += batch.num_rows
                yield piece

    def _locate(self, sample: int) -> int | None:
        """Line of data row ``sample`` (0-based), by reading the file again (errors only)."""
        count = -1
        with open_text(self.path, self.encoding) as fh:
            for number, line in enumerate(fh, start=1):
                if number < self.first_line or not line.strip("\r\n"):
                    continue
                count += 1
                if count == sample:
                    return number
        return None

    def _line_pieces(
        self, names: Sequence[str], chunk_size: int | None, skip: int
    ) -> Iterator[dict[str, Piece]]:
        columns = [self.names.index(name) for name in names]
        limit = chunk_size or -1
        lines: list[str] = []
        numbers: list[int] = []
        seen = 0
        with open_text(self.path, self.encoding) as fh:
            for number, line in enumerate(fh, start=1):
                if number < self.first_line:
                    continue
                stripped = line.strip()
                if not stripped or stripped.startswith(_COMMENTS):
                    continue
                seen += 1
                if seen <= skip:
                    continue
                lines.append(line.rstrip("\r\n"))
                numbers.append(number)
                if len(lines) == limit:
                    yield self._parse(lines, numbers, names, columns, seen - len(lines))
                    lines, numbers = [], []
        if lines:
            yield self._parse(lines, numbers, names, columns, seen - len(lines))

    def _parse(
        self,
        lines: list[str],
        numbers: list[int],
        names: Sequence[str],
        columns: list[int],
        offset: int,
    ) -> dict[str, Piece]:
        records = _split(lines, self.delimiter, self.path)
        width = len(self.names)
        for k, record in enumerate(records):
            if len(record) != width:
                if len(record) == width + 1 and not record[-1].strip():
                    record.pop()  # a trailing delimiter
                else:
                    name = _DELIMITER_NAMES.get(self.delimiter, repr(self.delimiter))
                    raise TraceFormatError(
                        f"{self.path}: row {numbers[k]} has {len(record)} cells, the header "
                        f"has {width} (delimiter {name})"
                    )
        where = Where(self.path, np.asarray(numbers, dtype=np.int64), offset=offset)
        piece = {}
        for name, index in zip(names, columns, strict=True):
            cells = [record[index] for record in records]
            if self.decimal_comma:
                cells = [cell.replace(",", ".") for cell in cells]
            piece[name] = Piece(parse_float(where, name, cells), where)
        return piece


# ---------------------------------------------------------------------------------------------
# Dialect


def _sniff_delimiter(path: str, sample: list[str]) -> str | None:
    """Return the delimiter of ``sample`` lines; None means runs of whitespace."""
    candidates: list[str] = []
    with contextlib.suppress(csv.Error):
        candidates.append(csv.Sniffer().sniff("\n".join(sample), delimiters=",;\t").delimiter)
    consistent = [d for d in dict.fromkeys([*candidates, ";", "\t", ","]) if _fits(sample, d)]
    if consistent:
        # "1,5;2,5" is consistent for both: a decimal comma must not win over ";" or tab.
        preferred = [d for d in consistent if d != ","]
        return preferred[0] if consistent[0] == "," and preferred else consistent[0]
    if _fits(sample, None):
        return None
    raise TraceFormatError(
        f"{path}: cannot tell the delimiter (tried ',', ';', tab and whitespace): "
        "not a table of samples?"
    )


def _fits(sample: list[str], delimiter: str | None) -> bool:
    """Tell whether most lines split into the same number (>= 2) of fields."""
    try:
        counts = [len(record) for record in _split(sample, delimiter)]
    except TraceFormatError:
        return False
    modal = max(set(counts), key=counts.count)
    return modal >= 2 and counts.count(modal) >= 0.8 * len(counts)


def _split(lines: list[str], delimiter: str | None, path: str = "") -> list[list[str]]:
    if delimiter is None:
        return [line.split() for line in lines]
    try:
        return [list(record) for record in csv.reader(lines, delimiter=delimiter)]
    except csv.Error as exc:
        raise TraceFormatError(f"{path}: not a table of samples ({one_line(exc)})") from None


def _decimal_comma(body: list[list[str]], width: int) -> bool:
    """Tell whether the first cell holding a comma is a number with a decimal comma."""
    for index in range(width):
        cell = next((r[index] for r in body if index < len(r) and "," in r[index]), None)
        if cell is not None:
            return bool(_DECIMAL_COMMA.match(cell))
    return False


def _base_encoding(encoding: str, head: bytes) -> tuple[str, bytes]:
    """Return the encoding of the bytes after the byte-order mark, and the mark."""
    if encoding == "utf-8-sig":
        return "utf-8", b"\xef\xbb\xbf"
    if encoding == "utf-16":
        little = head.startswith(b"\xff\xfe")
        return ("utf-16-le" if little else "utf-16-be"), head[:2]
    return encoding, b""
