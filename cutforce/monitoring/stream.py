"""One streaming interface for every monitor, fed by a file or by a live stream alike.

A :class:`MonitorInput` chunk is what the estimator gives — time stamps (when the force
acted), force, validity — plus the table position at those time stamps (for the path).
:class:`ToolMonitor` runs all monitors on successive chunks, carrying their state, and
returns the events each chunk completed; any chunking gives the same events, bit for bit.
:func:`monitor_estimate` is the batch call (one chunk), with the checks that need the whole
record first: the spindle speed against the force spectrum (a warning above 2 %) and the
reference's program against this trace's path (refused, with the reason).

::

    data = monitor_input(trace, estimate)              # trace: what was logged
    result = monitor_estimate(data, ProcessInfo(7000, 2), delay=estimate.delay)
    live = ToolMonitor(ProcessInfo(7000, 2), 50e-6, delay=estimate.delay)
    for chunk in chunks:                               # the same, live
        events = live.process(chunk)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from cutforce.monitoring._layout import (
    E_DETECT,
    E_FLUTE,
    E_KIND,
    E_RELATIVE,
    E_SIGMA,
    E_SOURCE,
    E_THRESHOLD,
    E_TIME,
    E_VALUE,
    FLAG_ENGAGED,
    KIND_BREAKAGE,
)
from cutforce.monitoring.chatter import ChatterMonitor
from cutforce.monitoring.config import DEFAULT_CONFIG, MonitorConfig, ProcessInfo
from cutforce.monitoring.envelope import EnvelopeMonitor, PartSummary, TeachIn, WearTrend
from cutforce.monitoring.events import MonitorEvent
from cutforce.monitoring.overload import OverloadMonitor
from cutforce.monitoring.path import PathTracker
from cutforce.monitoring.spindle import SpindleCheck, check_spindle_speed
from cutforce.monitoring.teeth import ToothMonitor, ToothRecords
from cutforce.observers import ForceEstimate, shift_signal
from cutforce.trace import Trace

__all__ = ["MonitorInput", "MonitorResult", "ToolMonitor", "monitor_estimate", "monitor_input"]

#: What decided a tooth event (the event's ``data["statistic"]``).
_STATISTIC = {1.0: "tooth gain", 2.0: "force integral", 3.0: "flute pattern", 4.0: "CUSUM",
              5.0: "tooth gain, two revolutions"}


@dataclass(frozen=True)
class MonitorInput:
    """A chunk of monitor input (all arrays of shape (n,)).

    Parameters
    ----------
    time : ndarray of float64
        When the force acted [s] (the estimate's time stamps).
    force : ndarray of float64
        Estimated force [N].
    valid : ndarray of bool
        The estimator's validity flags.
    table_position : ndarray of float64
        Table position at ``time`` [m].
    friction_margin : ndarray of float64, optional
        How far the estimate's friction compensation may be off [N]
        (:attr:`~cutforce.observers.ForceEstimate.friction_margin`); default 0.
    """

    time: NDArray
    force: NDArray
    valid: NDArray
    table_position: NDArray
    friction_margin: NDArray | None = None

    def __post_init__(self) -> None:
        if self.friction_margin is None:
            object.__setattr__(self, "friction_margin", np.zeros(np.shape(self.time)[0]))
        for name in ("time", "force", "table_position", "friction_margin"):
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), np.float64))
        object.__setattr__(self, "valid", np.ascontiguousarray(self.valid, np.bool_))
        n = self.time.shape[0]
        for name in ("force", "valid", "table_position", "friction_margin"):
            arr = getattr(self, name)
            if arr.ndim != 1 or arr.shape[0] != n:
                raise ValueError(
                    f"monitor input {name!r} has shape {arr.shape}, expected ({n},) like time"
                )
        margin = self.friction_margin
        if not np.all(margin >= 0.0):  # NaN too
            k = int(np.argmax(~(margin >= 0.0)))
            raise ValueError(f"monitor input 'friction_margin' must be >= 0 [N], sample {k} is"
                             f" {margin[k]!r}")  # fmt: skip
        # a sample the monitors cannot use is an invalid one
        bad = ~(np.isfinite(self.force) & np.isfinite(self.table_position))
        if bad.any():
            object.__setattr__(self, "valid", self.valid & ~bad)
            object.__setattr__(self, "force", np.where(bad, 0.0, self.force))
            pos = self.table_position.copy()
            finite = np.isfinite(pos)
            if finite.any():  # hold the last finite position (never invent motion)
                idx = np.maximum.accumulate(np.where(finite, np.arange(n), -1))
                first = int(np.argmax(finite))
                pos = np.where(idx >= 0, pos[np.maximum(idx, 0)], pos[first])
            else:
                pos[:] = 0.0
            object.__setattr__(self, "table_position", pos)

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def slice(self, start: int, stop: int) -> MonitorInput:
        """Return samples ``start:stop``."""
        return MonitorInput(self.time[start:stop], self.force[start:stop],
                            self.valid[start:stop], self.table_position[start:stop],
                            self.friction_margin[start:stop])  # fmt: skip


def monitor_input(trace: Trace, estimate: ForceEstimate) -> MonitorInput:
    """Build the monitors' input from a logged trace and its force estimate.

    The table position is shifted by the estimator's delay so that it belongs to the
    estimate's time stamps (the first samples, before any position is known, are invalid).
    Only the trace's ``table_position`` is read; the estimate's friction margin goes
    along.

    Parameters
    ----------
    trace : Trace
    estimate : ForceEstimate
        Of that trace.

    Returns
    -------
    MonitorInput
    """
    if len(trace) != len(estimate):
        raise ValueError(f"trace has {len(trace)} samples, the estimate {len(estimate)}")
    pos = shift_signal(trace.table_position, estimate.delay_samples)
    return MonitorInput(estimate.time, estimate.force, estimate.valid, pos,
                        estimate.friction_margin)  # fmt: skip


@dataclass(frozen=True)
class MonitorResult:
    """What monitoring one part gave.

    Parameters
    ----------
    events : tuple of MonitorEvent
        In order of detection.
    teeth : ToothRecords
        Per-tooth features (empty unless kept).
    part : PartSummary
        The part's cutting level along its path (teach-in material).
    warnings : tuple of str
        Input problems that did not stop monitoring (e.g. a spindle speed off the force's).
    process : ProcessInfo
        What the monitors were told.
    speed_check : SpindleCheck, optional
        The given spindle speed against the force's tooth pass (:func:`monitor_estimate`
        with ``check_speed``; None where it was not checked or could not be).
    """

    events: tuple[MonitorEvent, ...]
    teeth: ToothRecords
    part: PartSummary
    warnings: tuple[str, ...]
    process: ProcessInfo
    speed_check: SpindleCheck | None = None

    def of_kind(self, kind: str) -> tuple[MonitorEvent, ...]:
        """Events of one kind."""
        return tuple(e for e in self.events if e.kind == kind)


def _tooth_events(rows: NDArray, delay: float) -> list[MonitorEvent]:
    out = []
    for r in rows:
        flute = int(r[E_FLUTE])
        if r[E_KIND] == KIND_BREAKAGE:
            detail = (f"flute {flute} lost {-r[E_RELATIVE] * 100:.0f} % of its cut at once"
                      f" ({r[E_VALUE]:.1f} noise levels)")  # fmt: skip
            kind, severity = "breakage", "alarm"
        else:
            how = "cuts less" if r[E_RELATIVE] < 0 else "leaves more to the next flute"
            detail = f"flute {flute} {how} than it did (CUSUM {r[E_VALUE]:.1f})"
            kind, severity = "chipping", "warning"
        out.append(MonitorEvent(
            time=float(r[E_TIME]), kind=kind, severity=severity, value=float(r[E_VALUE]),
            threshold=float(r[E_THRESHOLD]), detail=detail,
            detected_at=float(r[E_DETECT]) + delay,
            data={"flute": flute, "relative": float(r[E_RELATIVE]), "noise": float(r[E_SIGMA]),
                  "statistic": _STATISTIC.get(float(r[E_SOURCE]), "?"), "unit": "noise levels"},
        ))  # fmt: skip
    return out


class ToolMonitor:
    """All monitors on one part, chunk by chunk (see the module docstring).

    Parameters
    ----------
    process : ProcessInfo
        Spindle speed, flutes, force limit.
    sample_period : float
        [s].
    config : MonitorConfig
    reference : TeachIn, optional
        Good parts of this program: enables envelopes, air cut and the wear trend.
    wear : WearTrend, optional
        The trend over a series of parts (shared between the parts' monitors); default a new
        one when a reference is given.
    delay : float
        The estimator's delay [s], added to every detection time (the monitor knew when the
        last sample it used had been logged).
    keep_teeth : bool
        Keep the per-tooth records for the result (reports, tests).
    """

    def __init__(
        self,
        process: ProcessInfo,
        sample_period: float,
        *,
        config: MonitorConfig = DEFAULT_CONFIG,
        reference: TeachIn | None = None,
        wear: WearTrend | None = None,
        delay: float = 0.0,
        keep_teeth: bool = True,
    ) -> None:
        if not sample_period > 0:
            raise ValueError(f"sample_period must be positive, got {sample_period!r}")
        self.info = process
        self.sample_period = float(sample_period)
        self.config = config
        self.reference = reference
        self.delay = float(delay)
        self.keep_teeth = keep_teeth
        self.wear = wear if wear is not None or reference is None else WearTrend(reference, config)
        self._teeth = ToothMonitor(process, sample_period, config)
        self._chatter = ChatterMonitor(
            process, sample_period, config,
            taught=reference.chatter_limit() if reference is not None else None,
        )  # fmt: skip
        self._overload = (
            OverloadMonitor(process.force_limit, config.overload_window, sample_period)
            if process.force_limit is not None
            else None
        )
        self._envelope = EnvelopeMonitor(process, config, reference)
        self._path = PathTracker()
        self.reset()

    def reset(self) -> None:
        """Start a new part (what was learned about the tool is forgotten too)."""
        for m in (self._teeth, self._chatter, self._envelope, self._path):
            m.reset()
        if self._overload is not None:
            self._overload.reset()
        self._records: list[ToothRecords] = []
        self._events: list[MonitorEvent] = []
        self._warnings: list[str] = []
        self._last_s = 0.0
        self._last_t = math.nan
        self.last_teeth: ToothRecords | None = None

    def process(self, chunk: MonitorInput) -> list[MonitorEvent]:
        """Consume one chunk; return the events it completed, in order of detection.

        Parameters
        ----------
        chunk : MonitorInput

        Returns
        -------
        list of MonitorEvent

        Raises
        ------
        ValueError
            If the reference's program starts elsewhere than this part.
        """
        if len(chunk) == 0:
            return []
        first = not self._path.started
        path = self._path.process(chunk.table_position)
        if first and self.reference is not None:
            self.reference.check(self.info, self._path.profile(), complete=False)
        teeth, rows = self._teeth.process(chunk.time, chunk.force, chunk.valid,
                                          chunk.table_position)  # fmt: skip
        events = _tooth_events(rows, self.delay)
        for event, _ in self._chatter.process(chunk.time, chunk.force, chunk.valid, path):
            events.append(_delayed(event, self.delay))
        if self._overload is not None:
            events.extend(_delayed(e, self.delay) for e in
                          self._overload.process(chunk.time, chunk.force, chunk.valid,
                                                 chunk.friction_margin))  # fmt: skip
        # path coordinate at each tooth's last sample (it may be the previous chunk's last)
        idx = np.searchsorted(chunk.time, teeth.end, side="right") - 1
        s_end = np.where(idx >= 0, path[np.maximum(idx, 0)], self._last_s)
        events.extend(_delayed(e, self.delay) for e in self._envelope.process(teeth, s_end))
        self._last_s = float(path[-1])
        self._last_t = float(chunk.time[-1])
        self.last_teeth = teeth  # the live view draws the monitors' own tooth windows
        if self.keep_teeth:
            self._records.append(teeth)
        events.sort(key=lambda e: (e.detected_at, e.time, e.kind))
        self._events.extend(events)
        return events

    def finish(self) -> MonitorResult:
        """End the part: close the last path bin, summarise, add the wear trend.

        Returns
        -------
        MonitorResult
            All events of the part (also those returned by :meth:`process`).
        """
        tail = [_delayed(e, self.delay) for e in self._envelope.finish(self._last_t)]
        profile = self._path.profile()
        part = PartSummary(
            self.info.spindle_speed, self.info.flutes, self.config.path_bin,
            self.config.bins_per_tooth, profile, self._envelope.levels(), self._last_t,
            self._chatter.profile(),
        )  # fmt: skip
        if self.reference is not None:
            reasons = self.reference.first.profile.differences(profile)
            if reasons:
                self._warnings.append(
                    "reference is from another program: " + "; ".join(reasons)
                    + " (envelopes and wear not judged)"
                )
            elif self.wear is not None:
                tail.extend(self.wear.add(part, self.delay))
        self._events.extend(tail)
        return MonitorResult(
            events=tuple(self._events),
            teeth=ToothRecords.concatenate(self._records),
            part=part,
            warnings=tuple(self._warnings),
            process=self.info,
        )


def _delayed(event: MonitorEvent, delay: float) -> MonitorEvent:
    return event if delay == 0.0 else replace(event, detected_at=event.detected_at + delay)


def monitor_estimate(
    data: MonitorInput,
    process: ProcessInfo,
    *,
    sample_period: float | None = None,
    config: MonitorConfig = DEFAULT_CONFIG,
    reference: TeachIn | None = None,
    wear: WearTrend | None = None,
    delay: float = 0.0,
    check_speed: bool = True,
    keep_teeth: bool = True,
) -> MonitorResult:
    """Monitor one recorded part (the batch call: one chunk).

    Parameters
    ----------
    data : MonitorInput
        The whole part (:func:`monitor_input`).
    process : ProcessInfo
    sample_period : float, optional
        [s]; default from the time stamps.
    config, reference, wear, delay, keep_teeth
        As for :class:`ToolMonitor`.
    check_speed : bool
        Compare the spindle speed with the force spectrum first (a warning above 2 %).

    Returns
    -------
    MonitorResult

    Raises
    ------
    ValueError
        If the reference is from another program (spindle speed, flutes, path start,
        length or reversals differ), naming the difference.
    """
    if sample_period is None:
        if len(data) < 2:
            raise ValueError("at least two samples are needed to know the sample period")
        sample_period = float(np.median(np.diff(data.time)))
    warnings = []
    check = None
    if check_speed:
        try:
            check = check_spindle_speed(data.force, data.valid, sample_period, process)
        except ValueError as exc:
            warnings.append(f"spindle speed not checked: {exc}")
        else:
            if check.warning:
                warnings.append(check.warning)
    if reference is not None:
        tracker = PathTracker()
        tracker.process(data.table_position)
        reference.check(process, tracker.profile())
    monitor = ToolMonitor(process, sample_period, config=config, reference=reference,
                          wear=wear, delay=delay, keep_teeth=keep_teeth)  # fmt: skip
    monitor.process(data)
    result = monitor.finish()
    teeth = result.teeth
    if keep_teeth and len(teeth) and not np.any(teeth.flags & FLAG_ENGAGED):
        warnings.append(
            f"breakage and chipping not judged: none of the {len(teeth)} teeth looked like"
            " engaged cutting (an air cut, or an estimate too noisy per tooth: the monitors"
            " were designed on the kalman estimate)"
        )
    return MonitorResult(result.events, result.teeth, result.part,
                         tuple(warnings) + result.warnings, process, check)  # fmt: skip
