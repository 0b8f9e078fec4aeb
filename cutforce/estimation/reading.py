"""Traces in: read with the machine file's ``[signals]`` mapping, validated, without truth.

Every trace is read with :func:`~cutforce.io.read_any` (one-line errors naming file, column
and row) and loses ``force_true``: what reaches an estimator is what a machine logs.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from cutforce.io import read_any
from cutforce.machine import Machine
from cutforce.trace import Trace

__all__ = ["read_trace", "read_traces"]


def read_trace(
    path: str | os.PathLike[str], machine: Machine, *, reference: bool = True
) -> Trace:
    """Read and validate one trace with ``machine.signals``; ``force_true`` is dropped.

    Parameters
    ----------
    path : path-like
        A cutforce trace or a CNC export (:func:`~cutforce.io.read_any`).
    machine : Machine
        The machine file: its ``[signals]`` table maps the file's columns.
    reference : bool
        Read ``[signals] force`` (a dynamometer) as ``force_measured``; False ignores it,
        so that runs logged without a dynamometer read with the same machine file.

    Returns
    -------
    Trace

    Raises
    ------
    ValueError
        One line naming the file, the column and the row.
    """
    mapping = machine.signals if reference else machine.signals.model_copy(update={"force": None})
    return read_any(path, mapping).without_truth()


def read_traces(
    paths: Sequence[str | os.PathLike[str]], machine: Machine, *, reference: bool = True
) -> list[Trace]:
    """Read several traces with :func:`read_trace`; the first bad file raises."""
    return [read_trace(path, machine, reference=reference) for path in paths]
