r"""Beckhoff TwinCAT 3 Scope View CSV export, with every setting of its exporter.

Layout (``;`` shown; the exporter also writes tab, comma, space and colon)::

    Name;YT Scope Project                       <- first line starts with "Name"
    File;C:\TwinCAT\...\Scope.tcscopex
    Starttime of export;132959733843760000;Montag, 2. Mai 2022;15:56:24.376
    Endtime of export;...                       <- FILETIME (100 ns since 1601), local date
    <blank>
    Name;iq_cmd;Name;var_BIT;enc;pos            <- channel header block: one row per key;
    SymbolComment;;SymbolComment;;;                each "Name" cell starts a group whose
    Data-Type;REAL64;Data-Type;BIT;INT64;INT64     first column is the group's time column,
    SampleTime[ms];0,2;SampleTime[ms];1;1;1        its channels follow
    ... (VariableSize, SymbolBased, IndexGroup, IndexOffset, SymbolName, NetID, Port, Offset,
         ScaleFactor, BitMask, Unit, Unit ScaleFactor, Unit Offset)
    <blank>
    0;12,5;0;1;262144;1000                      <- data: time in ms since the export start
    0,2;12,25;;;;                                  (or FILETIME ticks, "Full Timestamp");
    ...                                            a group's rows end where it has no more
    EOF                                            samples (empty cells, or a short row)

Layouts: "sorted" (channels of one sample time share one time column, groups of different
lengths, ragged at the end) and the default (every channel has its own time column). The
decimal mark is ``.`` or ``,`` in the data; ``SampleTime[ms]`` is written with a comma
whatever the setting (and so splits into two cells when the comma is the delimiter, which is
repaired). With the space delimiter, names and units holding spaces cannot be told from the
delimiter in a group of several channels: a ``(...)`` word (a unit's quantity, a duplicate
number) is joined to the word before it; if a group still has more words than channels, its
channels are named ``column N`` (a warning says so) and can be mapped by that name or by
their ``SymbolName``. Values are as exported (``ScaleValues`` applied by the exporter); the
scale factors, offsets and units are kept as metadata.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as dt
import os
import re
from collections import Counter
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from cutforce.io.errors import BadValueError, TraceFormatError, Where, parse_float
from cutforce.io.formats.base import (
    ChannelInfo,
    Piece,
    Source,
    detect_encoding,
    is_number,
    open_text,
    read_head,
    unique_key,
)

__all__ = ["SCOPE_KEYS", "ScopeSource", "looks_like_scope"]

SCOPE_KEYS = (
    "Name", "SymbolComment", "Data-Type", "SampleTime[ms]", "VariableSize", "SymbolBased",
    "IndexGroup", "IndexOffset", "SymbolName", "NetID", "NetId", "Port", "Offset",
    "ScaleFactor", "BitMask", "Unit", "Unit ScaleFactor", "Unit Offset",
)  # fmt: skip
"""First cells of the channel header rows of a Scope export."""
_PROJECT_KEYS = ("Starttime of export", "Endtime of export", "StartTime", "EndTime")
_DETECT_KEYS = frozenset({*SCOPE_KEYS[1:], *_PROJECT_KEYS})
_MULTIWORD = tuple(sorted((k for k in (*SCOPE_KEYS, *_PROJECT_KEYS) if " " in k), key=len))[::-1]
_TEXT_KEYS = frozenset({"Name", "SymbolComment", "Unit", "SymbolName"})
_PAREN = re.compile(r"^\(.*\)$")
_FILETIME_MIN = 10**15  # ticks of 100 ns since 1601: any real date is far above this
_FILETIME_EPOCH = dt.datetime(1601, 1, 1, tzinfo=dt.UTC)
_MAX_HEADER_LINES = 400


def looks_like_scope(text: str) -> bool:
    """Tell whether the start of a text file is a TwinCAT Scope export."""
    lines = text.splitlines()[:80]
    if not lines or not re.match(r'^"?Name"?[;\t, :]', lines[0]):
        return False
    keys = set()
    for line in lines:
        cell = line.lstrip('"')
        keys.update(k for k in _DETECT_KEYS if cell.startswith(k))
    return bool(keys)


class ScopeSource(Source):
    """A TwinCAT 3 Scope CSV export (see the module docstring).

    Parameters
    ----------
    path : str or path-like
        The file.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        super().__init__(path, "twincat-scope-csv")
        self.encoding = detect_encoding(read_head(path))
        lines: list[str] = []
        with open_text(path, self.encoding) as fh:
            for line in fh:
                lines.append(line.rstrip("\r\n").lstrip("\ufeff"))
                if _is_data(lines[-1], self._guess_delimiter(lines[0])) and len(lines) > 2:
                    break
                if len(lines) > _MAX_HEADER_LINES:
                    break
        delimiter = self._guess_delimiter(lines[0])
        self.delimiter = delimiter
        name_row = data_row = -1
        for i, line in enumerate(lines):
            if _key(line, delimiter) == "Name":
                name_row = i
            elif name_row >= 0 and _is_data(line, delimiter):
                data_row = i
                break
        if name_row < 0 or data_row < 0:
            raise TraceFormatError(
                f"{path}: TwinCAT Scope export without a channel header or data"
            )
        self.first_line = data_row + 1  # 1-based line of the first data row
        self._project(lines[:name_row])
        rows = {
            key: _cells(line, delimiter, key)
            for line in lines[name_row:data_row]
            if (key := _key(line, delimiter))
        }
        first = _split_data(lines[data_row], delimiter)
        cell = first[0].strip()
        self.filetime = cell.isdigit() and int(cell) >= _FILETIME_MIN
        self._layout(rows, len(first))

    def time_unit(self, clock: str | None) -> str:
        """Return ``"FILETIME"`` (Full Timestamp exports) or ``"ms"``."""
        return "FILETIME" if self.filetime else "ms"

    @staticmethod
    def _guess_delimiter(first: str) -> str:
        first = first.lstrip('"')
        return first[4] if len(first) > 4 else ";"

    def _project(self, lines: list[str]) -> None:
        """File-level facts: scope name, file, start and end of the export."""
        meta: dict[str, Any] = {"delimiter": _DELIMITER_NAMES.get(self.delimiter, self.delimiter)}
        for line in lines:
            key = _key(line, self.delimiter)
            cells = _meta_cells(line, self.delimiter, key)
            if not key or len(cells) < 2:
                continue
            if key == "Name":
                meta["scope"] = cells[1]
            elif key == "File":
                meta["file"] = cells[1]
            elif key in _PROJECT_KEYS:
                which = "start" if key.lower().startswith("start") else "end"
                with contextlib.suppress(ValueError, OverflowError):
                    ticks = int(cells[1])
                    meta[f"{which}_filetime"] = ticks
                    meta[f"{which}_time"] = filetime_to_iso(ticks)
                if len(cells) > 2:
                    meta[f"{which}_time_text"] = self.delimiter.join(cells[2:]).strip()
        self.meta = meta

    def _layout(self, rows: dict[str, list[str]], width: int) -> None:
        """Channels, their groups and time columns, and their metadata, from the header."""
        names_row = rows["Name"]
        segments = {key: _segments(cells, key) for key, cells in rows.items()}
        groups = len(segments["Name"])
        counts = []
        for g in range(groups):
            lengths = Counter(
                len(seg[g]) for key, seg in segments.items() if len(seg) == groups
                and key not in _TEXT_KEYS
            )
            counts.append(lengths.most_common(1)[0][0] if lengths else len(segments["Name"][g]))
        if sum(k + 1 for k in counts) != width or not names_row:
            # The data rows say how many columns there are: trust the Name row's groups.
            counts = [len(s) for s in segments["Name"]]
        if sum(k + 1 for k in counts) != width:
            raise TraceFormatError(
                f"{self.path}: the channel header ({sum(k + 1 for k in counts)} columns) does "
                f"not match the data rows ({width} columns): not a Scope export?"
            )
        self._groups: list[tuple[int, list[int]]] = []  # (time column, channel columns)
        self._channel_column: dict[str, int] = {}
        self._channel_group: dict[str, int] = {}
        self._group_names: list[str] = []
        column = 0
        for g, count in enumerate(counts):
            values = {key: _fit(seg[g] if g < len(seg) else [], count, key, self.delimiter)
                      for key, seg in segments.items()}
            names = values["Name"]
            if names is None:
                names = [f"column {column + 2 + j}" for j in range(count)]
                self.warnings.append(
                    f"{self.path}: the names of group {g + 1} hold spaces, which the space "
                    f"delimiter hides: its channels are called {names[0]!r}... (export with "
                    "another delimiter for their names)"
                )
            members = []
            for j in range(count):
                meta = {key: v[j] for key, v in values.items() if v is not None and v[j] != ""}
                name = unique_key(self.channels, names[j].strip() or f"column {column + 2 + j}")
                self.channels[name] = self._info(name, meta, g)
                self._channel_column[name] = column + 1 + j
                self._channel_group[name] = g
                members.append(column + 1 + j)
                for alias in (meta.get("SymbolName", ""), meta.get("SymbolComment", "")):
                    self.add_alias(alias, name)
            self._groups.append((column, members))
            self._group_names.append(next(iter(self._channel_group_names(g)), f"group {g + 1}"))
            column += count + 1

    def _channel_group_names(self, group: int) -> list[str]:
        return [name for name, g in self._channel_group.items() if g == group]

    def _info(self, name: str, meta: dict[str, str], group: int) -> ChannelInfo:
        period = None
        with contextlib.suppress(ValueError):
            period = float(meta.get("SampleTime[ms]", "").replace(",", ".")) * 1e-3
        unit = meta.get("Unit", "")
        unit = "" if unit.startswith("(None)") else unit.split(" (")[0].strip()
        return ChannelInfo(
            name=name,
            description=meta.get("SymbolComment", ""),
            unit=unit,
            data_type=meta.get("Data-Type", ""),
            stated_period=period if period and period > 0 else None,
            clock=f"group {group + 1}",
            time_resolution=1e-7 if self.filetime else 0.0,
            vendor=meta,
        )

    # -----------------------------------------------------------------------------------------

    def pieces(
        self, names: Sequence[str], chunk_size: int | None = None
    ) -> Iterator[dict[str, Piece]]:
        """Yield the channels ``names`` with their time [s] (see :meth:`Source.pieces`)."""
        groups = sorted({self._channel_group[name] for name in names})
        state = _GroupState(self, groups)
        limit = chunk_size or -1
        lines: list[str] = []
        numbers: list[int] = []
        with open_text(self.path, self.encoding) as fh:
            for number, line in enumerate(fh, start=1):
                if number < self.first_line:
                    continue
                text = line.rstrip("\r\n")
                if not text.strip():
                    continue
                if text.strip() == "EOF":
                    break
                lines.append(text)
                numbers.append(number)
                if len(lines) == limit:
                    yield state.parse(lines, numbers, names)
                    lines, numbers = [], []
        if lines or state.empty:
            yield state.parse(lines, numbers, names)


