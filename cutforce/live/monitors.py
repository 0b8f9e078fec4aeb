"""The tool monitors of :mod:`cutforce.monitoring` as the live pipeline's monitor plug-in.

The pipeline hands every monitor a :class:`~cutforce.live.pipeline.MonitorChunk` (estimate
time stamps, force, validity, table position at those time stamps) and calls ``reset`` at a
break of the stream's continuity. :class:`LiveToolMonitor` turns each chunk into a
:class:`~cutforce.monitoring.MonitorInput` for one :class:`~cutforce.monitoring.ToolMonitor`
(breakage, chipping, chatter, overload, path, and with a reference the envelopes, air cut
and wear trend), so a live stream is judged exactly as a file is: the events of
``cutforce monitor`` on the same samples, chunk by chunk.
"""

from __future__ import annotations

from collections.abc import Sequence

from cutforce.live.pipeline import Monitor, MonitorChunk, MonitorFactory
from cutforce.monitoring import (
    DEFAULT_CONFIG,
    MonitorConfig,
    MonitorEvent,
    MonitorInput,
    ProcessInfo,
    TeachIn,
    ToolMonitor,
)

__all__ = ["LiveToolMonitor", "tool_monitors"]


class LiveToolMonitor:
    """One :class:`~cutforce.monitoring.ToolMonitor` fed by the live pipeline.

    Parameters
    ----------
    monitor : ToolMonitor
        Made with the stream's sample period and the estimator's delay.
    """

    def __init__(self, monitor: ToolMonitor) -> None:
        self.monitor = monitor

    def process(self, chunk: MonitorChunk) -> list[MonitorEvent]:
        """Judge one chunk; return the events it completed (in order of detection)."""
        return self.monitor.process(MonitorInput(chunk.time, chunk.force, chunk.valid,
                                                 chunk.table_position))  # fmt: skip

    def reset(self) -> None:
        """Start over after a break of the stream (a new part for the monitors)."""
        self.monitor.reset()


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
        Good parts of this program (envelopes, air cut, wear trend).

    Returns
    -------
    MonitorFactory
        ``factory(sample_period, delay)`` → one :class:`LiveToolMonitor`; the pipeline calls
        it at the first estimated block.
    """

    def factory(sample_period: float, delay: float) -> Sequence[Monitor]:
        monitor = ToolMonitor(process, sample_period, config=config, reference=reference,
                              delay=delay, keep_teeth=False)  # fmt: skip
        return [LiveToolMonitor(monitor)]

    return factory
