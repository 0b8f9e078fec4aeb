"""From a file's channels to validated trace chunks: mapping, SI units, clocks, resampling.

:class:`TraceStream` is the one path from a :class:`~cutforce.io.formats.base.Source` to
:class:`~cutforce.trace.Trace` chunks; a batch read is the stream read in one chunk, so the
two agree bit for bit. Each mapped channel keeps its own clock (its time column or time axis):

* channels on one clock (one time column, or equal time stamps) give the trace directly;
* channels of the same sample period on grids that coincide are cut to their common span;
* channels of different sample periods are refused, naming each channel's period, unless the
  caller asks ``resample="hold"`` (the last sample at or before each instant) or
  ``"linear"`` (interpolated between the two around it), onto the finest mapped period; the
  channel with that period is not touched, the others are sampled at its instants within the
  span they all cover. The result says so in its provenance
  (``TraceMeta.extra["resample"]``, :attr:`ReadResult.provenance`).

Every check of :mod:`cutforce.io.validate` runs piece by piece with its state carried over.

Memory holds about a chunk per mapped channel, and the first :data:`PERIOD_WINDOW
<cutforce.io.timebase.PERIOD_WINDOW>` samples of a channel whose period the file does not
state; channels whose samples lie far apart in the file wait for each other: in a Scope
export of several sample times the groups are written side by side from the first row, so
the samples of a slower group that lie ahead in time are held until the faster one catches
up (in proportion to the file's length).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cutforce.io.clocks import Combiner
from cutforce.io.errors import (
    MissingColumnError,
    TraceFormatError,
    Where,
    check_finite,
)
from cutforce.io.formats.base import ChannelInfo, Piece, Source
from cutforce.io.mapping import SIGNAL_KEYS, ColumnMap, ReadResult, SignalMapping
from cutforce.io.timebase import TimeBase, TimeChecker
from cutforce.io.validate import PlausibilityChecker
from cutforce.trace import Trace, TraceMeta

__all__ = ["DEFAULT_CHUNK_SIZE", "RESAMPLE_METHODS", "TraceStream", "concatenate"]

# The groups' samples are brought together by cutforce.io.clocks.

RESAMPLE_METHODS: tuple[str, ...] = ("hold", "linear")
"""What ``resample`` may ask for."""
DEFAULT_CHUNK_SIZE = 1 << 16
"""Samples (rows, records) per piece of a streamed read."""


@dataclass
class _Spec:
    channel: str  # trace channel
    key: str  # [signals] key
    column: str  # the source's channel
    convert: ColumnMap
    info: ChannelInfo


@dataclass
class _Group:
    """The mapped channels of one clock: their pending samples and their time check."""

    label: str  # what messages call its time
    specs: list[_Spec]
    checker: TimeChecker
    time_column: str | None = None  # file time column (None: own time, or synthesized)
    time_map: ColumnMap | None = None
    period: float | None = None  # synthesized time: signals.sample_period
    pending: list[tuple[np.ndarray, dict[str, np.ndarray], dict[str, Where], Where]] = field(
        default_factory=list
    )
    held: int = 0
    count: int = 0
    raw_prefix: list[np.ndarray] | None = None  # first raw time stamps (file time column)
    done: bool = False

    @property
    def ready(self) -> bool:
        return self.checker.period is not None


class TraceStream:
    """A trace file read as validated chunks in SI units (see the module docstring).

    Parameters
    ----------
    source : Source
        The opened file.
    mapping : SignalMapping, optional
        The machine file's ``[signals]`` table; None: channels named canonically, in SI.
    allow_gaps : bool
        Accept missing samples (time then jumps at the gaps, which are reported).
    resample : {"hold", "linear"}, optional
        Bring channels of different sample periods onto the finest one.
    chunk_size : int, optional
        About how many samples a chunk holds; None: the whole file in one chunk.
    screw_lead : float, optional
        The machine's lead [m/rev]: the motor and table encoders must agree
        (:class:`~cutforce.io.validate.PlausibilityChecker`).

    Attributes
    ----------
    path, format : str
        The file and its format.
    columns : dict
        Trace channel -> the file's channel it comes from (or how it is made).
    units : dict
        Trace channel -> unit the file states for that channel, where it does.
    channels : dict
        Trace channel -> :class:`ChannelInfo` of its source (vendor metadata).
    provenance : dict
        How the trace was made beyond a plain read (resampling, a cut to a common span).

    Raises
    ------
    TraceFormatError
        A ``ValueError`` with a one-line message naming file, column and row, for a missing
        column or any failed check (raised when the chunk holding the problem is read).
    """

    def __init__(
        self,
        source: Source,
        mapping: SignalMapping | None = None,
        *,
        allow_gaps: bool = False,
        resample: str | None = None,
        chunk_size: int | None = DEFAULT_CHUNK_SIZE,
        screw_lead: float | None = None,
    ) -> None:
        if resample is not None and resample not in RESAMPLE_METHODS:
            raise ValueError(
                f"resample must be one of {RESAMPLE_METHODS} or None, got {resample!r}"
            )
        self.source = source
        self.path = source.path
        self.format = source.format
        self.mapping = mapping or SignalMapping()
        self.allow_gaps = allow_gaps
        self.resample = resample
        self.chunk_size = chunk_size
        self.native = source.format.startswith("cutforce-") and not self.mapping.maps_columns
        self.specs = self._resolve()
        self.groups = self._group()
        self.columns = {s.channel: s.column for s in self.specs}
        self.columns["time"] = self._time_label()
        self.units = {s.channel: s.info.unit for s in self.specs if s.info.unit}
        group = self.groups[0]
        time_unit = (
            source.channels[group.time_column].unit if group.time_column is not None
            else source.time_unit(group.specs[0].info.clock) if group.period is None
            else ""
        )
        if time_unit:
            self.units["time"] = time_unit
        self.channels = {s.channel: s.info for s in self.specs}
        self.provenance: dict[str, Any] = {}
        self.time_base: TimeBase | None = None
        self._plausible = PlausibilityChecker(self.path, self.columns, screw_lead)
        self._chunk_meta: TraceMeta | None = None

    # -----------------------------------------------------------------------------------------
    # Which file channel makes which trace channel, on which clock

    def _resolve(self) -> list[_Spec]:
        keys = [k for k in SIGNAL_KEYS if k != "time"]
        specs = []
        for key in keys:
            entry = getattr(self.mapping, key)
            channel = SIGNAL_KEYS[key]
            column = self._find(key, entry, required=key != "force")
            if column is not None:
                convert = entry if entry is not None else ColumnMap(column=column)
                specs.append(_Spec(channel, key, column, convert, self.source.channels[column]))
        if self.native and self.source.find("force_true") is not None:
            specs.append(_Spec("force_true", "force_true", "force_true",
                               ColumnMap(column="force_true"),
                               self.source.channels["force_true"]))  # fmt: skip
        return specs

    def _find(self, key: str, entry: ColumnMap | None, *, required: bool) -> str | None:
        source = self.source
        channel = SIGNAL_KEYS[key]
        if entry is not None:
            column = source.find(entry.column)
            if column is None:
                raise MissingColumnError(
                    f"{self.path}: column {entry.column!r} of signals.{key} not found"
                    f"{_did_you_mean(entry.column, source)}; present: {_present(source)}"
                )
            return column
        column = source.find(channel)
        if column is None and required:
            raise MissingColumnError(
                f"{self.path}: no column for {channel}: the file has no column {channel!r} and"
                f" [signals] maps none (signals.{key} = {{ column = ... }}); present: "
                f"{_present(source)}"
            )
        return column

    def _group(self) -> list[_Group]:
        mapping, source = self.mapping, self.source
        stated_native = None
        if self.native and source.trace_meta:
            stated_native = source.trace_meta.get("sample_period")
        time_entry = mapping.time
        time_column = None
        if time_entry is not None:
            time_column = source.find(time_entry.column)
            if time_column is None:
                clocked = any(info.clock for info in source.channels.values())
                hint = (
                    " (this format has its own time axis: leave signals.time out)"
                    if clocked
                    else _did_you_mean(time_entry.column, source)
                )
                raise MissingColumnError(
                    f"{self.path}: column {time_entry.column!r} of signals.time not found{hint};"
                    f" present: {_present(source)}"
                )
        by_clock: dict[str, list[_Spec]] = {}
        for spec in self.specs:
            clock = spec.info.clock if time_column is None and spec.info.clock else "file"
            by_clock.setdefault(clock, []).append(spec)
        if "file" in by_clock and time_column is None:
            if source.find("time") is not None:
                time_column = source.find("time")
                time_entry = ColumnMap(column="time")
            elif mapping.sample_period is None:
                raise MissingColumnError(
                    f"{self.path}: no time: no column 'time', signals.time maps none and "
                    f"signals.sample_period is not set; present: {_present(source)}"
                )
        single = len(by_clock) == 1
        groups = []
        for clock, specs in by_clock.items():
            own = clock != "file"
            stated = specs[0].info.stated_period if own else stated_native
            label = (
                f"time of {specs[0].column}" if own else time_column or "signals.sample_period"
            )
            checker = TimeChecker(
                self.path, label,
                sample_period=mapping.sample_period if single else None,
                stated_period=stated,
                resolution=specs[0].info.time_resolution if own else 0.0,
                allow_gaps=self.allow_gaps,
            )  # fmt: skip
            group = _Group(label, specs, checker)
            if not own:
                group.time_column = time_column
                group.time_map = time_entry
                group.period = mapping.sample_period if time_column is None else None
                group.raw_prefix = [] if time_column is not None else None
            groups.append(group)
        return groups

    def _time_label(self) -> str:
        group = self.groups[0]
        if group.time_column is not None:
            return group.time_column
        if group.period is not None:
            return "signals.sample_period"
        return f"time of {group.specs[0].column}"

    # -----------------------------------------------------------------------------------------
    # Reading

    def __iter__(self) -> Iterator[Trace]:
        """Yield the trace in chunks (none if the file holds no sample)."""
        names = list(dict.fromkeys(
            [s.column for s in self.specs]
            + [g.time_column for g in self.groups if g.time_column is not None]
        ))  # fmt: skip
        combine = Combiner(self)
        for piece in self.source.pieces(names, self.chunk_size):
            for group in self.groups:
                self._push(group, piece)
            yield from combine.step(final=False)
        for group in self.groups:
            self._finish(group)
        yield from combine.step(final=True)
        self.time_base = combine.time_base()
        if combine.trimmed:
            self.provenance["trimmed"] = dict(combine.trimmed)

    def read(self) -> ReadResult:
        """Read the whole file into one trace.

        Returns
        -------
        ReadResult
        """
        chunks = list(self)
        assert self.time_base is not None
        period = self.time_base.sample_period
        if not (math.isfinite(period) and period > 0):
            raise TraceFormatError(f"{self.path}: no samples and no sample period")
        trace = concatenate(chunks, self._chunk_meta or self._meta(period))
        return ReadResult(
            trace, self.format, self.time_base, dict(self.columns), dict(self.units),
            channels=dict(self.channels), provenance=dict(self.provenance),
        )  # fmt: skip

    def _meta(self, period: float) -> TraceMeta:
        trace_meta = self.source.trace_meta
        if self.native and trace_meta:
            try:
                return TraceMeta.from_dict({**trace_meta, "source": self.path})
            except (TypeError, ValueError) as exc:
                raise TraceFormatError(f"{self.path}: bad 'cutforce' metadata ({exc})") from None
        extra: dict[str, Any] = {"format": self.format, **self.source.meta}
        if "resample" in self.provenance:
            extra["resample"] = self.provenance["resample"]
        return TraceMeta(sample_period=period, source=self.path, extra=extra)

    def _push(self, group: _Group, piece: dict[str, Piece]) -> None:
        first = piece.get(group.specs[0].column)
        if first is None:
            return
        values, wheres = {}, {}
        n = first.values.shape[0]
        for spec in group.specs:
            part = piece[spec.column]
            if part.values.shape[0] != n:
                raise TraceFormatError(
                    f"{self.path}: column {spec.column!r} has {group.count + part.values.size} "
                    f"samples so far but {group.specs[0].column!r} has {group.count + n}"
                )
            si = spec.convert.to_si(part.values)
            check_finite(part.where, spec.column, si)
            values[spec.channel], wheres[spec.channel] = si, part.where
        time, time_where = self._time(group, piece, first, n)
        group.count += n
        group.pending.append((time, values, wheres, time_where))
        group.held += n
        if not group.ready and group.held >= group.checker.needs:
            self._fix_period(group)

    def _time(self, group: _Group, piece: dict[str, Piece], first: Piece, n: int) -> Any:
        if group.time_column is not None:
            part = piece[group.time_column]
            if part.values.shape[0] != n:
                raise TraceFormatError(
                    f"{self.path}: column {group.specs[0].column!r} has {group.count + n} "
                    f"samples so far but time ({group.time_column}) has "
                    f"{group.count + part.values.shape[0]}"
                )
            assert group.time_map is not None
            if group.raw_prefix is not None and not group.ready:
                group.raw_prefix.append(part.values[: group.checker.needs])
            return group.time_map.to_si(part.values), part.where
        if group.period is not None:
            steps = np.arange(group.count, group.count + n, dtype=np.int64)
            return steps * group.period, first.where
        assert first.time is not None
        return first.time, first.where

    def _fix_period(self, group: _Group) -> None:
        if group.raw_prefix is not None and group.time_map is not None:
            # Integer time stamps (µs, ticks) are quantized to one count.
            raw = np.concatenate(group.raw_prefix or [np.empty(0)])[: group.checker.needs]
            if raw.size and np.all(raw == np.rint(raw)):
                group.checker.resolution = abs(group.time_map.scale)
            group.raw_prefix = None
        prefix = np.concatenate([t for t, _, _, _ in group.pending] or [np.empty(0)])
        for time, _, _, where in group.pending:  # a NaN time is named before it is used
            check_finite(where, group.label, time)
        group.checker.estimate(prefix)

    def _finish(self, group: _Group) -> None:
        if not group.ready:
            self._fix_period(group)
        group.done = True

    def _take(self, group: _Group) -> list[tuple[np.ndarray, dict, dict]]:
        """Check and hand over the group's pending samples (once its period is fixed)."""
        if not group.ready:
            return []
        out = []
        for time, values, wheres, time_where in group.pending:
            group.checker.check(time, time_where)
            out.append((time, values, wheres))
        group.pending.clear()
        group.held = 0
        return out

    def _emit(self, time: np.ndarray, values: dict[str, np.ndarray], wheres: dict[str, Where],
              period: float) -> Trace:
        """Make a checked trace chunk from aligned channels."""
        self._plausible.check(
            time, values["current"], values["motor_angle"], values["table_position"], wheres
        )
        if self._chunk_meta is None:
            self._chunk_meta = self._meta(period)
        return Trace(time=time, meta=self._chunk_meta, **values)


