"""Bringing the clocks of a trace's channels together: one clock, common span, resampled.

Used by :class:`~cutforce.io.assemble.TraceStream` (see there for the rules). Works chunk by
chunk with its buffers carried over, so any chunking gives the same trace: a resampled value
depends only on the samples around its instant, and an instant is emitted only once every
channel has a sample at or after it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import Any, Protocol

import numpy as np

from cutforce.io.errors import TimeBaseError, Where, format_duration
from cutforce.io.mapping import SignalMapping
from cutforce.io.timebase import PERIOD_TOLERANCE, STEP_TOLERANCE, TimeBase, TimeChecker
from cutforce.trace import Trace

__all__ = ["Combiner"]


class _Group(Protocol):
    """What the combiner reads of one clock's group of channels (``assemble._Group``)."""

    label: str
    specs: Sequence[Any]  # each with .channel and .column
    checker: TimeChecker
    done: bool

    @property
    def ready(self) -> bool: ...


class _Stream(Protocol):
    """What the combiner uses of the stream it serves (``assemble.TraceStream``)."""

    path: Any
    mapping: SignalMapping
    resample: str | None
    provenance: dict[str, Any]

    @property
    def groups(self) -> Sequence[_Group]: ...

    def _take(self, group: Any) -> Iterator[tuple[np.ndarray, dict, dict]]: ...

    def _emit(self, time: np.ndarray, values: dict, wheres: dict, period: float) -> Trace: ...


class Combiner:
    """Align the groups' checked samples: one clock, common span, or resampled."""

    def __init__(self, stream: _Stream) -> None:
        """Prepare to align the groups of ``stream``."""
        self.stream = stream
        self.groups = stream.groups
        self.buffers = [_Buffer(g) for g in self.groups]
        self.trimmed: dict[str, int] = {}
        self.reference: int | None = None
        self.started = False

    def time_base(self) -> TimeBase:
        """Return the sample period and gaps of the output clock."""
        group = self.groups[self.reference or 0]
        if group.checker.period is None or not math.isfinite(group.checker.period):
            return TimeBase(self.stream.mapping.sample_period or math.nan)
        return group.checker.time_base()

    def step(self, *, final: bool) -> Iterator[Trace]:
        """Yield the chunks that the samples checked so far settle (all when ``final``)."""
        if not all(g.ready for g in self.groups):
            return
        if not self.started:
            self._start()
        stream = self.stream
        if len(self.groups) == 1:
            group = self.groups[0]
            for time, values, wheres in stream._take(group):
                if time.size:
                    yield stream._emit(time, values, wheres, group.checker.period)
            return
        for group, buffer in zip(self.groups, self.buffers, strict=True):
            for time, values, wheres in stream._take(group):
                buffer.append(time, values, wheres)
        chunk = self._resampled(final) if stream.resample else self._common(final)
        if chunk is not None and chunk[0].size:
            yield stream._emit(*chunk, self.groups[self.reference or 0].checker.period)

    def _start(self) -> None:
        self.started = True
        periods = [g.checker.period for g in self.groups]
        finest = min(range(len(periods)), key=lambda i: periods[i])
        self.reference = finest
        same = all(
            math.isclose(p, periods[finest], rel_tol=PERIOD_TOLERANCE) for p in periods
        )
        if not same and self.stream.resample is None:
            rates = ", ".join(
                f"{s.channel} {s.column!r} every {format_duration(g.checker.period)}"
                for g in self.groups for s in g.specs
            )
            raise TimeBaseError(
                f"{self.stream.path}: the mapped channels are sampled at different rates "
                f"({rates}): read them with resample='hold' or 'linear' (onto "
                f"{format_duration(periods[finest])})"
            )
        sample_period = self.stream.mapping.sample_period
        group = self.groups[finest]
        if sample_period is not None and not math.isclose(
            periods[finest], sample_period, rel_tol=PERIOD_TOLERANCE
        ):
            raise TimeBaseError(
                f"{self.stream.path}: the trace is sampled every "
                f"{format_duration(periods[finest])} (column {group.label!r}) but "
                f"signals.sample_period is {format_duration(sample_period)}"
            )
        if self.stream.resample and not same:
            self.stream.provenance["resample"] = {
                "method": self.stream.resample,
                "sample_period": periods[finest],
                "reference": group.specs[0].channel,
                "periods": {
                    s.channel: g.checker.period for g in self.groups for s in g.specs
                },
            }

    def _common(self, final: bool) -> tuple[np.ndarray, dict, dict] | None:
        """Channels of one period: cut to the span all cover, times checked to agree."""
        buffers = self.buffers
        if any(b.size == 0 and not b.group.done for b in buffers) and not final:
            return None
        period = self.groups[self.reference or 0].checker.period
        tolerance = STEP_TOLERANCE * period + max(g.checker.resolution for g in self.groups)
        if not all(b.emitted for b in buffers):
            if any(b.size == 0 for b in buffers):
                return None
            start = max(b.time[b.start] for b in buffers)
            for b in buffers:
                drop = int(np.searchsorted(b.time[b.start :], start - tolerance, side="left"))
                b.drop(drop, self.trimmed)
        n = min(b.size for b in buffers)
        if n == 0:
            if final:
                for b in buffers:
                    b.drop(b.size, self.trimmed)
            return None
        reference = buffers[self.reference or 0]
        time = reference.time[reference.start : reference.start + n]
        for b in buffers:
            other = b.time[b.start : b.start + n]
            differ = np.flatnonzero(np.abs(other - time) > tolerance)
            if differ.size:
                i = int(differ[0])
                a, c = reference.group.specs[0].column, b.group.specs[0].column
                raise TimeBaseError(
                    f"{self.stream.path}: channels {a!r} and {c!r} are on different clocks "
                    f"(time differs at {b.where(b.group.specs[0].channel, i, 1).row(0)}): "
                    "export them with one sample time"
                )
        values, wheres = {}, {}
        for b in buffers:
            for channel in b.values:
                values[channel] = b.values[channel][b.start : b.start + n]
                wheres[channel] = b.where(channel, 0, n)
            b.consume(n)
        if final:
            for b in buffers:
                b.drop(b.size, self.trimmed)
        return time, values, wheres

    def _resampled(self, final: bool) -> tuple[np.ndarray, dict, dict] | None:
        """Every channel at the instants of the finest one, within the span all cover."""
        ref = self.buffers[self.reference or 0]
        others = [b for b in self.buffers if b is not ref]
        if ref.size == 0 or any(b.seen == 0 for b in others):
            return None
        period = ref.group.checker.period
        tolerance = 1e-3 * period
        start = max(b.first_time for b in self.buffers)
        lead = int(np.searchsorted(ref.time[ref.start : ref.start + ref.size], start - tolerance))
        ref.drop(lead, self.trimmed)
        if ref.size == 0:
            return None
        time = ref.time[ref.start : ref.start + ref.size]
        # Settled instants: every other channel has a sample at or after them.
        end = min(b.time[b.start + b.size - 1] if b.size else -math.inf for b in others)
        n = int(np.searchsorted(time, end + tolerance, side="right"))
        if n == 0:
            if final:
                ref.drop(ref.size, self.trimmed)
            return None
        time = time[:n]
        values = {ch: v[ref.start : ref.start + n] for ch, v in ref.values.items()}
        wheres = {ch: ref.where(ch, 0, n) for ch in ref.values}
        for b in others:
            window = b.time[b.start : b.start + b.size]
            j = np.searchsorted(window, time + tolerance, side="right") - 1
            j = np.maximum(j, 0)
            for channel, v in b.values.items():
                samples = v[b.start : b.start + b.size]
                values[channel] = _sample(window, samples, time, j, self.stream.resample,
                                          tolerance)  # fmt: skip
                wheres[channel] = b.where(channel, 0, b.size).take(j)
            b.consume(int(j[-1]) if j.size else 0)
        ref.consume(n)
        if final:
            ref.drop(ref.size, self.trimmed)
        return time, values, wheres


