"""The tool monitors of :mod:`cutforce.monitoring` as the live pipeline's monitor plug-in.

The pipeline hands every monitor a :class:`~cutforce.monitoring.MonitorInput` (estimate
time stamps, force, validity, table position at those time stamps) and calls ``reset`` at a
break of the stream's continuity. :class:`LiveToolMonitor` passes each chunk to one
:class:`~cutforce.monitoring.ToolMonitor`
(breakage, chipping, chatter, overload, path, and with a reference the envelopes and air
cut), so a live stream is judged exactly as a file is: the events of
``cutforce monitor`` on the same samples, chunk by chunk.

A reference of another program is refused as ``cutforce monitor`` refuses it: the spindle
speed and flutes before the run (:meth:`~cutforce.monitoring.TeachIn.check`, in the factory),
the path's start at the first chunk of each part — :meth:`LiveToolMonitor.process` raises the
ValueError (the pipeline shows it as ``last_monitor_error``) and judges the rest of that part
without the reference (breakage, chipping, chatter, overload go on; no envelope of another
program). A break of the stream starts a new part, checked again. The wear trend is judged
at the end of a part, which a live stream does not mark: it stays with ``cutforce monitor``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cutforce.live.pipeline import Monitor, MonitorFactory
from cutforce.monitoring import (
    DEFAULT_CONFIG,
    MonitorConfig,
    MonitorEvent,
    MonitorInput,
    ProcessInfo,
    TeachIn,
    ToolMonitor,
)

__all__ = ["LiveToolMonitor", "monitor_kinds", "tool_monitors"]

_FIRST_PART_KINDS = ("breakage", "chipping", "chatter")
_REFERENCE_KINDS = ("air_cut", "envelope")


class LiveToolMonitor:
    """One :class:`~cutforce.monitoring.ToolMonitor` fed by the live pipeline.

    Parameters
    ----------
    monitor : ToolMonitor
        Made with the stream's sample period and the estimator's delay.
    fallback : ToolMonitor, optional
        The same without the reference: judges a part whose path the reference refused.

    Attributes
    ----------
    active : ToolMonitor
        The monitor judging the current part (``monitor``, or ``fallback`` after a refusal).
    """

    def __init__(self, monitor: ToolMonitor, fallback: ToolMonitor | None = None) -> None:
        self.monitor = monitor
        self.fallback = fallback
        self.active = monitor

    def process(self, chunk: MonitorInput) -> list[MonitorEvent]:
        """Judge one chunk; return the events it completed (in order of detection).

        Raises
        ------
        ValueError
            If the reference's program starts elsewhere than this part (at its first chunk;
            the fallback has taken that chunk, its events are dropped with the refusal).
        """
        try:
            return self.active.process(chunk)
        except ValueError:
            if self.fallback is None or self.active is self.fallback:
                raise
            self.active = self.fallback
            self.active.reset()
            self.active.process(chunk)  # keeps the part's state continuous
            raise

    def tooth_peaks(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Return the teeth the last chunk completed: (flute, peak [N]), oldest first.

        The monitors place the windows on the force itself and number the flutes, so the
        page's per-tooth bars (:meth:`cutforce.live.view.LiveView.add_teeth`) carry the same
        flute numbers as the alarms.
        """
        teeth = self.active.last_teeth
        if teeth is None or len(teeth) == 0:
            return None
        return teeth.flute, teeth.peak

    def reset(self) -> None:
        """Start over after a break of the stream (a new part for the monitors)."""
        self.monitor.reset()
        if self.fallback is not None:
            self.fallback.reset()
        self.active = self.monitor


def tool_monitors(
    process: ProcessInfo,
    config: MonitorConfig = DEFAULT_CONFIG,
    reference: TeachIn | None = None,
) -> MonitorFactory:
    """Return the factory of a live run's tool monitor.

    Parameters
    ----------
    process : ProcessInfo
        Spindle speed, flutes and the optional force limit (overload).
    config : MonitorConfig
        Detector settings.
    reference : TeachIn, optional
        Good parts of this program (envelopes, air cut), e.g.
        :meth:`TeachIn.load <cutforce.monitoring.TeachIn.load>` of a file written by
        ``cutforce monitor --save-reference``.

    Returns
    -------
    MonitorFactory
        ``factory(sample_period, delay)`` → one :class:`LiveToolMonitor`; the pipeline calls
        it at the first estimated block.

    Raises
    ------
    ValueError
        If the reference is of another spindle speed or flute count.
    """
    if reference is not None:
        reference.check(process)

    def factory(sample_period: float, delay: float) -> Sequence[Monitor]:
        def made(ref: TeachIn | None) -> ToolMonitor:
            return ToolMonitor(process, sample_period, config=config, reference=ref,
                               delay=delay, keep_teeth=False)  # fmt: skip

        if reference is None:
            return [LiveToolMonitor(made(None))]
        return [LiveToolMonitor(made(reference), fallback=made(None))]

    return factory


def monitor_kinds(process: ProcessInfo, reference: TeachIn | None = None) -> tuple[str, ...]:
    """Return the event kinds the tool monitors of :func:`tool_monitors` can raise.

    Parameters
    ----------
    process : ProcessInfo
        ``overload`` only with a force limit.
    reference : TeachIn, optional
        ``air_cut`` and ``envelope`` only with a reference (no ``wear``: the stream marks
        no part ends).

    Returns
    -------
    tuple of str
        In the page's order.
    """
    return (_FIRST_PART_KINDS + (("overload",) if process.force_limit else ())
            + (_REFERENCE_KINDS if reference is not None else ()))  # fmt: skip