class _GroupState:
    """What is known of each group while the data rows go by: ended, samples so far."""

    def __init__(self, source: ScopeSource, groups: list[int]) -> None:
        self.source = source
        self.groups = groups
        self.ended = dict.fromkeys(groups, 0)  # row where the group ended (0: not yet)
        self.count = dict.fromkeys(groups, 0)
        self.origin: int | None = None  # FILETIME of t = 0
        self.filetime = source.filetime
        self.empty = True

    def parse(self, lines: list[str], numbers: list[int], names: Sequence[str]) -> dict[str, Piece]:
        src = self.source
        width = sum(len(m) + 1 for _, m in src._groups)
        records = [_split_data(line, src.delimiter) for line in lines]
        for k, record in enumerate(records):
            if len(record) > width:
                raise TraceFormatError(
                    f"{src.path}: row {numbers[k]} has {len(record)} cells, the channel header "
                    f"has {width}"
                )
            if len(record) < width:
                record.extend([""] * (width - len(record)))
        rows = np.asarray(numbers, dtype=np.int64)
        times: dict[int, tuple[np.ndarray, Where]] = {}
        for g in self.groups:
            time_column, members = src._groups[g]
            cells = [r[time_column].strip() for r in records]
            stop = 0
            if not self.ended[g]:
                stop = next((i for i, c in enumerate(cells) if not c), len(cells))
                if stop < len(cells):
                    self.ended[g] = numbers[stop]
            for i in range(stop, len(cells)):
                filled = [c for c in (time_column, *members) if records[i][c].strip()]
                if filled:
                    raise BadValueError(
                        f"{src.path}: a value at row {numbers[i]} (column {filled[0] + 1}) "
                        f"after the end of its group at row {self.ended[g]}: a damaged export?"
                    )
            where = Where(src.path, rows[:stop], offset=self.count[g])
            label = f"time of {src._group_names[g]}"
            times[g] = (self._time(cells[:stop], where, label), where)
            self.count[g] += stop
        piece = {}
        for name in names:
            g = src._channel_group[name]
            time, where = times[g]
            column = src._channel_column[name]
            cells = [records[i][column].replace(",", ".") if src.delimiter != "," else
                     records[i][column] for i in range(len(time))]
            piece[name] = Piece(parse_float(where, name, cells), where, time)
        self.empty = False
        return piece

    def _time(self, cells: list[str], where: Where, label: str) -> np.ndarray:
        src = self.source
        if self.filetime:
            try:
                ticks = np.array(cells, dtype=np.int64)
            except (ValueError, OverflowError):
                parse_float(where, label, cells)  # names a cell that is not a number
                raise BadValueError(
                    f"{src.path}: FILETIME ticks that are not integers in {label!r}"
                ) from None
            if self.origin is None and ticks.size:
                self.origin = int(src.meta.get("start_filetime", ticks[0]))
            # int64 ticks differ exactly; only the difference is rounded to float64.
            return (ticks - (self.origin or 0)).astype(np.float64) * 1e-7
        if src.delimiter != ",":
            cells = [c.replace(",", ".") for c in cells]
        return parse_float(where, label, cells) * 1e-3


