"""Estimate files: what ``cutforce estimate`` writes (:func:`write_estimate`) and reads back.

One row per input sample, columns:

``time`` [s]
    when the force acted, on the input's clock: input time minus the estimator's
    ``delay`` (aligned dead time plus difference alignment: 0.75 ms for MEDOB with the
    paper's dead times; the LPF's own lag is not removed, as in the studies).
``force`` [N]
    the estimate, sign of the load force (positive pushes the table towards −x).
``force_measured`` [N]
    only when the input has a reference (``[signals] force``): the reference moved onto
    ``time``, NaN for the first ``delay`` samples.
``valid`` [bool]
    False during the observer's start-up and where friction compensation is undefined
    (slower than the map's speed range, and the LPF settling after it switches). The
    ``force`` value is written there as well; use ``valid`` to select.
``friction_margin`` [N]
    with a friction map: how far the friction compensation may be off because the
    direction of motion is in doubt (into a stop, an overshoot and its return), 0 almost
    everywhere (:attr:`~cutforce.observers.ForceEstimate.friction_margin`); ``cutforce
    monitor`` allows for it in the overload limit.

CSV: a header line and one row per sample, nothing else (floats as the shortest text that
reads back exactly, ``nan``, ``true``/``false``; formatted by pyarrow as its CSV writer
does), so spreadsheets, pandas and numpy read it as is. Parquet: float64 columns and a bool
``valid``, with the provenance (method, delay, LPF sections, input, stage, friction map,
resampling) as JSON in the schema metadata under :data:`ESTIMATE_METADATA_KEY`. Both are
written chunk by chunk (:class:`EstimateWriter`) into a temporary file that is renamed when
complete.
"""

from __future__ import annotations

import contextlib
import json
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from cutforce._version import __version__
from cutforce.io.atomic import AtomicTarget
from cutforce.observers import ForceEstimate

__all__ = [
    "ESTIMATE_METADATA_KEY", "OUTPUT_SUFFIXES", "ROW_GROUP_ROWS", "EstimateFile",
    "EstimateWriter", "load_estimate", "write_estimate",
]  # fmt: skip

ESTIMATE_METADATA_KEY = b"cutforce.estimate"
"""Key of the JSON provenance in the schema metadata of Parquet estimate files."""
OUTPUT_SUFFIXES: tuple[str, ...] = (".csv", ".parquet")
"""Suffixes that make ``-o`` a file (one input); anything else is a folder."""


ROW_GROUP_ROWS = 1 << 20
"""Rows per Parquet row group of a streamed estimate (chunks are gathered up to it)."""
_CSV_BATCH_ROWS = 1 << 18  # rows cast to text at a time (string offsets are 32 bit)


