"""The live archive: estimate, events and stream breaks as Parquet segments, crash-safe.

A run writes into its own folder (``DIR/<start time>/``)::

    run.json                  what ran: command, machine, stage, friction, source, process
    estimate/                 time [s], force [N], valid, friction_margin [N],
                              table_position [m], stream
    events/                   time, kind, severity, value, threshold, detail, detected_at,
                              data (JSON), stream
    breaks/                   time [s], reason, stream   (where continuity broke)

Each table is a folder of Parquet files named by the rows they hold,
``rows-<first>-<end>.parquet`` (row numbers of the run, zero-padded). Rows are written at
least every :data:`FLUSH_INTERVAL` seconds as a new file, each through a temporary file and
a rename (:func:`~cutforce.io.atomic.atomic_write`), so a crash loses at most the rows of
the last interval and never damages what is written. Once a minute's files are written they
are merged into one (written and renamed the same way, then the small ones removed); a crash
in between leaves both, and :func:`read_table` reads each row once, preferring the file that
covers more rows. ``stream`` numbers the continuous stretches of the stream (0 from the
start, +1 at each break).
"""

from __future__ import annotations

import json
import math
import re
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from cutforce.io.atomic import atomic_write, atomic_write_text

__all__ = [
    "BREAK_SCHEMA",
    "ESTIMATE_SCHEMA",
    "EVENT_SCHEMA",
    "FLUSH_INTERVAL",
    "MERGE_FILES",
    "Archive",
    "ArchiveContents",
    "SegmentedTable",
    "latest_run",
    "read_archive",
    "read_table",
    "run_folder_name",
]

FLUSH_INTERVAL = 0.5
"""Longest time [s, wall clock] rows wait in memory before they are written."""
MERGE_FILES = 120
"""Files of one table merged into one (a minute at :data:`FLUSH_INTERVAL`)."""

ESTIMATE_SCHEMA = pa.schema([
    ("time", pa.float64()), ("force", pa.float32()), ("valid", pa.bool_()),
    ("friction_margin", pa.float32()), ("table_position", pa.float64()), ("stream", pa.int32()),
])  # fmt: skip
EVENT_SCHEMA = pa.schema([
    ("time", pa.float64()), ("kind", pa.string()), ("severity", pa.string()),
    ("value", pa.float64()), ("threshold", pa.float64()), ("detail", pa.string()),
    ("detected_at", pa.float64()), ("data", pa.string()), ("stream", pa.int32()),
])  # fmt: skip
BREAK_SCHEMA = pa.schema([("time", pa.float64()), ("reason", pa.string()),
                          ("stream", pa.int32())])  # fmt: skip

_NAME = re.compile(r"^rows-(\d{12})-(\d{12})\.parquet$")


def _name(first: int, end: int) -> str:
    return f"rows-{first:012d}-{end:012d}.parquet"


def _write_parquet(path: Path, table: pa.Table) -> None:
    atomic_write(path, lambda fh: pq.write_table(table, fh, compression="zstd"))


class SegmentedTable:
    """One table of the archive: rows appended, written as segments (module docstring).

    Parameters
    ----------
    folder : Path
        The table's folder (created).
    schema : pyarrow.Schema
        Its columns.
    executor : ThreadPoolExecutor
        One worker thread: files are written in order, off the caller's thread.
    """

    def __init__(self, folder: Path, schema: pa.Schema, executor: ThreadPoolExecutor) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.schema = schema
        self._executor = executor
        self._pending: list[dict[str, np.ndarray]] = []
        self._rows = 0  # rows appended
        self._written = 0  # rows handed to the writer
        self._files: list[tuple[int, int]] = []  # small files not merged yet (writer thread)

    @property
    def rows(self) -> int:
        """Rows appended so far."""
        return self._rows

    def append(self, columns: dict[str, Any]) -> None:
        """Append rows (a column name → values mapping of the schema's columns)."""
        arrays = {f.name: np.asarray(columns[f.name]) for f in self.schema}
        n = len(arrays[self.schema[0].name])
        if n:
            self._pending.append(arrays)
            self._rows += n

    def flush(self) -> Future[None] | None:
        """Hand the pending rows to the writer thread as one file; return its future."""
        if not self._pending:
            return None
        pending, self._pending = self._pending, []
        table = pa.table({f.name: pa.array(np.concatenate([p[f.name] for p in pending]),
                                           type=f.type) for f in self.schema},
                         schema=self.schema)  # fmt: skip
        first, end = self._written, self._written + table.num_rows
        self._written = end
        return self._executor.submit(self._write, first, end, table)

    def _write(self, first: int, end: int, table: pa.Table) -> None:
        _write_parquet(self.folder / _name(first, end), table)
        self._files.append((first, end))
        if len(self._files) >= MERGE_FILES:
            self._merge()

    def _merge(self) -> None:
        files, self._files = self._files, []
        paths = [self.folder / _name(a, b) for a, b in files]
        merged = pa.concat_tables([pq.read_table(p, schema=self.schema) for p in paths])
        _write_parquet(self.folder / _name(files[0][0], files[-1][1]), merged)
        for p in paths:
            p.unlink()


@dataclass(frozen=True)
class ArchiveContents:
    """A run folder read back (:func:`read_archive`).

    Parameters
    ----------
    estimate, events, breaks : pyarrow.Table
        The three tables, rows in order.
    run : dict
        ``run.json``.
    """

    estimate: pa.Table
    events: pa.Table
    breaks: pa.Table
    run: dict[str, Any]


