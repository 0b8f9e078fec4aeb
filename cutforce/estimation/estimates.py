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

CSV: a header line and one row per sample, nothing else (floats as the shortest text that
reads back exactly, ``nan``, ``true``/``false``), so spreadsheets, pandas and numpy read it as
is. Parquet: float64 columns and a bool ``valid``, with the provenance (method, delay, LPF
sections, input, stage, friction map) as JSON in the schema metadata under
:data:`ESTIMATE_METADATA_KEY`. Both are written atomically (temporary file, then rename).
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from cutforce._version import __version__
from cutforce.io.atomic import atomic_write
from cutforce.observers import ForceEstimate

__all__ = [
    "ESTIMATE_METADATA_KEY", "OUTPUT_SUFFIXES", "EstimateFile", "load_estimate",
    "write_estimate",
]  # fmt: skip

ESTIMATE_METADATA_KEY = b"cutforce.estimate"
"""Key of the JSON provenance in the schema metadata of Parquet estimate files."""
OUTPUT_SUFFIXES: tuple[str, ...] = (".csv", ".parquet")
"""Suffixes that make ``-o`` a file (one input); anything else is a folder."""


def write_estimate(
    estimate: ForceEstimate, path: str | os.PathLike[str], meta: dict[str, Any] | None = None
) -> Path:
    """Write an estimate to ``path`` (``.csv`` or ``.parquet``), atomically.

    The layout is in the module docstring; ``meta`` (JSON-serialisable) joins the Parquet
    provenance. The directory must exist. Returns the path.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in OUTPUT_SUFFIXES:
        raise ValueError(f"{path}: output must end in .csv or .parquet")
    columns: dict[str, np.ndarray] = {"time": estimate.time, "force": estimate.force}
    if estimate.force_measured is not None:
        columns["force_measured"] = estimate.force_measured
    columns["valid"] = estimate.valid.astype(bool)
    if suffix == ".csv":
        return atomic_write(path, lambda fh: _write_csv(fh, columns))
    provenance = {
        "method": estimate.method,
        "delay": estimate.delay,
        "sample_period": estimate.sample_period,
        "lpf_sos": estimate.lpf_sos.tolist(),
        "units": {"time": "s", "force": "N", "force_measured": "N", "valid": "bool"},
        "version": __version__,
        **(meta or {}),
    }
    table = pa.table(columns).replace_schema_metadata(
        {ESTIMATE_METADATA_KEY: json.dumps(provenance).encode()}
    )
    return atomic_write(path, lambda fh: pq.write_table(table, fh))


def _write_csv(fh: Any, columns: dict[str, np.ndarray]) -> None:
    text = io.TextIOWrapper(fh, encoding="utf-8", newline="\n")
    text.write(",".join(columns) + "\n")
    cells = [c.tolist() for c in columns.values()]
    for row in zip(*cells, strict=True):
        # repr: the shortest text that reads back to the same float64
        text.write(",".join(("true" if v else "false") if isinstance(v, bool) else repr(v)
                            for v in row) + "\n")
    text.flush()
    text.detach()


@dataclass(frozen=True)
class EstimateFile:
    """An estimate read back from a file written by :func:`write_estimate`.

    Parameters
    ----------
    columns : dict of str to ndarray
        ``time``, ``force``, optionally ``force_measured`` (float64) and ``valid`` (bool).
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
    columns = {}
    for i, name in enumerate(names):
        cells = [row[i] for row in rows]
        columns[name] = (np.array([c == "true" for c in cells], dtype=bool) if name == "valid"
                         else np.array(cells, dtype=np.float64))
    return EstimateFile(columns, {}, path)
