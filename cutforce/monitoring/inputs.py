"""Monitor input from files: a logged trace (estimated here) or an estimate file.

:func:`read_monitor_input` takes what ``cutforce monitor`` is given for one part:

* a **trace** (a cutforce trace or a CNC export, read with the machine file's ``[signals]``
  mapping): estimated as ``cutforce estimate`` does it
  (:func:`~cutforce.estimation.estimate_file`), the table position moved onto the
  estimate's time stamps (:func:`~cutforce.monitoring.monitor_input`);
* an **estimate file** written by ``cutforce estimate`` (recognised by its columns ``time,
  force[, force_measured], valid[, friction_margin]`` and, in Parquet, its provenance;
  without ``friction_margin`` the overload limit allows for none). An estimate file holds
  no table position, which the monitors need twice: the tooth detectors judge only in
  steady feed, and envelopes, air cut and wear are aligned along the path. It is taken,
  in this order, from

  1. a ``table_position`` [m] column of the file (on the estimate's time stamps), or
  2. the trace the Parquet provenance names as ``source``, if that file is there and has
     as many samples (read with the machine file, moved by the recorded delay);
  3. otherwise the part is monitored without a path (``has_path`` False): the feed is
     taken as steady throughout (a constant-speed stand-in position) and the
     path-aligned monitors are skipped — the caller warns, and does not teach or
     compare such a part.

  The detection times of a CSV estimate (no provenance) lack the estimator's delay.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cutforce.estimation import (
    ESTIMATE_METADATA_KEY,
    EstimatorSettings,
    estimate_file,
    load_estimate,
    read_trace,
)
from cutforce.friction import FrictionMap
from cutforce.machine import Machine
from cutforce.monitoring.stream import MonitorInput, monitor_input
from cutforce.observers import shift_signal
from cutforce.stage import StageParameters

__all__ = ["ESTIMATE_COLUMNS", "MonitorFile", "is_estimate_file", "read_monitor_input"]

ESTIMATE_COLUMNS: frozenset[str] = frozenset({"time", "force", "valid"})
"""Columns every estimate file has (``force_measured``, ``friction_margin`` and
``table_position`` may join)."""
_OPTIONAL = frozenset({"force_measured", "friction_margin", "table_position"})
#: Stand-in feed of a part without a path [m/s] (any constant: only steadiness is judged).
_STAND_IN_FEED = 1e-3


@dataclass(frozen=True)
class MonitorFile:
    """One part read for the monitors.

    Parameters
    ----------
    data : MonitorInput
        Estimate time stamps, force, validity, table position.
    delay : float
        The estimator's delay [s] (0 when unknown: a CSV estimate).
    sample_period : float
        [s].
    kind : {"trace", "estimate"}
        What the file was.
    has_path : bool
        Whether ``data.table_position`` is the logged one (else a stand-in).
    warnings : tuple of str
        For the user.
    """

    data: MonitorInput
    delay: float
    sample_period: float
    kind: str
    has_path: bool
    warnings: tuple[str, ...] = ()


def _columns(path: Path) -> tuple[set[str], bool]:
    """Column names of a file and whether it carries the estimate provenance."""
    if path.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq

        schema = pq.read_schema(path)
        return set(schema.names), ESTIMATE_METADATA_KEY in (schema.metadata or {})
    with open(path, encoding="utf-8", errors="replace") as fh:
        header = fh.readline()
    return {c.strip() for c in header.strip().split(",")}, False


def is_estimate_file(path: str | os.PathLike[str]) -> bool:
    """Whether a file is an estimate written by ``cutforce estimate`` (its columns).

    Parquet with the estimate provenance, or a ``.csv``/``.parquet`` whose columns are
    :data:`ESTIMATE_COLUMNS` plus optionally ``force_measured``, ``friction_margin`` and
    ``table_position``.
    A file that cannot be read is not one (the trace reader then names the problem).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    bool
    """
    path = Path(path)
    if path.suffix.lower() not in (".csv", ".parquet") or not path.is_file():
        return False
    try:
        names, provenance = _columns(path)
    except (OSError, ValueError):
        return False
    return provenance or (names >= ESTIMATE_COLUMNS and names <= ESTIMATE_COLUMNS | _OPTIONAL)


def read_monitor_input(
    path: str | os.PathLike[str],
    machine: Machine,
    stage: StageParameters | None,
    settings: EstimatorSettings | None,
    friction: FrictionMap | None = None,
    resample: str | None = None,
) -> MonitorFile:
    """Read one part for the monitors: a trace (estimated here) or an estimate file.

    See the module docstring for how an estimate file's table position is found.

    Parameters
    ----------
    path : path-like
    machine, stage, settings, friction, resample
        The estimate's files and settings (as ``cutforce estimate`` takes them); for an
        estimate file only ``machine`` is used (to read its source trace), and ``stage`` and
        ``settings`` may be None.

    Returns
    -------
    MonitorFile

    Raises
    ------
    ValueError, OSError
        One line naming the file (and the column or row).
    """
    path = Path(path)
    if is_estimate_file(path):
        return _from_estimate(path, machine)
    if stage is None or settings is None:
        raise ValueError(f"{path}: a trace needs the stage and the estimator settings")
    done = estimate_file(path, machine, stage, settings, friction, resample)
    data = monitor_input(done.trace, done.estimate)
    return MonitorFile(data, done.estimate.delay, done.estimate.sample_period, "trace", True,
                       done.warnings)  # fmt: skip


def _from_estimate(path: Path, machine: Machine) -> MonitorFile:
    est = load_estimate(path)
    cols = est.columns
    for name in ("time", "force", "valid"):
        if name not in cols:
            raise ValueError(f"{path}: estimate file has no column {name!r}")
    time = np.asarray(cols["time"], dtype=np.float64)
    if time.size < 2:
        raise ValueError(f"{path}: {time.size} rows, too few to monitor")
    steps = np.diff(time)
    if not np.all(np.isfinite(time)) or not np.all(steps > 0):
        row = int(np.argmax(~(steps > 0))) + 2 if steps.size else 1
        raise ValueError(f"{path}: column 'time' must increase, at row {row}")
    period = float(est.meta.get("sample_period") or np.median(steps))
    delay = float(est.meta.get("delay", 0.0))
    force, valid = np.asarray(cols["force"], dtype=np.float64), np.asarray(cols["valid"], bool)
    warnings: list[str] = []
    position = None
    if "table_position" in cols:
        position = np.asarray(cols["table_position"], dtype=np.float64)
    else:
        position = _source_position(path, est.meta, machine, time.size, delay, period, warnings)
    has_path = position is not None
    if position is None:
        position = _STAND_IN_FEED * (time - time[0])
        warnings.append(
            f"{path}: an estimate file without table position (no table_position column,"
            " and its source trace is not there): the feed is taken as steady throughout,"
            " and envelopes, air cut and wear (aligned along the path) are skipped"
        )
    if not est.meta:
        warnings.append(f"{path}: a CSV estimate has no recorded delay: detection times"
                        " lack the estimator's delay")  # fmt: skip
    margin = None
    if "friction_margin" in cols:
        margin = np.asarray(cols["friction_margin"], dtype=np.float64)
        if not np.all(margin >= 0.0):
            row = int(np.argmax(~(margin >= 0.0))) + 2
            raise ValueError(f"{path}: column 'friction_margin', row {row}: {margin[row - 2]!r}"
                             " is not a margin >= 0 [N]")  # fmt: skip
    data = MonitorInput(time, force, valid, position, margin)
    return MonitorFile(data, delay, period, "estimate", has_path, tuple(warnings))


def _source_position(path: Path, meta: dict, machine: Machine, n: int, delay: float,
                     period: float, warnings: list[str]) -> np.ndarray | None:  # fmt: skip
    """Return the table position of the trace an estimate was made from, on its time stamps.

    The recorded ``source`` is the path the estimate was made with, relative to wherever
    ``cutforce estimate`` ran: it is looked for where it was then (``source_absolute``),
    as given, then beside the estimate file (a results folder moved with its traces); where
    none holds it, None.
    """
    source = meta.get("source")
    if not source:
        return None
    candidates = [Path(source), path.parent / source]
    if meta.get("source_absolute"):
        candidates.insert(0, Path(meta["source_absolute"]))
    found = [c for c in candidates if c.is_file()]
    if not found:
        return None
    source = str(found[0])
    trace = read_trace(source, machine, reference=False, resample=meta.get("resample"))
    if len(trace) != n:
        warnings.append(f"{path}: its source {source} has {len(trace)} samples, the estimate"
                        f" {n}: not used for the table position")  # fmt: skip
        return None
    samples = round(delay / period) if period > 0 and math.isfinite(delay) else 0
    return shift_signal(trace.table_position, samples)
