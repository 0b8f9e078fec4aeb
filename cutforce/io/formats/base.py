"""What every format reader provides: its channels with their metadata, and their samples.

A reader (a :class:`Source`) opens a file and tells, from its header alone, which channels it
holds (:class:`ChannelInfo`: name, description, unit, the sample period the file states, the
vendor's own metadata) and under which other names a mapping may ask for them (a PLC symbol, a
description). :meth:`Source.pieces` then yields the samples of the channels asked for, in
order and in pieces of bounded size, as raw numbers in the file's units, each with its rows in
the file for error messages and, for channels with a time axis of their own, their time [s].
"""

from __future__ import annotations

import codecs
import contextlib
import io
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import IO, Any

import numpy as np

from cutforce.io.errors import MissingColumnError, TraceFormatError, Where

__all__ = [
    "HEAD_BYTES",
    "ChannelInfo",
    "Piece",
    "Source",
    "decode_head",
    "detect_encoding",
    "is_number",
    "one_line",
    "open_text",
    "read_head",
    "unique_key",
]

HEAD_BYTES = 1 << 16
"""Bytes read from the start of a file to tell its format, delimiter and header."""


@dataclass(frozen=True)
class ChannelInfo:
    """One channel of a file as its header describes it.

    Parameters
    ----------
    name : str
        Unique name in the file (duplicates get `` (2)``, `` (3)``, ...).
    description : str
        What the file says the channel is (a SINUMERIK ``description``, a Scope
        ``SymbolComment``, a TDMS ``description``); empty if nothing.
    unit : str
        Unit as the file writes it (``mA``, ``dV``); empty if none.
    data_type : str
        Data type as the file names it (``REAL64``, ``INT32``, ``int64``).
    stated_period : float, optional
        Sample period the file states [s] (Scope ``SampleTime[ms]``, SINUMERIK ``interval``,
        TDMS ``wf_increment``).
    stated_samples : int, optional
        Number of samples the file states (SINUMERIK ``datapointCount``).
    clock : str, optional
        Identifier of the channel's own time axis; channels of one clock share their time
        stamps. None: the file-wide time (a time column or ``signals.sample_period``).
    time_resolution : float
        Quantization of the channel's own time stamps [s] (0 if exact).
    numeric : bool
        False for a column of text (a status word, a date): it cannot be mapped.
    vendor : dict
        Every metadata item of the channel as the file writes it (text).
    """

    name: str
    description: str = ""
    unit: str = ""
    data_type: str = ""
    stated_period: float | None = None
    stated_samples: int | None = None
    clock: str | None = None
    time_resolution: float = 0.0
    numeric: bool = True
    vendor: Mapping[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Return the information as a JSON-serialisable dictionary."""
        data = asdict(self)
        data["vendor"] = dict(self.vendor)
        return data


@dataclass
class Piece:
    """The next samples of one channel.

    Parameters
    ----------
    values : ndarray, shape (n,)
        Raw values in the file's units (float64).
    where : Where
        Rows of these samples in the file (its ``offset`` is the index of the first one).
    time : ndarray, shape (n,), optional
        Time [s] of each sample, for channels with their own time axis.
    """

    values: np.ndarray
    where: Where
    time: np.ndarray | None = None


class Source:
    """An opened trace file: its channels, and an iterator over their samples.

    Subclasses set :attr:`channels` (and :attr:`aliases`, :attr:`meta`) when opened, from the
    header alone, and implement :meth:`pieces`.

    Parameters
    ----------
    path : str or path-like
        The file.
    fmt : str
        Its format, as :func:`cutforce.io.detect_format` names it.
    """

    row_word = "row"

    def __init__(self, path: str | os.PathLike[str], fmt: str) -> None:
        self.path = str(path)
        self.format = fmt
        self.channels: dict[str, ChannelInfo] = {}
        self.aliases: dict[str, tuple[str, ...]] = {}
        self.meta: dict[str, Any] = {}
        self.warnings: list[str] = []
        self.trace_meta: dict[str, Any] | None = None  # our own files: TraceMeta.to_dict()

    def add_alias(self, alias: str, name: str) -> None:
        """Let a mapping name channel ``name`` by ``alias`` too (ambiguous aliases refused)."""
        if not alias or alias == name or alias in self.channels:
            return
        names = self.aliases.get(alias, ())
        if name not in names:
            self.aliases[alias] = (*names, name)

    def find(self, name: str) -> str | None:
        """Return the channel called ``name`` (or aliased so), or None.

        Raises
        ------
        MissingColumnError
            If ``name`` is an alias of several channels.
        """
        if name in self.channels:
            return name
        names = self.aliases.get(name, ())
        if len(names) > 1:
            listed = ", ".join(repr(n) for n in names[:8])
            raise MissingColumnError(
                f"{self.path}: {name!r} names {len(names)} channels ({listed}): map one of "
                "them by its name"
            )
        return names[0] if names else None

    def time_unit(self, clock: str | None) -> str:
        """Return the unit the file writes a clock's time stamps in (for display)."""
        return "s"

    def pieces(
        self, names: Sequence[str], chunk_size: int | None = None
    ) -> Iterator[dict[str, Piece]]:
        """Yield the samples of channels ``names``, in order, in pieces.

        Parameters
        ----------
        names : sequence of str
            Channel names (keys of :attr:`channels`).
        chunk_size : int, optional
            About how many samples (rows, records) a piece holds; None: everything at once.

        Yields
        ------
        dict
            Channel name -> :class:`Piece` (a channel may be missing from a piece, or have
            no samples in it).
        """
        raise NotImplementedError


# ---------------------------------------------------------------------------------------------
# Text files


def read_head(path: str | os.PathLike[str], size: int = HEAD_BYTES) -> bytes:
    """Return the first ``size`` bytes of a file.

    Raises
    ------
    TraceFormatError
        If the file cannot be read.
    """
    try:
        with open(path, "rb") as fh:
            return fh.read(size)
    except OSError as exc:
        raise TraceFormatError(f"{path}: cannot read ({exc.strerror or exc})") from None


def detect_encoding(head: bytes) -> str:
    """Tell a text file's encoding from its first bytes.

    A byte-order mark decides (UTF-8, UTF-16); UTF-16 without one is recognised by its zero
    bytes; else UTF-8 if the bytes decode, else Latin-1 (Windows exports, such as TwinCAT's
    and many CNC front ends', are often in the ANSI code page).
    """
    if head.startswith(codecs.BOM_UTF8):
        return "utf-8-sig"
    if head.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return "utf-16"
    sample = head[:4096]
    if len(sample) >= 4:
        even, odd = sample[0::2], sample[1::2]
        if odd.count(0) > 0.9 * len(odd) and even.count(0) < 0.1 * len(even):
            return "utf-16-le"
        if even.count(0) > 0.9 * len(even) and odd.count(0) < 0.1 * len(odd):
            return "utf-16-be"
    try:
        codecs.getincrementaldecoder("utf-8")().decode(head, final=False)
    except UnicodeDecodeError:
        return "latin-1"
    return "utf-8"


def decode_head(head: bytes, encoding: str) -> str:
    """Decode the first bytes of a text file (a character cut at the end is dropped)."""
    return codecs.getincrementaldecoder(encoding)(errors="replace").decode(head, final=False)


@contextlib.contextmanager
def open_text(path: str | os.PathLike[str], encoding: str) -> Iterator[IO[str]]:
    """Open a text file for reading line by line; decoding errors become located errors.

    Lines keep their ends (CR LF included); a ``UnicodeDecodeError`` while reading
    becomes a :class:`TraceFormatError` naming the file.
    """
    try:
        raw = open(path, "rb")  # noqa: SIM115 (closed below)
    except OSError as exc:
        raise TraceFormatError(f"{path}: cannot read ({exc.strerror or exc})") from None
    text = io.TextIOWrapper(raw, encoding=encoding, errors="replace", newline="")
    try:
        yield text
    finally:
        text.close()


def is_number(cell: str, decimal_comma: bool = False) -> bool:
    """Tell whether a cell holds a number (with a decimal comma if allowed)."""
    text = cell.strip()
    if decimal_comma:
        text = text.replace(",", ".")
    try:
        float(text)
    except ValueError:
        return False
    return True


def unique_key(existing: Any, name: str) -> str:
    """Return ``name``, or ``name (2)``, ``name (3)``, ... if taken in ``existing``."""
    if name not in existing:
        return name
    k = 2
    while f"{name} ({k})" in existing:
        k += 1
    return f"{name} ({k})"


def one_line(exc: BaseException) -> str:
    """Return an exception's message on one line (at most 200 characters)."""
    return " ".join(str(exc).split())[:200]


