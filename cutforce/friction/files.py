"""Friction-map files: one schema, written by :func:`save_friction`, read by :func:`load_friction`.

A map file is Parquet with one row per position bin and the facts in the schema metadata.

Columns: ``position`` [m] (bin centres), ``positive``, ``negative`` [N] (the map towards +x
and −x, NaN where not covered), and ``run<i>_positive``, ``run<i>_negative`` [N] for each
idling run i = 0, 1, … in the order given (discarded runs included).

Metadata, JSON under :data:`METADATA_KEY`, format :data:`FORMAT_VERSION`::

    {"format": 2, "position_start": m, "bin_width": m, "min_speed": m/s,
     "cover_speed": m/s, "velocity_cutoff": Hz, "runs": [ids], "discarded": [ids],
     "per_run_deviation": [N or null], "units": {...},
     "provenance": {"method", "lag_compensation", "cutoff", "order", "motor_resolution",
                    "table_resolution", "speed_fraction", "apply_fraction", "min_samples",
                    "feed_speeds": [m/s per run],
                    "motions": [{"feed_speed": m/s, "ranges": {"+x": [m, m], "-x": ...}}],
                    "inputs", "stage", "stage_fingerprint", "sample_period",
                    "filled_bins", "version", "resample": [per run]}}

(the fields of :class:`~cutforce.friction.provenance.FrictionProvenance`). Format 1, written
by cutforce 0.1.0 before the provenance was typed, is read as well: its ``method`` and
``info`` dictionary (``observer``, ``speed_fraction``, ``apply_fraction``, ``min_samples``,
``filled_bins``, ``stage_source``, ``feed_speeds`` and the ``cutforce`` record of the
commands) are translated into the same provenance. A file that is not a map, or whose field
is missing or of the wrong type, is refused with one line naming the file and the field.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pydantic

from cutforce.friction.map import FrictionMap
from cutforce.friction.provenance import DIRECTION_LABEL, FrictionProvenance
from cutforce.io.atomic import atomic_write

__all__ = [
    "FORMAT_VERSION", "METADATA_KEY", "load_friction", "load_friction_maps", "save_friction",
]  # fmt: skip

FORMAT_VERSION = 2
"""Format written by :func:`save_friction`; 1 is still read."""
METADATA_KEY = b"cutforce.friction_map"
"""Key of the JSON facts in the Parquet schema metadata."""

_UNITS = {"position": "m", "positive": "N", "negative": "N"}
_LABEL_DIRECTION = {label: d for d, label in DIRECTION_LABEL.items()}
_PROVENANCE = pydantic.TypeAdapter(FrictionProvenance)
_PROVENANCE_FIELDS = {f.name for f in dataclasses.fields(FrictionProvenance)}


class _Facts(pydantic.BaseModel):
    """The map's own values in the metadata (its provenance is read separately)."""

    model_config = pydantic.ConfigDict(extra="forbid", strict=False)

    format: int
    position_start: float
    bin_width: float = pydantic.Field(gt=0)
    min_speed: float = pydantic.Field(gt=0)
    cover_speed: float = pydantic.Field(ge=0)
    velocity_cutoff: float = pydantic.Field(gt=0)
    runs: list[int]
    discarded: list[int]
    per_run_deviation: list[float | None]
    units: dict[str, str] = {}
    provenance: dict[str, Any]


# ---------------------------------------------------------------------------------------------
# writing


def save_friction(fmap: FrictionMap, path: str | os.PathLike[str]) -> Path:
    """Write ``fmap`` to ``path`` (Parquet, format :data:`FORMAT_VERSION`), atomically.

    Parameters
    ----------
    fmap : FrictionMap
        The map.
    path : path-like
        Target file; its folder is created. Written to a temporary file beside it, then
        renamed, so a failure leaves nothing behind.

    Returns
    -------
    Path
    """
    target = Path(path)
    columns: dict[str, np.ndarray] = {
        "position": fmap.bin_centres,
        "positive": fmap.positive,
        "negative": fmap.negative,
    }
    for i in range(fmap.run_curves.shape[0]):
        columns[f"run{i}_positive"] = fmap.run_curves[i, 0]
        columns[f"run{i}_negative"] = fmap.run_curves[i, 1]
    provenance = dataclasses.asdict(fmap.provenance)
    provenance["motions"] = [
        {"feed_speed": m.feed_speed,
         "ranges": {DIRECTION_LABEL[d]: list(r) for d, r in m.ranges.items()}}
        for m in fmap.provenance.motions
    ]
    meta = {
        "format": FORMAT_VERSION,
        "position_start": fmap.position_start,
        "bin_width": fmap.bin_width,
        "min_speed": fmap.min_speed,
        "cover_speed": fmap.cover_speed,
        "velocity_cutoff": fmap.velocity_cutoff,
        "runs": list(fmap.runs),
        "discarded": list(fmap.discarded),
        "per_run_deviation": [None if math.isnan(v) else float(v)
                              for v in fmap.per_run_deviation],
        "units": _UNITS,
        "provenance": provenance,
    }
    table = pa.table(columns).replace_schema_metadata(
        {METADATA_KEY: json.dumps(meta, allow_nan=False).encode()}
    )
    target.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(target, lambda fh: pq.write_table(table, fh))


