"""From the force estimate to decisions: breakage, chipping, chatter, overload, air cut, wear.

Monitors are a streaming library layer above the observers: they take what an estimator
gives (time, force, validity) and the table position, chunk by chunk, and report
:class:`MonitorEvent` objects — the same from a file and from a live stream::

    from cutforce.monitoring import ProcessInfo, monitor_estimate, monitor_input, write_events

    result = monitor_estimate(monitor_input(trace, estimate), ProcessInfo(7000, 2),
                              delay=estimate.delay)
    write_events("events.jsonl", result.events)

From files (a trace estimated here, or an estimate file): :func:`read_monitor_input`.

Teach-in: monitor good parts without a reference, learn ``TeachIn([r.part for r in good])``
and pass it as ``reference=`` to monitor later parts (envelopes, air cut, wear trend).
"""

from cutforce.monitoring.chatter import ChatterMonitor
from cutforce.monitoring.config import DEFAULT_CONFIG, MonitorConfig, ProcessInfo
from cutforce.monitoring.envelope import EnvelopeMonitor, PartSummary, TeachIn, WearTrend
from cutforce.monitoring.events import (
    EVENT_KINDS,
    SEVERITIES,
    MonitorEvent,
    read_events,
    write_events,
)
from cutforce.monitoring.inputs import MonitorFile, is_estimate_file, read_monitor_input
from cutforce.monitoring.overload import OverloadMonitor
from cutforce.monitoring.path import PathProfile, PathTracker
from cutforce.monitoring.spindle import (
    SpindleCheck,
    SpindleEstimate,
    check_spindle_speed,
    find_tooth_pass,
)
from cutforce.monitoring.stream import (
    MonitorInput,
    MonitorResult,
    ToolMonitor,
    monitor_estimate,
    monitor_input,
)
from cutforce.monitoring.teeth import ToothMonitor, ToothRecords

__all__ = [
    "DEFAULT_CONFIG",
    "EVENT_KINDS",
    "SEVERITIES",
    "ChatterMonitor",
    "EnvelopeMonitor",
    "MonitorConfig",
    "MonitorEvent",
    "MonitorFile",
    "MonitorInput",
    "MonitorResult",
    "OverloadMonitor",
    "PartSummary",
    "PathProfile",
    "PathTracker",
    "ProcessInfo",
    "SpindleCheck",
    "SpindleEstimate",
    "TeachIn",
    "ToolMonitor",
    "ToothMonitor",
    "ToothRecords",
    "WearTrend",
    "check_spindle_speed",
    "find_tooth_pass",
    "is_estimate_file",
    "monitor_estimate",
    "monitor_input",
    "read_events",
    "read_monitor_input",
    "write_events",
]
