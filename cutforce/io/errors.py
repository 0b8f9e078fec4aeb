"""Errors of the trace readers and how they name a file's rows: one line, file first.

A failed check raises a :class:`TraceFormatError` (a ``ValueError``, so the command line turns
it into ``error: ...`` and exit code 1) whose message is one line: the file, then what is
wrong, the column and the row. Rows are counted as an editor counts lines: 1-based, header and
comment lines included. Formats without text rows (TDMS, Parquet, an in-memory trace) name the
sample instead (1-based).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

__all__ = [
    "BadValueError",
    "ImplausibleSignalError",
    "MissingColumnError",
    "TimeBaseError",
    "TraceFormatError",
    "Where",
    "check_finite",
    "format_duration",
    "parse_column",
    "parse_float",
]


class TraceFormatError(ValueError):
    """A trace file cannot be read: unreadable, of the wrong type, or of an unknown layout."""


class MissingColumnError(TraceFormatError):
    """A channel's column is missing from the file, or misnamed in the mapping."""


class BadValueError(TraceFormatError):
    """An empty, non-numeric or NaN cell in a column that is used."""


class TimeBaseError(TraceFormatError):
    """Time that does not increase, steps irregularly, has gaps or the wrong sample period."""


class ImplausibleSignalError(TraceFormatError):
    """A signal outside physical limits: most likely a wrong ``scale`` in ``[signals]``."""


@dataclass(frozen=True)
class Where:
    """How errors name a file and a sample's row.

    Parameters
    ----------
    path : str
        The file, as the user named it.
    rows : ndarray of int, shape (n,), optional
        Row (1-based line number in the file) of each sample; None: name samples instead.
    word : str
        What a row is called: ``"row"`` (tables), ``"line"`` (XML).
    offset : int
        Index of this chunk's first sample in the whole channel (streaming reads).
    index : ndarray of int, optional
        Index in the whole channel of each sample (resampled or trimmed chunks); overrides
        ``offset``.
    locate : callable, optional
        ``locate(sample_index) -> line or None``: finds the line of a sample on demand, for
        readers that do not keep line numbers (it may read the file again; errors only).
    """

    path: str
    rows: np.ndarray | None = None
    word: str = "row"
    offset: int = 0
    index: np.ndarray | None = None
    locate: Callable[[int], int | None] | None = None

    def row(self, index: int) -> str:
        """Name the row of sample ``index`` (0-based), e.g. ``"row 57"`` or ``"sample 3"``."""
        if self.rows is not None:
            if 0 <= index < len(self.rows):
                return f"{self.word} {int(self.rows[index])}"
            return f"sample {self.offset + index + 1}"
        sample = self.sample(index)
        line = self.locate(sample) if self.locate is not None else None
        return f"{self.word} {line}" if line is not None else f"sample {sample + 1}"

    def sample(self, index: int) -> int:
        """Index in the whole channel of this chunk's sample ``index``."""
        if self.index is not None and 0 <= index < len(self.index):
            return int(self.index[index])
        return self.offset + index

    def take(self, indices: np.ndarray) -> Where:
        """Return the rows of the samples ``indices`` of this chunk (in that order)."""
        indices = np.asarray(indices, dtype=np.int64)
        if self.rows is not None:
            return replace(self, rows=self.rows[indices], index=None)
        base = self.index[indices] if self.index is not None else self.offset + indices
        return replace(self, index=base)


# ---------------------------------------------------------------------------------------------
# Cells and values


def parse_column(where: Where, column: str, cells: Sequence[str]) -> np.ndarray:
    """Convert a column of text cells to numbers without losing integer resolution.

    Parameters
    ----------
    where : Where
        File and rows, for error messages.
    column : str
        Column name, for error messages.
    cells : sequence of str
        One cell per sample (already with ``.`` as the decimal separator).

    Returns
    -------
    ndarray, shape (n,)
        int64 if every cell is an integer that fits (encoder counts stay exact), else float64.

    Raises
    ------
    BadValueError
        For the first empty or non-numeric cell, naming column and row.
    """
    try:
        return np.array(cells, dtype=np.int64)
    except (ValueError, OverflowError):
        pass
    return parse_float(where, column, cells)


def parse_float(where: Where, column: str, cells: Sequence[str]) -> np.ndarray:
    """Convert a column of text cells to float64, naming the first bad cell.

    Integers convert exactly up to 2^53 (beyond, to the nearest float64, as an int64 would).

    Raises
    ------
    BadValueError
        For the first empty or non-numeric cell, naming column and row.
    """
    try:
        return np.array(cells, dtype=np.float64)
    except ValueError:
        pass
    _raise_bad_cell(where, column, cells)
    raise AssertionError("unreachable")  # pragma: no cover


def _raise_bad_cell(where: Where, column: str, cells: Sequence[str]) -> None:
    for index, cell in enumerate(cells):
        text = cell.strip()
        if not text:
            raise BadValueError(
                f"{where.path}: empty cell in column {column!r} at {where.row(index)}"
            )
        try:
            float(text)
        except ValueError:
            raise BadValueError(
                f"{where.path}: {text[:40]!r} is not a number (column {column!r}, "
                f"{where.row(index)})"
            ) from None
    raise BadValueError(f"{where.path}: column {column!r} is not numeric")  # pragma: no cover


def check_finite(where: Where, column: str, values: np.ndarray) -> None:
    """Refuse NaN or infinite values.

    Raises
    ------
    BadValueError
        Naming the column and the row of the first NaN or infinite value.
    """
    if values.dtype.kind in "iu":
        return
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        i = int(bad[0])
        word = "NaN" if math.isnan(values[i]) else f"{values[i]}"
        more = f" ({bad.size} such cells)" if bad.size > 1 else ""
        raise BadValueError(f"{where.path}: {word} in column {column!r} at {where.row(i)}{more}")


def format_duration(value: float) -> str:
    """Format a duration [s] with a readable unit (``50 µs``, ``1.5 ms``, ``2 s``)."""
    magnitude = abs(value)
    if magnitude < 1e-3:
        return f"{value * 1e6:.6g} µs"
    if magnitude < 1.0:
        return f"{value * 1e3:.6g} ms"
    return f"{value:.6g} s"
