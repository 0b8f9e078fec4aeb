r"""Read servo traces from CNC exports: one entry point for every format, batch or streamed.

:func:`read_any` / :func:`read_file` read a whole file; :func:`open_trace` reads it as
validated chunks in memory that does not grow with the file (a batch read is the streamed
read in one chunk, so the two agree bit for bit). The format is told from the file's content
(magic bytes, first lines), the suffix only saying what a binary file should be. Each format
reader (:mod:`cutforce.io.formats`) tells the file's channels with their metadata and yields
their samples in the file's names and units; the machine file's ``[signals]`` mapping
(:mod:`cutforce.io.mapping`) then makes a :class:`~cutforce.trace.Trace` in SI units
(:mod:`cutforce.io.assemble`), checked by :mod:`cutforce.io.validate`. Errors are one line
naming the file, the column and the row.

Formats
-------
``cutforce-parquet``, ``cutforce-csv``
    Our own trace files (:mod:`cutforce.io.traces`), read with their metadata when the mapping
    maps no columns. A mapping's ``sample_period`` is still checked.
``csv``
    Generic delimited text (:mod:`cutforce.io.formats.delimited`): delimiter, header,
    decimal comma and encoding told from the file; read by pyarrow where it can.
``twincat-scope-csv``
    Beckhoff TwinCAT 3 Scope View export (:mod:`cutforce.io.formats.twincat`): every
    exporter setting (tab, semicolon, comma, space, colon; decimal point or comma; sorted or
    one time column per channel; EOF marker; "Full Timestamp"). Each channel keeps the time
    of its group.
``sinumerik-xml``
    Siemens SINUMERIK trace XML (:mod:`cutforce.io.formats.sinumerik`): sparse
    sample-and-hold records, each signal on its own interval.
``tdms``
    National Instruments TDMS via npTDMS (:mod:`cutforce.io.formats.tdms`).
``parquet``
    Any other Parquet file: columns by name.
"""

from __future__ import annotations

import os

from cutforce.io.assemble import DEFAULT_CHUNK_SIZE, RESAMPLE_METHODS, TraceStream
from cutforce.io.formats import FORMATS, detect_format, open_source
from cutforce.io.mapping import ReadResult, SignalMapping
from cutforce.trace import Trace

BATCH_CHUNK_SIZE = 1 << 20
"""Samples per chunk of a batch read (:func:`read_file`)."""

__all__ = [
    "BATCH_CHUNK_SIZE",
    "DEFAULT_CHUNK_SIZE",
    "FORMATS",
    "RESAMPLE_METHODS",
    "detect_format",
    "open_trace",
    "read_any",
    "read_file",
]


def read_any(
    path: str | os.PathLike[str],
    mapping: SignalMapping | None = None,
    *,
    allow_gaps: bool = False,
    resample: str | None = None,
    screw_lead: float | None = None,
) -> Trace:
    """Read a trace from any supported file (see the module docstring for the formats).

    Parameters
    ----------
    path : str or path-like
        The file.
    mapping : SignalMapping, optional
        The machine file's ``[signals]`` table; None: columns named canonically, in SI.
    allow_gaps : bool
        Accept missing samples (time then jumps at the gaps).
    resample : {"hold", "linear"}, optional
        Bring mapped channels of different sample periods onto the finest one
        (:mod:`cutforce.io.assemble`); None refuses them.
    screw_lead : float, optional
        The machine's lead [m/rev]: the motor angle and the table position must agree
        (:class:`~cutforce.io.validate.PlausibilityChecker`).

    Returns
    -------
    Trace
        In SI units, ``meta.source`` set to ``str(path)``.

    Raises
    ------
    TraceFormatError
        A ``ValueError``: unreadable or wrong-type file, missing column, bad cell, bad time
        base, channels of different rates (without ``resample``) or implausible signal; the
        one-line message names file, column and row.
    """
    return read_file(path, mapping, allow_gaps=allow_gaps, resample=resample,
                     screw_lead=screw_lead).trace


def read_file(
    path: str | os.PathLike[str],
    mapping: SignalMapping | None = None,
    *,
    allow_gaps: bool = False,
    resample: str | None = None,
    screw_lead: float | None = None,
) -> ReadResult:
    """Like :func:`read_any`, but also return the format, time base and source columns.

    Returns
    -------
    ReadResult
        Trace, detected format, sample period and gaps, channel -> column, units in the
        file, the columns' metadata and how the trace was made (resampling).
    """
    # Read in large chunks and joined: the checks' temporaries stay one chunk big.
    return open_trace(
        path, mapping, allow_gaps=allow_gaps, resample=resample, chunk_size=BATCH_CHUNK_SIZE,
        screw_lead=screw_lead,
    ).read()  # fmt: skip


def open_trace(
    path: str | os.PathLike[str],
    mapping: SignalMapping | None = None,
    *,
    chunk_size: int | None = DEFAULT_CHUNK_SIZE,
    allow_gaps: bool = False,
    resample: str | None = None,
    screw_lead: float | None = None,
) -> TraceStream:
    """Open a trace file for reading in validated chunks (constant memory).

    Iterating the result yields :class:`~cutforce.trace.Trace` chunks, mapped, in SI units and
    checked with the state of the previous chunks carried over; joined, they equal
    :func:`read_any` bit for bit. After the last chunk, ``time_base`` holds the sample period
    and the gaps, ``provenance`` how the trace was made.

    Parameters
    ----------
    path : str or path-like
        The file.
    mapping : SignalMapping, optional
        The machine file's ``[signals]`` table.
    chunk_size : int, optional
        About how many samples (rows, records) are read at a time; None: all at once.
    allow_gaps : bool
        Accept missing samples.
    resample : {"hold", "linear"}, optional
        See :func:`read_any`.
    screw_lead : float, optional
        See :func:`read_any`.

    Returns
    -------
    TraceStream

    Raises
    ------
    TraceFormatError
        For a file that cannot be opened or a mapping that names a missing column; later
        problems are raised while iterating, when the chunk holding them is read.
    """
    return TraceStream(
        open_source(path), mapping, allow_gaps=allow_gaps, resample=resample,
        chunk_size=chunk_size, screw_lead=screw_lead,
    )  # fmt: skip