# ---------------------------------------------------------------------------------------------
# reading


def load_friction(path: str | os.PathLike[str]) -> FrictionMap:
    """Read a friction map written by :func:`save_friction` (format 2) or cutforce 0.1.0 (1).

    Parameters
    ----------
    path : path-like
        The Parquet file.

    Returns
    -------
    FrictionMap

    Raises
    ------
    ValueError
        One line ``"<path>: ..."``: the file is missing, not Parquet, not a friction map,
        of an unknown format, or a field is missing or of the wrong type (named).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: friction map not found" if not path.exists()
                         else f"{path}: not a regular file")
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as exc:
        raise ValueError(f"{path}: cannot read friction map ({_one_line(exc)})") from None
    raw = (table.schema.metadata or {}).get(METADATA_KEY)
    if raw is None:
        raise ValueError(f"{path}: not a cutforce friction map (no {METADATA_KEY!r} metadata)")
    try:
        meta = json.loads(raw)
    except ValueError:
        raise ValueError(f"{path}: friction map metadata is not JSON") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: friction map metadata is not a JSON object")
    version = meta.get("format")
    if version == 1:
        meta = _from_format_1(meta, path)
    elif version != FORMAT_VERSION:
        raise ValueError(f"{path}: friction map format {version!r}, expected 1 or"
                         f" {FORMAT_VERSION} (written by a newer cutforce?)")
    facts = _validated(lambda: _Facts.model_validate(meta), path)
    provenance = _provenance(facts.provenance, path)
    return _assemble(table, facts, provenance, path)


def load_friction_maps(paths: Sequence[str | os.PathLike[str]]) -> dict[str, FrictionMap]:
    """Read friction maps: files, or folders whose ``*.parquet`` files are all maps.

    Parameters
    ----------
    paths : sequence of path-like
        Map files or folders.

    Returns
    -------
    dict of str to FrictionMap
        File name as given → map, in the order given (folders sorted by name).

    Raises
    ------
    ValueError
        If a file is not a friction map, or a folder holds none.
    """
    maps: dict[str, FrictionMap] = {}
    for path in map(Path, paths):
        if path.is_dir():
            found = sorted(path.glob("*.parquet"))
            if not found:
                raise ValueError(f"{path}: folder holds no friction map (*.parquet)")
            for f in found:
                maps[str(f)] = load_friction(f)
        else:
            maps[str(path)] = load_friction(path)
    return maps


def _validated(build: Callable[[], Any], path: Path, prefix: str = "") -> Any:
    """Run a pydantic validation; its first error becomes one line naming the field."""
    try:
        return build()
    except pydantic.ValidationError as exc:
        error = exc.errors()[0]
        where = ".".join(str(part) for part in ((prefix,) if prefix else ()) + error["loc"])
        raise ValueError(f"{path}: friction map field {where!r}: {error['msg']}") from None


def _provenance(data: dict[str, Any], path: Path) -> FrictionProvenance:
    unknown = sorted(set(data) - _PROVENANCE_FIELDS)
    if unknown:
        raise ValueError(f"{path}: friction map field 'provenance.{unknown[0]}' is unknown"
                         " (written by a newer cutforce?)")
    data = dict(data)
    motions = data.get("motions", [])
    if not isinstance(motions, list):
        raise ValueError(f"{path}: friction map field 'provenance.motions': not a list")
    data["motions"] = [_motion(m, i, path) for i, m in enumerate(motions)]
    return _validated(lambda: _PROVENANCE.validate_python(data), path, "provenance")


def _motion(record: Any, i: int, path: Path) -> dict[str, Any]:
    where = f"provenance.motions.{i}"
    if not isinstance(record, dict) or not isinstance(record.get("ranges", {}), dict):
        raise ValueError(f"{path}: friction map field {where!r}: not a feed-motion record")
    ranges = {}
    for label, span in record.get("ranges", {}).items():
        if label not in _LABEL_DIRECTION:
            raise ValueError(f"{path}: friction map field '{where}.ranges.{label}': direction"
                             " must be '+x' or '-x'")
        ranges[_LABEL_DIRECTION[label]] = span
    return {**record, "ranges": ranges}


def _assemble(
    table: pa.Table, facts: _Facts, provenance: FrictionProvenance, path: Path
) -> FrictionMap:
    names = set(table.column_names)
    n_runs = len(facts.runs)
    needed = ["positive", "negative"] + [f"run{i}_{side}" for i in range(n_runs)
                                         for side in ("positive", "negative")]
    missing = [c for c in needed if c not in names]
    if missing:
        raise ValueError(f"{path}: friction map column {missing[0]!r} is missing")
    if len(facts.per_run_deviation) != n_runs:
        raise ValueError(f"{path}: friction map field 'per_run_deviation' has"
                         f" {len(facts.per_run_deviation)} values for {n_runs} runs")

    def column(name: str) -> np.ndarray:
        return np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=np.float64)

    curves = np.array([[column(f"run{i}_positive"), column(f"run{i}_negative")]
                       for i in range(n_runs)]).reshape(n_runs, 2, table.num_rows)
    try:
        return FrictionMap(
            position_start=facts.position_start,
            bin_width=facts.bin_width,
            positive=column("positive"),
            negative=column("negative"),
            min_speed=facts.min_speed,
            velocity_cutoff=facts.velocity_cutoff,
            provenance=provenance,
            cover_speed=facts.cover_speed,
            runs=tuple(facts.runs),
            discarded=tuple(facts.discarded),
            per_run_deviation=np.array(
                [math.nan if v is None else v for v in facts.per_run_deviation], dtype=float
            ),
            run_curves=curves,
        )
    except ValueError as exc:
        raise ValueError(f"{path}: {_one_line(exc)}") from None


def _from_format_1(meta: dict[str, Any], path: Path) -> dict[str, Any]:
    """Translate format 1 (an untyped ``info`` dictionary) into format 2's layout."""
    info = meta.get("info", {})
    if not isinstance(info, dict):
        raise ValueError(f"{path}: friction map field 'info': not a JSON object")
    observer = info.get("observer", {})
    record = info.get("cutforce", {})
    if not isinstance(observer, dict) or not isinstance(record, dict):
        raise ValueError(f"{path}: friction map field 'info.observer' or 'info.cutforce':"
                         " not a JSON object")
    if "method" not in meta:
        raise ValueError(f"{path}: friction map field 'method' is missing")
    motions = record.get("feed_motion", [])  # absent: built without the trajectory check
    provenance = {
        "method": meta["method"],
        "lag_compensation": observer.get("lag_compensation", True),
        "cutoff": observer.get("cutoff"),
        "order": observer.get("order"),
        "motor_resolution": observer.get("motor_resolution"),
        "table_resolution": observer.get("table_resolution"),
        "speed_fraction": info.get("speed_fraction", 0.8),
        "apply_fraction": info.get("apply_fraction", 0.25),
        "min_samples": info.get("min_samples", 10),
        "feed_speeds": info.get("feed_speeds", []),
        "motions": motions,
        "inputs": record.get("inputs", []),
        "stage": record.get("stage", info.get("stage_source", "")),
        "stage_fingerprint": record.get("stage_fingerprint", ""),
        "sample_period": record.get("sample_period"),
        "filled_bins": info.get("filled_bins", 0),
        "version": record.get("version", ""),
    }
    kept = {k: meta[k] for k in ("format", "position_start", "bin_width", "min_speed",
                                 "velocity_cutoff", "runs", "discarded", "per_run_deviation",
                                 "units") if k in meta}
    return {**kept, "format": FORMAT_VERSION, "cover_speed": meta.get("cover_speed", 0.0),
            "provenance": provenance}


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