def _sample(
    time: np.ndarray, values: np.ndarray, at: np.ndarray, j: np.ndarray, method: str | None,
    tolerance: float,
) -> np.ndarray:
    """Values at instants ``at``; ``j`` indexes the last sample at or before each."""
    held = values[j]
    if method == "hold":
        return held
    # v = v_j + (t - t_j) * (v_j+1 - v_j) / (t_j+1 - t_j), exact at the samples themselves.
    k = np.minimum(j + 1, time.shape[0] - 1)
    span = time[k] - time[j]
    exact = (np.abs(at - time[j]) <= tolerance) | (span <= 0)
    slope = np.divide(values[k] - values[j], span, out=np.zeros_like(held), where=~exact)
    return np.where(exact, held, held + (at - time[j]) * slope)


class _Buffer:
    """Checked samples of one group not yet emitted (with their rows)."""

    def __init__(self, group: _Group) -> None:
        self.group = group
        self.time = np.empty(0)
        self.values: dict[str, np.ndarray] = {s.channel: np.empty(0) for s in group.specs}
        self.rows: dict[str, np.ndarray] = {s.channel: np.empty(0, np.int64) for s in group.specs}
        self.index: dict[str, np.ndarray] = {s.channel: np.empty(0, np.int64) for s in group.specs}
        self.start = 0
        self.seen = 0
        self.first_time = math.nan
        self.emitted = False
        self.word = "row"
        self.locate = None

    @property
    def size(self) -> int:
        return self.time.shape[0] - self.start

    def append(self, time: np.ndarray, values: dict[str, np.ndarray],
               wheres: dict[str, Where]) -> None:
        if time.size == 0:
            return
        if self.seen == 0:
            self.first_time = float(time[0])
        self.seen += time.size
        keep = slice(self.start, None)
        self.time = np.concatenate([self.time[keep], time])
        for channel, v in values.items():
            where = wheres[channel]
            self.word, self.locate = where.word, where.locate
            rows = where.rows if where.rows is not None else np.full(v.size, -1, np.int64)
            index = where.index if where.index is not None else (
                where.offset + np.arange(v.size, dtype=np.int64)
            )
            self.values[channel] = np.concatenate([self.values[channel][keep], v])
            self.rows[channel] = np.concatenate([self.rows[channel][keep], rows])
            self.index[channel] = np.concatenate([self.index[channel][keep], index])
        self.start = 0

    def where(self, channel: str, first: int, n: int) -> Where:
        s = slice(self.start + first, self.start + first + n)
        rows = self.rows[channel][s]
        return Where(
            self.group.checker.path,
            rows if rows.size and (rows >= 0).all() else None,
            self.word,
            index=self.index[channel][s],
            locate=self.locate,
        )

    def consume(self, n: int) -> None:
        self.start += n
        self.emitted = True

    def drop(self, n: int, trimmed: dict[str, int]) -> None:
        if n:
            for spec in self.group.specs:
                trimmed[spec.channel] = trimmed.get(spec.channel, 0) + n
        self.start += n


