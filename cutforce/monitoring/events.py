"""What the monitors report: :class:`MonitorEvent`, and JSON lines to keep them in.

An event says *what* happened (``kind``), *when it happened in the cut* (``time``, on the
input's clock: the estimate's time stamps, i.e. when the force acted), *when the monitor knew*
(``detected_at``, on the same clock, when the last sample it needed had been logged: the
estimator's delay included), how bad it is (``severity``) and the evidence (``value`` against
``threshold``, with a short ``detail`` text and a few named figures in ``data``).

Kinds: ``breakage``, ``chipping``, ``chatter``, ``overload``, ``air_cut``, ``envelope``,
``wear``. Severities: ``alarm`` (stop the spindle), ``warning`` (look at the tool or the
process), ``info``.
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from cutforce.io.atomic import atomic_write

__all__ = [
    "EVENT_KINDS",
    "SEVERITIES",
    "MonitorEvent",
    "read_events",
    "write_events",
]

EventKind = Literal["breakage", "chipping", "chatter", "overload", "air_cut", "envelope", "wear"]
Severity = Literal["alarm", "warning", "info"]
EVENT_KINDS: tuple[str, ...] = (
    "breakage", "chipping", "chatter", "overload", "air_cut", "envelope", "wear",
)  # fmt: skip
SEVERITIES: tuple[str, ...] = ("alarm", "warning", "info")


@dataclass(frozen=True)
class MonitorEvent:
    """One finding of a monitor.

    Parameters
    ----------
    time : float
        When it happened in the cut [s, input clock].
    kind : str
        One of :data:`EVENT_KINDS`.
    severity : str
        One of :data:`SEVERITIES`.
    value : float
        The monitored quantity at the decision (its unit is in ``data["unit"]``).
    threshold : float
        The limit it crossed (same unit).
    detail : str
        One line for the operator.
    detected_at : float
        When the monitor had the evidence [s, input clock]: the time stamp of the last
        sample it used plus the estimator's delay.
    data : dict
        Further named figures (e.g. ``flute``, ``frequency`` [Hz], ``unit``); JSON values.
    """

    time: float
    kind: EventKind
    severity: Severity
    value: float
    threshold: float
    detail: str
    detected_at: float
    data: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"unknown event kind {self.kind!r}; expected one of {EVENT_KINDS}")
        if self.severity not in SEVERITIES:
            raise ValueError(f"unknown severity {self.severity!r}; expected one of {SEVERITIES}")

    @property
    def latency(self) -> float:
        """``detected_at − time`` [s]."""
        return self.detected_at - self.time

    def to_dict(self) -> dict[str, Any]:
        """Return the event as a JSON-serialisable dictionary (non-finite numbers as None)."""
        out = asdict(self)
        for key in ("time", "value", "threshold", "detected_at"):
            v = float(out[key])
            out[key] = v if math.isfinite(v) else None
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MonitorEvent:
        """Build an event from :meth:`to_dict` output (None back to NaN)."""

        def num(key: str) -> float:
            v = data.get(key)
            return math.nan if v is None else float(v)

        return cls(
            time=num("time"),
            kind=data["kind"],
            severity=data["severity"],
            value=num("value"),
            threshold=num("threshold"),
            detail=str(data.get("detail", "")),
            detected_at=num("detected_at"),
            data=dict(data.get("data", {})),
        )


def write_events(path: str | os.PathLike[str], events: Iterable[MonitorEvent]) -> Path:
    """Write events as JSON lines, one object per line, atomically.

    Parameters
    ----------
    path : path-like
        Target file (its directory must exist); replaced as a whole or not at all.
    events : iterable of MonitorEvent

    Returns
    -------
    Path
    """
    buffer = io.StringIO()
    for event in events:
        buffer.write(json.dumps(event.to_dict(), ensure_ascii=False, allow_nan=False))
        buffer.write("\n")
    text = buffer.getvalue().encode("utf-8")
    return atomic_write(path, lambda fh: fh.write(text))


def read_events(path: str | os.PathLike[str]) -> list[MonitorEvent]:
    """Read a JSON-lines event file written by :func:`write_events`.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    list of MonitorEvent

    Raises
    ------
    ValueError
        A line that is not an event (the message names the file and the line).
    """
    out = []
    with open(path, encoding="utf-8") as fh:
        for number, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            try:
                out.append(MonitorEvent.from_dict(json.loads(line)))
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"{path}: line {number}: not a monitor event ({exc})") from None
    return out
