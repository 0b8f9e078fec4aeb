"""National Instruments TDMS via npTDMS (``pip install 'cutforce[tdms]'``), read in chunks.

Channels are named by channel name, or ``group/channel`` (when a name is in several groups);
a channel with ``wf_increment`` has its own time axis, ``wf_start_offset + k * wf_increment``
[s]. Units (``unit_string``) and descriptions (``description``) are kept; every property is
available as vendor metadata. Samples are read with ``read_data(offset, length)``, so a
streamed file never sits whole in memory. Errors name samples (a TDMS file has no rows).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from cutforce.io.errors import BadValueError, TraceFormatError, Where
from cutforce.io.formats.base import ChannelInfo, Piece, Source, one_line

__all__ = ["TdmsSource"]


def _nptdms() -> Any:
    try:
        import nptdms
    except ImportError:
        return None
    return nptdms


def _numeric(channel: Any) -> bool:
    kind = getattr(channel, "dtype", None)
    return kind is None or np.dtype(kind).kind in "iuf"


class TdmsSource(Source):
    """A TDMS file (see the module docstring).

    Parameters
    ----------
    path : str or path-like
        The file.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        super().__init__(path, "tdms")
        nptdms = _nptdms()
        if nptdms is None:
            raise TraceFormatError(
                f"{path}: reading TDMS needs npTDMS: pip install 'cutforce[tdms]'"
            )
        try:
            tdms = nptdms.TdmsFile.read_metadata(path)
            found = [(g.name, c) for g in tdms.groups() for c in g.channels()]
            lengths = {f"{g}/{c.name}": len(c) for g, c in found}
        except Exception as exc:  # npTDMS raises many kinds on a damaged file
            raise TraceFormatError(f"{path}: damaged TDMS file ({one_line(exc)})") from None
        counts: dict[str, int] = {}
        for _, channel in found:
            counts[channel.name] = counts.get(channel.name, 0) + 1
        self._objects: dict[str, tuple[str, str]] = {}
        self._starts: dict[str, tuple[float, float]] = {}
        self._lengths: dict[str, int] = {}
        for group, channel in found:
            full = f"{group}/{channel.name}"
            name = channel.name if counts[channel.name] == 1 else full
            props = {str(k): str(v) for k, v in channel.properties.items()}
            period = None
            with contextlib.suppress(KeyError, ValueError, TypeError):
                period = float(channel.properties["wf_increment"])
                start = float(channel.properties.get("wf_start_offset", 0.0))
                self._starts[name] = (start, period)
            self.channels[name] = ChannelInfo(
                name=name,
                description=props.get("description", ""),
                unit=props.get("unit_string", ""),
                data_type=getattr(getattr(channel, "data_type", None), "__name__", ""),
                stated_period=period if period and period > 0 else None,
                stated_samples=lengths[full],
                clock=f"channel {full}" if period else None,
                numeric=_numeric(channel),
                vendor=props,
            )
            self._objects[name] = (group, channel.name)
            self._lengths[name] = lengths[full]
            self.add_alias(full, name)
            self.add_alias(props.get("description", ""), name)

    def pieces(
        self, names: Sequence[str], chunk_size: int | None = None
    ) -> Iterator[dict[str, Piece]]:
        """Yield the channels ``names`` in chunks of ``chunk_size`` samples."""
        nptdms = _nptdms()
        total = max((self._lengths[n] for n in names), default=0)
        step = chunk_size or max(total, 1)
        try:
            with nptdms.TdmsFile.open(self.path) as tdms:
                for offset in range(0, max(total, 1), step):
                    piece = {}
                    for name in names:
                        group, channel = self._objects[name]
                        length = max(0, min(step, self._lengths[name] - offset))
                        data = tdms[group][channel].read_data(offset, length) if length else []
                        piece[name] = self._piece(name, np.asarray(data), offset)
                    yield piece
        except (TraceFormatError, GeneratorExit):
            raise
        except Exception as exc:  # npTDMS raises many kinds on a damaged file
            raise TraceFormatError(f"{self.path}: damaged TDMS file ({one_line(exc)})") from None

    def _piece(self, name: str, data: np.ndarray, offset: int) -> Piece:
        where = Where(self.path, offset=offset)
        if data.size and data.dtype.kind not in "iuf":
            raise BadValueError(
                f"{self.path}: channel {name!r} holds {data.dtype} values, not numbers"
            )
        values = data.astype(np.float64)
        time = None
        if name in self._starts:
            start, period = self._starts[name]
            time = start + (offset + np.arange(values.shape[0])) * period
        return Piece(values, where, time)
