"""Source blocks → streaming estimator → monitors → view, alarms, event outputs, archive.

:class:`LivePipeline` is synchronous and owns no thread: the runner feeds it blocks as they
come (:meth:`LivePipeline.feed`), the web server reads its view, alarms and health.

Monitors plug in through :class:`Monitor`: an object with ``process(chunk) -> events`` and
``reset()``, where ``chunk`` is a :class:`cutforce.monitoring.MonitorInput` (``time``: the
estimate's time stamps, when the force acted; ``force``, ``valid``, and ``table_position``
at those time stamps), as ``cutforce.monitoring.ToolMonitor`` takes it; an event has ``time``,
``kind``, ``severity``, ``value``, ``threshold``, ``detail`` and ``to_dict()``
(``MonitorEvent``). They are made at the first block, when the sample period and the
estimator's delay are known (:data:`MonitorFactory`), and reset at every break of the
stream's continuity. Each event goes, in this order, to the archive, to every
:class:`EventSink` (the ``--events`` file, MQTT) and to the alarm board the page shows.
"""

from __future__ import annotations

import contextlib
import math
import time as _time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from cutforce.estimation.estimator import StreamingEstimator
from cutforce.live.archive import Archive
from cutforce.live.frames import Block
from cutforce.live.view import LiveView
from cutforce.monitoring import MonitorInput
from cutforce.observers import ForceEstimate

__all__ = [
    "AlarmBoard",
    "Event",
    "EventSink",
    "LivePipeline",
    "Monitor",
    "MonitorFactory",
    "PipelineCounters",
]


class Event(Protocol):
    """A monitor's finding (``cutforce.monitoring.MonitorEvent`` is one)."""

    time: float
    kind: str
    severity: str
    value: float
    threshold: float
    detail: str

    def to_dict(self) -> dict[str, Any]:
        """Return the event as JSON values."""
        ...


class Monitor(Protocol):
    """A streaming monitor (``cutforce.live.monitors.LiveToolMonitor`` is one).

    A monitor may also have ``tooth_peaks() -> (flute, peak) or None``: the teeth the last
    chunk completed, which the page then draws instead of its own tooth clock's.
    """

    def process(self, chunk: MonitorInput) -> Sequence[Event]:
        """Consume one chunk, return the events it completed."""
        ...

    def reset(self) -> None:
        """Forget the stream (called at a break of its continuity)."""
        ...


MonitorFactory = Callable[[float, float], Sequence[Monitor]]
"""``factory(sample_period, delay)`` → the monitors of a run (made at the first block)."""


class EventSink(Protocol):
    """Where events go besides the page: ``emit(event_dict)`` (file, MQTT)."""

    def emit(self, event: dict[str, Any]) -> None:
        """Send or write one event (JSON values)."""
        ...


