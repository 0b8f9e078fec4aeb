"""The file formats cutforce reads, one module each; :func:`open_source` opens any of them.

See :mod:`cutforce.io.readers` for the formats and how they are told apart.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from cutforce.io.errors import TraceFormatError
from cutforce.io.formats.base import (
    ChannelInfo,
    Piece,
    Source,
    decode_head,
    detect_encoding,
    read_head,
)
from cutforce.io.formats.delimited import DelimitedSource
from cutforce.io.formats.parquet import ParquetSource, has_cutforce_metadata
from cutforce.io.formats.sinumerik import SinumerikSource
from cutforce.io.formats.tdms import TdmsSource
from cutforce.io.formats.twincat import ScopeSource, looks_like_scope

__all__ = ["FORMATS", "ChannelInfo", "Piece", "Source", "detect_format", "open_source"]

FORMATS: tuple[str, ...] = (
    "cutforce-parquet", "cutforce-csv", "csv", "twincat-scope-csv", "sinumerik-xml", "tdms",
    "parquet",
)  # fmt: skip
"""Formats :func:`detect_format` can return."""

_MAGIC: tuple[tuple[bytes, str], ...] = (
    (b"\x89PNG\r\n\x1a\n", "a PNG image"),
    (b"\xff\xd8\xff", "a JPEG image"),
    (b"GIF8", "a GIF image"),
    (b"%PDF", "a PDF document"),
    (b"PK\x03\x04", "a ZIP archive (an Excel workbook, or a zipped export?)"),
    (b"\x1f\x8b", "a gzip archive"),
    (b"\x89HDF", "an HDF5 file"),
)
_SUFFIX_FORMATS = {".parquet": "Parquet", ".tdms": "TDMS", ".xml": "XML"}


def detect_format(path: str | os.PathLike[str]) -> str:
    """Tell a trace file's format from its content (one of :data:`FORMATS`).

    Raises
    ------
    TraceFormatError
        If the file is missing, not a regular file, empty, of a known foreign type (an image,
        an archive, ...), or binary of unknown type, or not what its suffix promises.
    """
    path = Path(path)
    if not path.exists():
        raise TraceFormatError(f"{path}: no such file")
    if not path.is_file():
        raise TraceFormatError(f"{path}: not a regular file")
    head = read_head(path, 4096)
    if not head:
        raise TraceFormatError(f"{path}: the file is empty")
    if head.startswith(b"PAR1"):
        return "cutforce-parquet" if has_cutforce_metadata(path) else "parquet"
    if head.startswith((b"TDSm", b"TDSh")):
        return "tdms"
    expected = _SUFFIX_FORMATS.get(path.suffix.lower())
    for magic, what in _MAGIC:
        if head.startswith(magic):
            raise TraceFormatError(f"{path}: this is {what}, not a trace file")
    encoding = detect_encoding(head)
    if expected in ("Parquet", "TDMS") or (b"\x00" in head and not encoding.startswith("utf-16")):
        article = "an" if expected == "XML" else "a"
        kind = f"not {article} {expected} file" if expected else "binary file of unknown type"
        raise TraceFormatError(f"{path}: {kind} (not a trace export)")
    text = decode_head(head, encoding).lstrip("\ufeff \t\r\n")
    if text.startswith("<"):
        return "sinumerik-xml"
    if expected == "XML":
        raise TraceFormatError(f"{path}: not an XML file")
    if text.startswith("# sample_period:"):
        return "cutforce-csv"
    if looks_like_scope(text):
        return "twincat-scope-csv"
    return "csv"


def open_source(path: str | os.PathLike[str], fmt: str | None = None) -> Source:
    """Open a trace file of any format (its header only; samples are read on demand).

    Parameters
    ----------
    path : str or path-like
        The file.
    fmt : str, optional
        Its format (:func:`detect_format` if not given).

    Returns
    -------
    Source

    Raises
    ------
    TraceFormatError
        If the file is not a readable trace of that format.
    """
    fmt = fmt or detect_format(path)
    if fmt in ("parquet", "cutforce-parquet"):
        return ParquetSource(path, fmt)
    if fmt == "tdms":
        return TdmsSource(path)
    if fmt == "sinumerik-xml":
        return SinumerikSource(path)
    if fmt == "twincat-scope-csv":
        return ScopeSource(path)
    source = DelimitedSource(path, fmt)
    if fmt == "cutforce-csv":
        source.trace_meta = _comment_meta(path)
    return source


def _comment_meta(path: str | os.PathLike[str]) -> dict[str, object]:
    """Read the ``# key: value`` metadata lines of our own CSV traces."""
    meta: dict[str, object] = {}
    with open(path, encoding="utf-8", errors="replace") as fh:
        for number, line in enumerate(fh, start=1):
            if not line.startswith("#"):
                break
            key, sep, value = line[1:].partition(":")
            if sep:
                try:
                    meta[key.strip()] = json.loads(value)
                except json.JSONDecodeError:
                    raise TraceFormatError(
                        f"{path}: line {number}: metadata value of {key.strip()!r} is not JSON"
                    ) from None
    return meta
