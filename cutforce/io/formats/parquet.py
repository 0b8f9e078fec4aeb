"""Parquet files: our own traces (``cutforce`` metadata) and any other, read by row groups.

Columns are read by name; numeric columns are channels, read as float64 (int64 counts convert
exactly up to 2^53); a text or null cell in a column that is used is refused, naming its
sample. Streamed reads go by ``ParquetFile.iter_batches``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from cutforce.io.errors import BadValueError, TraceFormatError, Where
from cutforce.io.formats.base import ChannelInfo, Piece, Source, one_line

__all__ = ["ParquetSource", "has_cutforce_metadata"]

METADATA_KEY = b"cutforce"


def has_cutforce_metadata(path: str | os.PathLike[str]) -> bool:
    """Tell whether a Parquet file is one of our traces.

    Raises
    ------
    TraceFormatError
        If the file is a damaged Parquet file.
    """
    try:
        metadata = pq.read_schema(path).metadata or {}
    except (pa.ArrowException, OSError) as exc:
        raise TraceFormatError(f"{path}: damaged Parquet file ({one_line(exc)})") from None
    return METADATA_KEY in metadata


class ParquetSource(Source):
    """A Parquet file (see the module docstring).

    Parameters
    ----------
    path : str or path-like
        The file.
    fmt : str
        ``"parquet"`` or ``"cutforce-parquet"``.
    """

    def __init__(self, path: str | os.PathLike[str], fmt: str = "parquet") -> None:
        super().__init__(path, fmt)
        try:
            schema = pq.read_schema(path)
        except (pa.ArrowException, OSError) as exc:
            raise TraceFormatError(f"{path}: damaged Parquet file ({one_line(exc)})") from None
        raw = (schema.metadata or {}).get(METADATA_KEY)
        if raw is not None:
            try:
                meta = json.loads(raw.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError):
                raise TraceFormatError(
                    f"{path}: 'cutforce' metadata is not valid JSON"
                ) from None
            self.trace_meta = meta if isinstance(meta, dict) else None
        for field in schema:
            numeric = pa.types.is_integer(field.type) or pa.types.is_floating(field.type)
            self.channels[field.name] = ChannelInfo(
                name=field.name, data_type=str(field.type), numeric=numeric
            )

    def pieces(
        self, names: Sequence[str], chunk_size: int | None = None
    ) -> Iterator[dict[str, Piece]]:
        """Yield the columns ``names`` as float64, ``chunk_size`` rows at a time."""
        offset = 0
        try:
            if chunk_size is None:
                batches: Any = [pq.read_table(self.path, columns=list(names))]
            else:
                batches = pq.ParquetFile(self.path).iter_batches(chunk_size, columns=list(names))
            for batch in batches:
                where = Where(self.path, offset=offset)
                yield {name: self._piece(name, batch.column(name), where) for name in names}
                offset += batch.num_rows
        except (pa.ArrowException, OSError) as exc:
            raise TraceFormatError(f"{self.path}: damaged Parquet file ({one_line(exc)})") from None

    def _piece(self, name: str, column: Any, where: Where) -> Piece:
        if not (pa.types.is_integer(column.type) or pa.types.is_floating(column.type)):
            raise BadValueError(
                f"{self.path}: column {name!r} of type {column.type} is not numeric"
            )
        if column.null_count:
            i = pc.index(column.is_null(), True).as_py()
            raise BadValueError(f"{self.path}: empty cell in column {name!r} at {where.row(i)}")
        return Piece(np.asarray(column.to_numpy(), dtype=np.float64), where)
