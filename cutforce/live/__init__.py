"""The live view: the estimated force, its spectrum and the monitors' alarms while the machine cuts.

One process, one asyncio loop (:mod:`~cutforce.live.runner`): a source
(:mod:`~cutforce.live.sources`: a replayed file, UDP or MQTT frames of
:mod:`~cutforce.live.frames`) → the streaming estimator
(:class:`cutforce.estimation.StreamingEstimator`) → the monitors
(:mod:`~cutforce.live.monitors`: :mod:`cutforce.monitoring` behind the plug-in) → the page
(:mod:`~cutforce.live.view`, :mod:`~cutforce.live.server`, the files in ``static/``), the
``--events`` file (:mod:`~cutforce.live.outputs`), the archive (:mod:`~cutforce.live.archive`)
and MQTT (:mod:`~cutforce.live.mqtt`); the chain itself is :mod:`~cutforce.live.pipeline`.
docs/live.md describes the frame, the page's protocol and why this stack.
"""

from cutforce.live.archive import Archive, ArchiveContents, latest_run, read_archive
from cutforce.live.frames import Block, Frame, FrameError, FrameJoiner, decode_frame, encode_frame
from cutforce.live.monitors import LiveToolMonitor, monitor_kinds, tool_monitors
from cutforce.live.pipeline import LivePipeline, Monitor, MonitorFactory
from cutforce.live.runner import DEFAULT_PORT, LiveRun, LiveSettings
from cutforce.live.sources import SourceSpec, parse_source
from cutforce.live.view import LiveView

__all__ = [
    "DEFAULT_PORT",
    "Archive",
    "ArchiveContents",
    "Block",
    "Frame",
    "FrameError",
    "FrameJoiner",
    "LivePipeline",
    "LiveRun",
    "LiveSettings",
    "LiveToolMonitor",
    "LiveView",
    "Monitor",
    "MonitorFactory",
    "SourceSpec",
    "decode_frame",
    "encode_frame",
    "latest_run",
    "monitor_kinds",
    "parse_source",
    "read_archive",
    "tool_monitors",
]