# ---------------------------------------------------------------------------------------------
# Rows and cells

_DELIMITER_NAMES = {"\t": "tab", " ": "space", ";": ";", ",": ",", ":": ":"}


def filetime_to_iso(ticks: int) -> str:
    """Convert a Windows FILETIME (100 ns ticks since 1601, UTC) to ISO 8601."""
    return (_FILETIME_EPOCH + dt.timedelta(microseconds=ticks // 10)).isoformat()


def _key(line: str, delimiter: str) -> str:
    """Return the key of a header row (its first cell; keys may hold spaces)."""
    text = line.lstrip('"')
    for key in _MULTIWORD:
        if text.startswith(key) and (len(text) == len(key) or text[len(key)] in f'{delimiter}"'):
            return key
    return text.split(delimiter, 1)[0].strip('"').strip()


def _cells(line: str, delimiter: str, key: str) -> list[str]:
    """Split a channel header row; a key holding the delimiter stays one cell."""
    if delimiter == " " and " " in key:
        return [key if c == "\x00" else c for c in line.replace(key, "\x00").split(" ")]
    return line.split(delimiter)


def _meta_cells(line: str, delimiter: str, key: str) -> list[str]:
    if delimiter == " ":
        protected = line.replace(key, "\x00", 1) if " " in key else line
        cells = next(csv.reader([protected], delimiter=" "))
        return [key if c == "\x00" else c for c in cells]
    return [c.strip('"') for c in line.split(delimiter)]


def _segments(cells: list[str], key: str) -> list[list[str]]:
    """Split a header row at each cell equal to its key: one segment per group."""
    out: list[list[str]] = []
    for cell in cells:
        if cell == key:
            out.append([])
        elif out:
            out[-1].append(cell)
    return out


def _fit(segment: list[str], count: int, key: str, delimiter: str) -> list[str] | None:
    """Make a group's cells of one header row ``count`` long (None: cannot be told)."""
    if len(segment) <= count or count == 0:
        return (segment + [""] * count)[:count]
    if key not in _TEXT_KEYS:
        if len(segment) % count == 0:  # "0,2" split by a comma delimiter
            n = len(segment) // count
            return [delimiter.join(segment[i * n : (i + 1) * n]) for i in range(count)]
        return None
    words: list[str] = []
    for word in segment:
        if words and _PAREN.match(word):
            words[-1] = f"{words[-1]} {word}"
        else:
            words.append(word)
    if len(words) == count:
        return words
    if count == 1:
        return [delimiter.join(segment)]
    return None


def _split_data(line: str, delimiter: str) -> list[str]:
    return line.rstrip(delimiter if delimiter != " " else "\x00").split(delimiter)


def _is_data(line: str, delimiter: str) -> bool:
    cells = [c for c in _split_data(line, delimiter) if c.strip()]
    return len(cells) >= 2 and all(is_number(c, decimal_comma=delimiter != ",") for c in cells)