class EstimateWriter:
    """Write an estimate chunk by chunk to ``path`` (``.csv`` or ``.parquet``), atomically.

    The rows go into a temporary file beside ``path`` (CSV: one write per chunk, the
    columns cast to text in two threads; Parquet: a row group per :data:`ROW_GROUP_ROWS`
    rows); :meth:`close` renames it to ``path``, :meth:`abort` removes it, and a ``with``
    block aborts when it raises, so a failure mid-stream leaves neither an output nor a
    temporary file. The layout is in the module docstring; ``meta`` (JSON-serialisable)
    joins the Parquet provenance, with the method, delay and LPF of the first chunk.

    Parameters
    ----------
    path : path-like
        Output file; its directory must exist.
    meta : dict, optional
        Facts for the Parquet provenance (input, stage, friction map, ...).
    """

    def __init__(self, path: str | os.PathLike[str], meta: dict[str, Any] | None = None) -> None:
        path = Path(path)
        self.suffix = path.suffix.lower()
        if self.suffix not in OUTPUT_SUFFIXES:
            raise ValueError(f"{path}: output must end in .csv or .parquet")
        self.path = path
        self.meta = dict(meta or {})
        self.rows = 0
        self._target = AtomicTarget(path)
        self._sink: pa.NativeFile | None = None
        self._writer: pq.ParquetWriter | None = None
        self._pool: ThreadPoolExecutor | None = None  # CSV: casts columns to text
        self._pending: list[pa.Table] = []
        self._pending_rows = 0
        self._names: list[str] | None = None
        self._schema: pa.Schema | None = None

    def __enter__(self) -> EstimateWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def write(self, estimate: ForceEstimate) -> None:
        """Append the rows of one chunk's estimate (all chunks of one stream)."""
        columns: dict[str, np.ndarray] = {"time": estimate.time, "force": estimate.force}
        if estimate.force_measured is not None:
            columns["force_measured"] = estimate.force_measured
        columns["valid"] = estimate.valid.astype(bool)
        if estimate.friction_margin is not None:
            columns["friction_margin"] = estimate.friction_margin
        if self._names is None:
            self._open(estimate, list(columns))
        elif list(columns) != self._names:
            raise ValueError(f"{self.path}: a chunk has columns {list(columns)}, the first"
                             f" had {self._names}")
        table = pa.table(columns, schema=self._schema)
        self.rows += table.num_rows
        if self._pool is not None:
            assert self._sink is not None
            for start in range(0, table.num_rows, _CSV_BATCH_ROWS):
                self._sink.write(self._csv_text(table.slice(start, _CSV_BATCH_ROWS)))
            return
        self._pending.append(table)
        self._pending_rows += table.num_rows
        if self._pending_rows >= ROW_GROUP_ROWS:
            self._flush()

    def _open(self, estimate: ForceEstimate, names: list[str]) -> None:
        self._names = names
        fields = [pa.field(n, pa.bool_() if n == "valid" else pa.float64()) for n in names]
        if self.suffix == ".parquet":
            provenance = {
                "method": estimate.method,
                "delay": estimate.delay,
                "sample_period": estimate.sample_period,
                "lpf_sos": estimate.lpf_sos.tolist(),
                "units": {"time": "s", "force": "N", "force_measured": "N", "valid": "bool",
                          "friction_margin": "N"},
                "version": __version__,
                **self.meta,
            }
            self._schema = pa.schema(
                fields, metadata={ESTIMATE_METADATA_KEY: json.dumps(provenance).encode()}
            )
            self._sink = pa.OSFile(str(self._target.tmp), "wb")
            # float columns of a force hardly repeat: no dictionary (0.75 -> 0.48 s for 4.8 M
            # rows, and smaller)
            self._writer = pq.ParquetWriter(self._sink, self._schema, use_dictionary=False)
        else:
            self._schema = pa.schema(fields)
            self._sink = pa.OSFile(str(self._target.tmp), "wb")
            self._sink.write((",".join(names) + "\n").encode())
            self._pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="cutforce-csv")

    def _csv_text(self, table: pa.Table) -> pa.Buffer:
        """Return the rows as CSV text: what pyarrow's CSV writer writes, cast in threads.

        pyarrow's cast to string gives the shortest text that reads back to the same float64,
        ``nan``, ``inf``, ``true``/``false`` (what its CSV writer writes, 3x faster with the
        columns cast in parallel and joined); no quotes (numbers only).
        """
        assert self._pool is not None
        cells = list(self._pool.map(lambda column: pc.cast(column, pa.string()),
                                    table.columns))  # fmt: skip
        n = table.num_rows
        ends = pa.StringArray.from_buffers(n, pa.py_buffer(np.zeros(n + 1, np.int32)),
                                           pa.py_buffer(b""))  # n empty strings
        lines = pc.binary_join_element_wise(pc.binary_join_element_wise(*cells, ","), ends, "\n")
        text = lines.combine_chunks() if isinstance(lines, pa.ChunkedArray) else lines
        offsets = np.frombuffer(text.buffers()[1], dtype=np.int32)
        start, stop = offsets[text.offset], offsets[text.offset + len(text)]
        return text.buffers()[2][start:stop]

    def _flush(self) -> None:
        if self._pending:
            assert isinstance(self._writer, pq.ParquetWriter)
            self._writer.write_table(pa.concat_tables(self._pending),
                                     row_group_size=ROW_GROUP_ROWS)
            self._pending, self._pending_rows = [], 0

    def close(self) -> Path:
        """Finish the file and rename it to ``path``; return ``path``.

        Raises
        ------
        ValueError
            If no chunk was written (nothing to write).
        """
        try:
            if self._sink is None:
                raise ValueError(f"{self.path}: no rows to write")
            self._flush()
            if self._writer is not None:
                self._writer.close()
            self._sink.close()
            self._writer = self._sink = None
            self._shutdown()
        except BaseException:
            self.abort()
            raise
        return self._target.commit()

    def abort(self) -> None:
        """Drop what was written: no output, no temporary file."""
        for closing in (self._writer, self._sink):
            with contextlib.suppress(Exception):
                if closing is not None:
                    closing.close()
        self._writer = self._sink = None
        self._pending = []
        self._shutdown()
        self._target.discard()

    def _shutdown(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


def write_estimate(
    estimate: ForceEstimate, path: str | os.PathLike[str], meta: dict[str, Any] | None = None
) -> Path:
    """Write an estimate to ``path`` (``.csv`` or ``.parquet``), atomically.

    An :class:`EstimateWriter` given the whole estimate as one chunk. The layout is in the
    module docstring; ``meta`` (JSON-serialisable) joins the Parquet provenance. The
    directory must exist. Returns the path.
    """
    with EstimateWriter(path, meta) as writer:
        writer.write(estimate)
    return writer.path


@dataclass(frozen=True)
class EstimateFile:
    """An estimate read back from a file written by :func:`write_estimate`.

    Parameters
    ----------
    columns : dict of str to ndarray
        ``time``, ``force``, optionally ``force_measured`` and ``friction_margin`` (float64),
        and ``valid`` (bool).
    meta : dict
        The Parquet provenance (empty for CSV).
    path : Path
        The file.
    """

    columns: dict[str, np.ndarray]
    meta: dict[str, Any]
    path: Path

    def to_estimate(self) -> ForceEstimate:
        """Rebuild the :class:`ForceEstimate` of a Parquet file (status 1 where invalid).

        A CSV file carries no LPF and delay: ``ValueError``.
        """
        if "lpf_sos" not in self.meta:
            raise ValueError(f"{self.path}: no provenance (a CSV estimate); read the Parquet")
        valid = self.columns["valid"]
        return ForceEstimate(
            time=self.columns["time"], force=self.columns["force"],
            method=str(self.meta["method"]), delay=float(self.meta["delay"]), valid=valid,
            force_measured=self.columns.get("force_measured"),
            sample_period=float(self.meta["sample_period"]),
            status=np.where(valid, 0, 1).astype(np.uint8),
            lpf_sos=np.asarray(self.meta["lpf_sos"], dtype=float),
            friction_margin=self.columns.get("friction_margin"),
        )


def load_estimate(path: str | os.PathLike[str]) -> EstimateFile:
    """Read an estimate file (CSV or Parquet) written by :func:`write_estimate`."""
    path = Path(path)
    if path.suffix.lower() == ".parquet":
        table = pq.read_table(path)
        raw = (table.schema.metadata or {}).get(ESTIMATE_METADATA_KEY)
        meta = json.loads(raw) if raw else {}
        columns = {name: table.column(name).to_numpy(zero_copy_only=False)
                   for name in table.column_names}
        return EstimateFile(columns, meta, path)
    lines = path.read_text(encoding="utf-8").splitlines()
    names = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:] if line]
    for r, row in enumerate(rows, start=2):
        if len(row) != len(names):
            raise ValueError(f"{path}: row {r} has {len(row)} cells, the header {len(names)}")
    columns = {}
    for i, name in enumerate(names):
        cells = [row[i] for row in rows]
        if name == "valid":
            bad = [k for k, c in enumerate(cells) if c not in ("true", "false")]
            if bad:
                raise ValueError(f"{path}: column 'valid', row {bad[0] + 2}: {cells[bad[0]]!r}"
                                 " is not true or false")
            columns[name] = np.array([c == "true" for c in cells], dtype=bool)
            continue
        try:
            columns[name] = np.array(cells, dtype=np.float64)
        except ValueError:
            k = next(k for k, c in enumerate(cells) if not _is_float(c))
            raise ValueError(f"{path}: column {name!r}, row {k + 2}: {cells[k]!r} is not a"
                             " number") from None
    return EstimateFile(columns, {}, path)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