@dataclass
class PipelineCounters:
    """What the pipeline has done (part of the stream's health).

    Attributes
    ----------
    samples : int
        Samples received from the source.
    estimated : int
        Samples the estimator took.
    refused : int
        Samples of chunks the estimator refused (e.g. outside the friction map): shown as
        no estimate.
    valid : int
        Estimated samples flagged valid.
    breaks : int
        Continuity breaks after the start.
    events : int
        Events from the monitors.
    last_refusal, last_monitor_error : str
        The latest reasons.
    """

    samples: int = 0
    estimated: int = 0
    refused: int = 0
    valid: int = 0
    breaks: int = 0
    events: int = 0
    last_refusal: str = ""
    last_monitor_error: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Return the counters as a dictionary."""
        return dict(self.__dict__)


@dataclass
class AlarmBoard:
    """The events of the run as the page lists them, and their acknowledgement.

    Attributes
    ----------
    events : list of dict
        Each event's ``to_dict()`` plus ``id`` (0, 1, ...), ``received`` (wall clock [s]
        when the pipeline had it), ``time_wall`` (wall clock of the event's ``time``: when
        the sample it refers to entered) and ``acknowledged``.
    listeners : list of callable
        Called with each new event's entry, and with None after an acknowledgement.
    """

    events: list[dict[str, Any]] = field(default_factory=list)
    listeners: list[Callable[[dict[str, Any] | None], None]] = field(default_factory=list)
    kinds: tuple[str, ...] = ()

    def add(self, event: dict[str, Any], received: float, time_wall: float) -> dict[str, Any]:
        """Add an event; return its entry."""
        entry = {**event, "id": len(self.events), "received": received,
                 "time_wall": time_wall, "acknowledged": False}  # fmt: skip
        self.events.append(entry)
        for listener in list(self.listeners):
            listener(entry)
        return entry

    def acknowledge(self, up_to: int | None = None) -> None:
        """Acknowledge every event (or those with ``id <= up_to``)."""
        for e in self.events:
            if up_to is None or e["id"] <= up_to:
                e["acknowledged"] = True
        for listener in list(self.listeners):
            listener(None)

    def states(self) -> dict[str, str]:
        """Kind → worst unacknowledged severity (``ok`` without one), for every kind seen."""
        rank = {"ok": 0, "info": 1, "warning": 2, "alarm": 3}
        out = dict.fromkeys(self.kinds, "ok")
        for e in self.events:
            kind = str(e.get("kind"))
            state = "ok" if e["acknowledged"] else str(e.get("severity"))
            if rank.get(state, 0) >= rank.get(out.get(kind, "ok"), 0):
                out[kind] = state
        return out


class LivePipeline:
    """The live chain for one source (see the module docstring).

    Parameters
    ----------
    estimator : StreamingEstimator
        The streaming estimator (``process(chunk) -> ForceEstimate``, ``delay``,
        ``finish()``).
    spindle_speed : float
        [min⁻¹] (the view's tooth-pass harmonics and per-tooth peaks).
    flutes : int
    monitors : MonitorFactory, optional
        Makes the monitors at the first block.
    sinks : sequence of EventSink
        Event outputs besides the page.
    archive : Archive, optional
    rate : float
        Replay speed (1 for live sources): wall seconds per source second is 1 / rate.
    kinds : sequence of str
        Event kinds the page shows a state for from the start.
    clock : callable
        Wall clock [s since the epoch].
    """

    def __init__(
        self,
        estimator: StreamingEstimator,
        spindle_speed: float,
        flutes: int,
        *,
        monitors: MonitorFactory | None = None,
        sinks: Sequence[EventSink] = (),
        archive: Archive | None = None,
        rate: float = 1.0,
        kinds: Sequence[str] = (),
        clock: Callable[[], float] = _time.time,
    ) -> None:
        self.estimator = estimator
        self.spindle_speed = float(spindle_speed)
        self.flutes = int(flutes)
        self._monitor_factory = monitors
        self.monitors: list[Monitor] | None = None
        self.sinks = list(sinks)
        self.archive = archive
        self.rate = float(rate)
        self.clock = clock
        self.alarms = AlarmBoard(kinds=tuple(kinds))
        self.counters = PipelineCounters()
        self.view: LiveView | None = None
        self.sample_period: float | None = None
        self.stream = -1  # continuous stretch number
        self.entered = math.nan  # wall clock of the newest sample's entry
        self.newest_time = math.nan  # its time on the source's clock
        self._blocks: deque[tuple[float, float, float]] = deque(maxlen=4096)
        self._position_tail = np.zeros(0)
        self._last_entered = math.nan
        self._rate_window: deque[tuple[float, int]] = deque(maxlen=256)
        self.breaks_shown: deque[tuple[float, str]] = deque(maxlen=64)
        """Display time and reason of the latest breaks (the plot's markers)."""

    # -- feeding -------------------------------------------------------------------------
    def feed(self, block: Block) -> list[dict[str, Any]]:
        """Run one block through the chain; return the events it raised (as dictionaries).

        Parameters
        ----------
        block : Block

        Returns
        -------
        list of dict
        """
        trace = block.trace
        n = len(trace)
        if n == 0:
            return []
        if self.view is None:
            self.sample_period = trace.sample_period
            self.view = LiveView(trace.sample_period, self.spindle_speed, self.flutes)
        self.counters.samples += n
        self._rate_window.append((block.entered, n))
        restart = block.restart or self.stream < 0
        if restart:
            self._restart(block)
        self._blocks.append((float(trace.time[0]), float(trace.time[-1]), block.entered))
        self.entered, self.newest_time = block.entered, float(trace.time[-1])
        try:
            estimate = self.estimator.process(trace)
        except ValueError as exc:
            return self._refused(block, str(exc))
        self.counters.estimated += n
        self.counters.valid += int(np.count_nonzero(estimate.valid))
        position = self._positions(trace.table_position, estimate.delay_samples)
        if self.monitors is None:
            made = self._monitor_factory(trace.sample_period, estimate.delay) \
                if self._monitor_factory is not None else ()
            self.monitors = list(made)
        self.view.append(estimate.time, estimate.force, estimate.valid)
        if self.archive is not None:
            self.archive.add_estimate(estimate.time, estimate.force, estimate.valid, position,
                                      self.stream, estimate.friction_margin)  # fmt: skip
        self._last_entered = block.entered
        return self._monitor(estimate, position)

    def warm_up(self, sample_period: float = 50e-6, samples: int = 4000) -> None:
        """Run throwaway monitors once on a synthetic chunk (numba kernels loaded).

        Their first real chunk then does not wait for numba to compile or load the kernels
        (a second or more) while the page waits.

        Parameters
        ----------
        sample_period : float
            [s] of the synthetic chunk (any value: the kernels are compiled per type).
        samples : int
            Length of the synthetic chunk.
        """
        if self._monitor_factory is None:
            return
        t = np.arange(samples) * sample_period
        chunk = MonitorInput(t, np.zeros(samples), np.ones(samples, dtype=bool), t * 1e-3)
        for monitor in self._monitor_factory(sample_period, 0.0):
            # a reference refuses the synthetic path (it starts elsewhere): compiled all the same
            with contextlib.suppress(ValueError):
                monitor.process(chunk)

    def _restart(self, block: Block) -> None:
        """Start estimator, monitors and view over: continuity breaks before ``block``."""
        if self.stream >= 0:
            self.counters.breaks += 1
            self.estimator.finish()
            for m in self.monitors or ():
                m.reset()
        self.stream += 1
        self._position_tail = np.zeros(0)
        first = float(block.trace.time[0])
        elapsed = block.entered - self._last_entered if math.isfinite(self._last_entered) else 0.0
        assert self.view is not None
        self.view.restart(first, elapsed)
        if self.archive is not None:
            self.archive.add_break(first, block.reason or "start", self.stream)
        self.breaks_shown.append((self.view.display_time(first), block.reason or "start"))

    def _refused(self, block: Block, reason: str) -> list[dict[str, Any]]:
        """Show a chunk the estimator refused (its state unchanged) as no estimate; start over."""
        n = len(block)
        self.counters.refused += n
        self.counters.last_refusal = " ".join(reason.split())
        delay = self.estimator.delay if self.estimator.observer_ is not None else 0.0
        time = block.trace.time - delay
        assert self.view is not None
        self.view.append(time, np.full(n, np.nan, dtype=np.float32), np.zeros(n, dtype=bool))
        # the samples never reached the observer: the stream is not continuous any more
        self.estimator.finish()
        for m in self.monitors or ():
            m.reset()
        self._position_tail = np.zeros(0)
        self.stream += 1
        if self.archive is not None:
            self.archive.add_break(float(time[-1]), f"no estimate: {self.counters.last_refusal}",
                                   self.stream)  # fmt: skip
        self._last_entered = block.entered
        return []

    def _positions(self, table_position: np.ndarray, shift: int) -> np.ndarray:
        """Table position at the estimate's time stamps (shifted by the delay, across chunks)."""
        if self._position_tail.shape[0] != shift:
            self._position_tail = np.full(shift, table_position[0])
        joined = np.concatenate([self._position_tail, table_position])
        n = table_position.shape[0]
        self._position_tail = joined[n:]
        return joined[:n]

    def _monitor(self, estimate: ForceEstimate, position: np.ndarray) -> list[dict[str, Any]]:
        if not self.monitors:
            return []
        # a sample without a finite force is an invalid one with force 0 (MonitorInput)
        chunk = MonitorInput(estimate.time, estimate.force, estimate.valid, position,
                             estimate.friction_margin)  # fmt: skip
        out = []
        for monitor in self.monitors:
            try:
                events = monitor.process(chunk)
            except ValueError as exc:  # a monitor's refusal must not stop the others
                self.counters.last_monitor_error = f"{type(monitor).__name__}: {exc}"
                continue
            for event in events:
                out.append(self._dispatch(event.to_dict()))
            teeth = getattr(monitor, "tooth_peaks", None)  # optional: the monitors' teeth
            if teeth is not None and (found := teeth()) is not None:
                assert self.view is not None
                self.view.add_teeth(*found)
        return out

    def _dispatch(self, event: dict[str, Any]) -> dict[str, Any]:
        self.counters.events += 1
        if self.archive is not None:
            self.archive.add_event(event, self.stream)
        for sink in self.sinks:
            sink.emit(event)
        t = event.get("time")
        wall = self.wall_time(float(t)) if t is not None else math.nan
        return self.alarms.add(event, self.clock(), wall)

    # -- reading -------------------------------------------------------------------------
    def wall_time(self, time: float) -> float:
        """Wall clock at which the sample of source time ``time`` entered (or was due)."""
        if not self._blocks:
            return math.nan
        for first, last, entered in reversed(self._blocks):
            if time >= first:
                return entered - (last - time) / self.rate
        _, last, entered = self._blocks[0]  # older than what is kept: extrapolated
        return entered - (last - time) / self.rate

    def sample_rate(self) -> float:
        """Return the samples per wall-clock second over the last two seconds (NaN before any)."""
        now = self.clock()
        recent = [(t, n) for t, n in self._rate_window if now - t <= 2.0]
        if len(recent) < 2:
            return math.nan
        span = recent[-1][0] - recent[0][0]
        return sum(n for _, n in recent[1:]) / span if span > 0 else math.nan

    def health(self) -> dict[str, Any]:
        """Return the pipeline's part of the stream's health (JSON values)."""
        now = self.clock()
        return {
            **self.counters.to_dict(),
            "sample_period": self.sample_period,
            "sample_rate": _finite(self.sample_rate()),
            "silent": _finite(now - self.entered) if math.isfinite(self.entered) else None,
            "newest_time": _finite(self.newest_time),
            "stream": self.stream,
            "monitors": [type(m).__name__ for m in self.monitors or ()],
        }

    def close(self) -> None:
        """Close the archive (everything pending written)."""
        if self.archive is not None:
            self.archive.close()


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None
