"""Traces in: read with the machine file's ``[signals]`` mapping, validated, without truth.

:func:`read_trace` reads a whole file; :class:`TraceFile` reads one as a stream of chunks,
anew at each call.

Every trace is read with :func:`~cutforce.io.read_any` (one-line errors naming file, column
and row) and loses ``force_true``: what reaches an estimator is what a machine logs.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from cutforce.io import SignalMapping, open_trace, read_any
from cutforce.io.readers import DEFAULT_CHUNK_SIZE
from cutforce.machine import Machine
from cutforce.trace import Trace

__all__ = ["TraceFile", "read_trace", "read_traces"]


def _mapping(machine: Machine, reference: bool) -> SignalMapping:
    signals = machine.signals
    return signals if reference else signals.model_copy(update={"force": None})


def read_trace(
    path: str | os.PathLike[str],
    machine: Machine,
    *,
    reference: bool = True,
    resample: str | None = None,
) -> Trace:
    """Read and validate one trace with ``machine.signals``; ``force_true`` is dropped.

    Parameters
    ----------
    path : path-like
        A cutforce trace or a CNC export (:func:`~cutforce.io.read_any`).
    machine : Machine
        The machine file: its ``[signals]`` table maps the file's columns; with its screw
        lead the two encoders must agree (:class:`~cutforce.io.validate.PlausibilityChecker`).
    reference : bool
        Read ``[signals] force`` (a dynamometer) as ``force_measured``; False ignores it,
        so that runs logged without a dynamometer read with the same machine file.
    resample : {"hold", "linear"}, optional
        Bring mapped channels of different sample periods onto the finest one (recorded in
        ``meta.extra["resample"]``); None refuses them.

    Returns
    -------
    Trace

    Raises
    ------
    ValueError
        One line naming the file, the column and the row.
    """
    return read_any(path, _mapping(machine, reference), resample=resample,
                    screw_lead=machine.screw_lead).without_truth()


def read_traces(
    paths: Sequence[str | os.PathLike[str]],
    machine: Machine,
    *,
    reference: bool = True,
    resample: str | None = None,
) -> list[Trace]:
    """Read several traces with :func:`read_trace`; the first bad file raises."""
    return [read_trace(path, machine, reference=reference, resample=resample) for path in paths]


@dataclass(frozen=True)
class TraceFile:
    """A trace file read as a stream, anew at each call (a friction map reads a run twice).

    Calling it opens the file (:func:`~cutforce.io.open_trace`) and yields validated
    chunks mapped with ``machine.signals``, ``force_true`` dropped; memory holds about one
    chunk. Errors are one line naming the file, the column and the row, raised when the
    chunk holding them is read.

    Parameters
    ----------
    path : path-like
        A cutforce trace or a CNC export.
    machine : Machine
        The machine file (its ``[signals]`` mapping).
    reference : bool
        Read ``[signals] force`` as ``force_measured`` (see :func:`read_trace`).
    resample : {"hold", "linear"}, optional
        See :func:`read_trace`.
    chunk_size : int
        About how many samples a chunk holds.
    """

    path: str | os.PathLike[str]
    machine: Machine
    reference: bool = True
    resample: str | None = None
    chunk_size: int = DEFAULT_CHUNK_SIZE

    def __call__(self) -> Iterator[Trace]:
        """Open the file and yield its chunks."""
        stream = open_trace(self.path, _mapping(self.machine, self.reference),
                            resample=self.resample, chunk_size=self.chunk_size,
                            screw_lead=self.machine.screw_lead)  # fmt: skip
        for chunk in stream:
            yield chunk.without_truth()
