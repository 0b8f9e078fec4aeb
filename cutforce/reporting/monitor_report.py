"""The report of ``cutforce monitor``: per file, the force with its events and the envelope.

One self-contained HTML page (:mod:`cutforce.reporting.html`: figures as embedded PNG, no
script). Per monitored file: the estimated force over time with every event marked where
it happened (red: alarm, orange: warning), the event table, and — when the parts were
monitored against a teach-in reference — the part's cutting level along the path inside
the taught band.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from cutforce.io.atomic import atomic_write_text
from cutforce.monitoring import MonitorEvent, MonitorResult, TeachIn
from cutforce.reporting.figures import _figure, _png
from cutforce.reporting.html import figure, page, paragraph, section, table

__all__ = ["MonitoredFile", "envelope_png", "force_png", "render_monitor_report",
           "write_monitor_report"]

_SEVERITY_COLOR = {"alarm": "tab:red", "warning": "tab:orange", "info": "tab:gray"}
_PLOT_POINTS = 4000  # min/max pairs per figure: no peak is lost, the PNG stays small


@dataclass(frozen=True)
class MonitoredFile:
    """One file of a ``cutforce monitor`` run, for the report.

    Parameters
    ----------
    name : str
        The file as the user gave it.
    role : {"reference", "part"}
        Taught (first-part mode) or monitored against the reference.
    time : ndarray, shape (n,)
        Estimate time stamps [s].
    force : ndarray, shape (n,)
        Estimated force [N].
    valid : ndarray of bool, shape (n,)
    result : MonitorResult
    warnings : tuple of str
        What the user was warned about for this file.
    """

    name: str
    role: str
    time: NDArray = field(repr=False)
    force: NDArray = field(repr=False)
    valid: NDArray = field(repr=False)
    result: MonitorResult
    warnings: tuple[str, ...] = ()


def _envelope_of_points(t: NDArray, f: NDArray, points: int) -> tuple[NDArray, NDArray]:
    """Min and max per bucket of samples (a plot of it shows every peak)."""
    if t.size <= 2 * points:
        return t, f
    edges = np.linspace(0, t.size, points + 1).astype(np.int64)
    lo = np.minimum.reduceat(f, edges[:-1])
    hi = np.maximum.reduceat(f, edges[:-1])
    tt = t[edges[:-1]]
    return np.repeat(tt, 2), np.column_stack([lo, hi]).ravel()


def force_png(item: MonitoredFile) -> bytes:
    """Return the force over time with the events marked (PNG).

    Parameters
    ----------
    item : MonitoredFile

    Returns
    -------
    bytes
        PNG image.
    """
    fig = _figure(10.0, 3.4)
    ax = fig.add_subplot(1, 1, 1)
    valid = item.valid
    t, f = _envelope_of_points(item.time[valid], item.force[valid], _PLOT_POINTS)
    ax.plot(t, f, lw=0.5, color="tab:blue", label="estimated force (valid samples)")
    seen: set[str] = set()
    for e in item.result.events:
        if not math.isfinite(e.time):
            continue
        color = _SEVERITY_COLOR.get(e.severity, "tab:gray")
        label = e.severity if e.severity not in seen else None
        seen.add(e.severity)
        ax.axvline(e.time, color=color, lw=1.0, ls="--", label=label)
        ax.annotate(e.kind, (e.time, 1.0), xycoords=("data", "axes fraction"), rotation=90,
                    va="top", ha="right", fontsize=7, color=color)  # fmt: skip
    ax.set_xlabel("time [s]")
    ax.set_ylabel("force [N]")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    return _png(fig)


def envelope_png(item: MonitoredFile, reference: TeachIn) -> bytes:
    """Return the part's cutting level along the path inside the taught band (PNG).

    Parameters
    ----------
    item : MonitoredFile
        A part monitored against ``reference``.
    reference : TeachIn

    Returns
    -------
    bytes
        PNG image.
    """
    fig = _figure(10.0, 3.0)
    ax = fig.add_subplot(1, 1, 1)
    lo, hi = reference.band()
    step = reference.first.path_bin * 1e3
    x_ref = np.arange(lo.size) * step
    ax.fill_between(x_ref, lo, hi, step="post", color="tab:green", alpha=0.25,
                    label=f"taught band ({reference.parts} good parts)")  # fmt: skip
    ax.step(x_ref, reference.mean, where="post", color="tab:green", lw=0.8, label="reference")
    level = item.result.part.level
    ax.step(np.arange(level.size) * step, level, where="post", color="tab:blue", lw=1.0,
            label="this part")  # fmt: skip
    for e in item.result.events:
        if "path" in e.data and e.data["path"] is not None:
            ax.axvline(float(e.data["path"]) * 1e3, color=_SEVERITY_COLOR.get(e.severity),
                       lw=1.0, ls="--")  # fmt: skip
    ax.set_xlabel("path travelled [mm]")
    ax.set_ylabel("cutting level [N]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    return _png(fig)


def _event_rows(events: Sequence[MonitorEvent]) -> list[list[str]]:
    def num(v: float, spec: str) -> str:
        return format(v, spec) if math.isfinite(v) else "-"

    return [[num(e.time, ".4f"), e.kind, e.severity, num(e.value, ".4g"),
             num(e.threshold, ".4g"), num(e.latency * 1e3, ".1f"), e.detail]
            for e in events]  # fmt: skip


def render_monitor_report(
    files: Sequence[MonitoredFile],
    reference: TeachIn | None = None,
    *,
    title: str = "cutforce monitor",
    command: str = "",
) -> str:
    """Return the monitor report as one self-contained HTML page.

    Parameters
    ----------
    files : sequence of MonitoredFile
        References first, then the monitored parts (the order of the run).
    reference : TeachIn, optional
        The reference the parts were monitored against (adds the envelope figure).
    title : str
    command : str
        The command line, shown under the title.

    Returns
    -------
    str
    """
    sections = []
    for k, item in enumerate(files, start=1):
        body = [paragraph(f"{item.role}; spindle speed {item.result.process.spindle_speed:g}"
                          f" min^-1, {item.result.process.flutes} flutes;"
                          f" {len(item.result.events)} events.")]  # fmt: skip
        body += [paragraph(f"warning: {w}", "note") for w in item.warnings]
        body.append(figure(force_png(item), f"force of {item.name}",
                           "Estimated force (min/max per pixel column) with the events at"
                           " the time they happened in the cut."))  # fmt: skip
        if reference is not None and item.role == "part":
            body.append(figure(envelope_png(item, reference), f"envelope of {item.name}",
                               "Cutting level per path bin against the taught band."))
        if item.result.events:
            body.append(table(
                ["time [s]", "kind", "severity", "value", "threshold", "latency [ms]",
                 "detail"], _event_rows(item.result.events), numeric=(0, 3, 4, 5),
                caption="value and threshold in the unit of data.unit of the events file;"
                " latency: detection after the event, the estimator's delay included."))
        else:
            body.append(paragraph("No events."))
        sections.append((f"file-{k}", item.name, section(f"file-{k}", item.name, body)))
    return page(title, command or "tool monitoring", sections)


def write_monitor_report(
    path: str | os.PathLike[str],
    files: Sequence[MonitoredFile],
    reference: TeachIn | None = None,
    *,
    command: str = "",
) -> Path:
    """Write :func:`render_monitor_report` to ``path`` atomically.

    Parameters
    ----------
    path : path-like
        The HTML file (its directory must exist).
    files, reference, command
        As for :func:`render_monitor_report`.

    Returns
    -------
    Path
    """
    return atomic_write_text(path, render_monitor_report(files, reference, command=command))