def concatenate(chunks: list[Trace], meta: TraceMeta) -> Trace:
    """Join trace chunks into one trace (an empty trace if there are none); empties the list.

    Parameters
    ----------
    chunks : list of Trace
        Consecutive chunks of one trace; the list is emptied channel by channel as they are
        joined, so that memory holds the whole trace little more than once.
    meta : TraceMeta
        Metadata of the result when there are no chunks (else the chunks').

    Returns
    -------
    Trace
    """
    if len(chunks) == 1:
        return chunks.pop()
    if not chunks:
        empty = np.empty(0)
        return Trace(time=empty, current=empty, motor_angle=empty, table_position=empty,
                     meta=meta)  # fmt: skip
    meta = chunks[0].meta
    parts = {name: [getattr(c, name) for c in chunks] for name in chunks[0].channels()}
    chunks.clear()
    joined = {}
    for name in list(parts):
        joined[name] = np.concatenate(parts.pop(name))
    return Trace(meta=meta, **joined)


# ---------------------------------------------------------------------------------------------
# Messages


def _present(source: Source) -> str:
    names = list(source.channels)
    text = ", ".join(repr(n) for n in names[:30]) or "none"
    return text + (f", ... ({len(names)} columns)" if len(names) > 30 else "")


def _did_you_mean(name: str, source: Source) -> str:
    import difflib

    candidates = list(source.channels) + list(source.aliases)
    folded = {c.casefold(): c for c in candidates}
    match = folded.get(name.casefold()) or next(
        iter(difflib.get_close_matches(name, candidates, n=1, cutoff=0.75)), None
    )
    return f" (did you mean {match!r}?)" if match else ""