def read_table(folder: str | Path, schema: pa.Schema) -> pa.Table:
    """Read one table folder: every row once, in order, whatever a crash left.

    Parameters
    ----------
    folder : path-like
    schema : pyarrow.Schema

    Returns
    -------
    pyarrow.Table
    """
    ranges = []
    for path in Path(folder).glob("rows-*.parquet"):
        m = _NAME.match(path.name)
        if m:
            ranges.append((int(m[1]), int(m[2]), path))
    # a merged file and the small ones it covers may both exist: the widest wins
    ranges.sort(key=lambda r: (r[0], -r[1]))
    tables, done = [], 0
    for first, end, path in ranges:
        if end <= done:
            continue
        table = pq.read_table(path, schema=schema)
        tables.append(table.slice(done - first) if first < done else table)
        done = end
    return pa.concat_tables(tables) if tables else schema.empty_table()


def read_archive(run_folder: str | Path) -> ArchiveContents:
    """Read a run folder of the live archive.

    Parameters
    ----------
    run_folder : path-like
        ``DIR/<start time>`` as :class:`Archive` made it.

    Returns
    -------
    ArchiveContents
    """
    folder = Path(run_folder)
    run_file = folder / "run.json"
    run = json.loads(run_file.read_text(encoding="utf-8")) if run_file.is_file() else {}
    return ArchiveContents(read_table(folder / "estimate", ESTIMATE_SCHEMA),
                           read_table(folder / "events", EVENT_SCHEMA),
                           read_table(folder / "breaks", BREAK_SCHEMA), run)  # fmt: skip


class Archive:
    """Writes one run of the live view (see the module docstring).

    Parameters
    ----------
    folder : Path
        The run folder (created; must not hold a run already).
    run : dict
        What ran, written to ``run.json`` (JSON values).
    clock : callable
        Wall clock [s] (monotonic), for the flush interval.
    """

    def __init__(self, folder: Path, run: dict[str, Any], clock: Any) -> None:
        self.folder = Path(folder)
        if (self.folder / "run.json").exists():
            raise FileExistsError(f"{self.folder}: holds a run already")
        self.folder.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.folder / "run.json", json.dumps(run, indent=1) + "\n")
        self._clock = clock
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="archive")
        self.estimate = SegmentedTable(self.folder / "estimate", ESTIMATE_SCHEMA, self._executor)
        self.events = SegmentedTable(self.folder / "events", EVENT_SCHEMA, self._executor)
        self.breaks = SegmentedTable(self.folder / "breaks", BREAK_SCHEMA, self._executor)
        self._last_flush = clock()
        self._futures: list[Future[None]] = []
        self._lock = threading.Lock()
        self.closed = False

    def add_estimate(self, time: np.ndarray, force: np.ndarray, valid: np.ndarray,
                     table_position: np.ndarray, stream: int,
                     friction_margin: np.ndarray | None = None) -> None:  # fmt: skip
        """Append estimate rows (one stream number for all; the margin 0 if not given)."""
        n = time.shape[0]
        margin = np.zeros(n) if friction_margin is None else friction_margin
        self.estimate.append({"time": time, "force": force, "valid": valid,
                              "friction_margin": margin, "table_position": table_position,
                              "stream": np.full(n, stream, dtype=np.int32)})  # fmt: skip
        self.maybe_flush()

    def add_event(self, event: dict[str, Any], stream: int) -> None:
        """Append one event (as ``to_dict`` gives it); written with the next flush."""
        def num(key: str) -> float:
            v = event.get(key)
            return math.nan if v is None else float(v)

        self.events.append({
            "time": [num("time")], "kind": [str(event.get("kind", ""))],
            "severity": [str(event.get("severity", ""))], "value": [num("value")],
            "threshold": [num("threshold")], "detail": [str(event.get("detail", ""))],
            "detected_at": [num("detected_at")],
            "data": [json.dumps(event.get("data", {}), allow_nan=False)], "stream": [stream],
        })  # fmt: skip

    def add_break(self, time: float, reason: str, stream: int) -> None:
        """Record a continuity break before ``time`` (the first estimate time after it)."""
        self.breaks.append({"time": [time], "reason": [reason], "stream": [stream]})

    def maybe_flush(self) -> None:
        """Flush if the oldest pending rows have waited :data:`FLUSH_INTERVAL`."""
        if self._clock() - self._last_flush >= FLUSH_INTERVAL:
            self.flush()

    def flush(self) -> None:
        """Hand every pending row to the writer (it writes them in order)."""
        self._last_flush = self._clock()
        with self._lock:
            for table in (self.estimate, self.events, self.breaks):
                future = table.flush()
                if future is not None:
                    self._futures.append(future)
            done = [f for f in self._futures if f.done()]
            self._futures = [f for f in self._futures if not f.done()]
        for f in done:
            f.result()  # a failed write surfaces here

    def close(self) -> None:
        """Write what is pending and wait for the writer."""
        if self.closed:
            return
        self.flush()
        self._executor.shutdown(wait=True)
        for f in self._futures:
            f.result()
        self._futures = []
        self.closed = True


def latest_run(folder: str | Path) -> Path:
    """Return the newest run folder in an archive folder ``DIR`` (by name: start time)."""
    runs = sorted(p for p in Path(folder).iterdir() if (p / "run.json").is_file())
    if not runs:
        raise FileNotFoundError(f"{folder}: no run of the live archive in it")
    return runs[-1]


def run_folder_name(started: float) -> str:
    """Folder name of a run started at ``started`` [s since the epoch], in local time."""
    stamp = time.strftime("%Y%m%dT%H%M%S", time.localtime(started))
    return f"{stamp}-{int(started * 1e3) % 1000:03d}"

