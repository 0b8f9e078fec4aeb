"""``cutforce inspect FILE [--machine M.toml] [--resample hold|linear]``: what a trace file holds.

Without ``--machine``: every channel of the file as :func:`cutforce.io.describe_file` finds
it (name, description, unit, type, sample period, samples, range, gaps, the force bandwidth
its period allows, command or actual value), after the file's time source and the reader's
warnings. With ``--machine``: the mapped channels (name, unit, source column, min, max), the
detected format, sample count, sample period, duration and gaps, and notes on the mapping
(the mapped current a command or an actual value, the force bandwidth, resampling). Both
read the file as a stream, in memory that does not grow with it. Gaps are reported, not
refused; every other check of :mod:`cutforce.io.validate` applies, so a bad file gives one
``error: ...`` line and exit 1 (nothing printed on stdout).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import click
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cutforce.cli.common import fail_on_error, resample_option
from cutforce.trace import UNITS

if TYPE_CHECKING:
    from cutforce.io import FileDescription, SignalMapping
    from cutforce.io.timebase import TimeBase

__all__ = [
    "MappedSummary", "channel_table", "describe_tables", "inspect_command", "summary_table",
]  # fmt: skip

_MAX_GAPS_SHOWN = 10
_EXAMPLE_TOOTH_PASS = (10000.0, 2)  # min⁻¹, flutes: the paper's 333 Hz


@dataclass
class MappedSummary:
    """What ``inspect --machine`` shows of a mapped trace, gathered chunk by chunk.

    Parameters
    ----------
    source : str
        The file.
    format : str
        Its detected format.
    columns, units : dict
        Trace channel -> the file's column, and the unit the file states.
    ranges : dict
        Trace channel -> (min, max) in SI units.
    samples : int
        Samples read.
    start, end : float
        First and last time [s] (NaN without samples).
    time_base : TimeBase or None
        Sample period and gaps.
    notes : tuple of str
        :func:`cutforce.io.describe.mapping_notes`.
    """

    source: str
    format: str
    columns: Mapping[str, str] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    samples: int = 0
    start: float = math.nan
    end: float = math.nan
    time_base: TimeBase | None = None
    notes: tuple[str, ...] = ()

    @property
    def duration(self) -> float:
        """Time span [s] (0 without samples)."""
        return self.end - self.start if self.samples else 0.0


def _summarise(path: Path, mapping: SignalMapping, resample: str | None) -> MappedSummary:
    """Read the mapped trace as a stream, keeping only each channel's range."""
    from cutforce.io import open_trace
    from cutforce.io.describe import mapping_notes

    stream = open_trace(path, mapping, allow_gaps=True, resample=resample)
    summary = MappedSummary(str(path), stream.format, dict(stream.columns), dict(stream.units))
    for chunk in stream:
        if not len(chunk):
            continue
        if not summary.samples:
            summary.source = str(chunk.meta.source or path)
            summary.start = float(chunk.time[0])
        summary.samples += len(chunk)
        summary.end = float(chunk.time[-1])
        for name, values in chunk.channels().items():
            low, high = summary.ranges.get(name, (math.inf, -math.inf))
            summary.ranges[name] = (min(low, float(values.min())), max(high, float(values.max())))
    summary.time_base = stream.time_base
    summary.notes = mapping_notes(stream)
    return summary


def channel_table(summary: MappedSummary) -> Table:
    """Tabulate the mapped channels of a trace.

    Parameters
    ----------
    summary : MappedSummary
        From the stream.

    Returns
    -------
    rich.table.Table
        Rows ``channel, unit, column, min, max`` (SI units; ``column`` is the file's column,
        with the unit the file states in brackets).
    """
    table = Table(title=escape(summary.source))
    table.add_column("channel")
    table.add_column("unit")
    table.add_column("column")
    table.add_column("min", justify="right")
    table.add_column("max", justify="right")
    for name in UNITS:
        if name not in summary.columns and name not in summary.ranges:
            continue
        column = summary.columns.get(name, name)
        if name in summary.units:
            column += f" [{summary.units[name]}]"
        span = summary.ranges.get(name)
        low, high = (f"{span[0]:.6g}", f"{span[1]:.6g}") if span else ("-", "-")
        table.add_row(name, UNITS[name], escape(column), low, high)
    return table


def summary_table(summary: MappedSummary) -> Table:
    """Tabulate format, samples, sample period, duration, gaps and notes of a mapped trace.

    Parameters
    ----------
    summary : MappedSummary
        From the stream.

    Returns
    -------
    rich.table.Table
        Two columns, ``property`` and ``value``; the first gaps and the notes follow, one
        row each.
    """
    from cutforce.io.validate import format_duration

    assert summary.time_base is not None
    period = summary.time_base.sample_period
    gaps = summary.time_base.gaps
    table = Table(show_header=False)
    table.add_column("property")
    table.add_column("value")
    table.add_row("format", summary.format)
    table.add_row("samples", str(summary.samples))
    table.add_row("sample period", f"{format_duration(period)} ({1.0 / period:.6g} Hz)")
    table.add_row("duration", f"{summary.duration:.6g} s")
    missing = sum(g.missing for g in gaps)
    table.add_row("gaps", f"{len(gaps)} ({missing} samples missing)" if gaps else "none")
    for gap in gaps[:_MAX_GAPS_SHOWN]:
        hole = format_duration(gap.duration)
        table.add_row("", f"before {gap.row}: {gap.missing} missing ({hole})")
    if len(gaps) > _MAX_GAPS_SHOWN:
        table.add_row("", f"... and {len(gaps) - _MAX_GAPS_SHOWN} more")
    for i, note in enumerate(summary.notes):
        table.add_row("notes" if i == 0 else "", escape(note))
    return table


def _number(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.6g}"


def describe_tables(description: FileDescription) -> tuple[Table, Table]:
    """Tabulate a file described without a machine file: the file, then its channels.

    Parameters
    ----------
    description : FileDescription
        From :func:`cutforce.io.describe_file`.

    Returns
    -------
    (rich.table.Table, rich.table.Table)
        The file's properties (format, time source, samples, file facts, warnings), and one
        row per channel with a caption stating the bandwidth rule and, for a sample period
        that cannot see the paper's 333 Hz tooth pass, what it can.
    """
    from cutforce.io.describe import (
        USABLE_SAMPLES_PER_PERIOD,
        required_sample_period,
        tooth_pass_frequency,
    )
    from cutforce.io.validate import format_duration

    channels = description.channels
    head = Table(show_header=False, title=escape(description.path))
    head.add_column("property")
    head.add_column("value")
    head.add_row("format", description.format)
    head.add_row("time", escape(description.time))
    counts = sorted({c.samples for c in channels})
    head.add_row("channels", str(len(channels)))
    head.add_row("samples", "-" if not counts else str(counts[0]) if len(counts) == 1
                 else f"{counts[0]}–{counts[-1]} (per channel below)")
    for key, value in description.meta.items():
        head.add_row(escape(str(key)), escape(str(value)))
    for i, warning in enumerate(description.warnings):
        head.add_row("warnings" if i == 0 else "", escape(warning))

    table = Table()
    for name, justify in (("channel", "left"), ("description", "left"), ("unit", "left"),
                          ("type", "left"), ("period", "right"), ("samples", "right"),
                          ("min", "right"), ("max", "right"), ("gaps (missing)", "right"),
                          ("usable / Nyquist [Hz]", "right"), ("kind", "left")):
        table.add_column(name, justify=justify, overflow="fold")  # type: ignore[arg-type]
    periods = set()
    for c in channels:
        band = c.bandwidth
        if c.sample_period:
            periods.add(c.sample_period)
        kind = c.kind or "unknown"
        if c.kind_evidence:
            kind += f" ({c.kind_evidence})"
        table.add_row(
            escape(c.name), escape(c.info.description), escape(c.info.unit),
            escape(c.info.data_type),
            format_duration(c.sample_period) if c.sample_period else "-",
            str(c.samples), _number(c.minimum), _number(c.maximum),
            f"{c.gaps} ({c.missing})" if c.sample_period else "-",
            f"{band.usable:.6g} / {band.nyquist:.6g}" if band else "-",
            escape(kind if c.error is None else f"{kind}; not read: {c.error}"),
        )
    speed, flutes = _EXAMPLE_TOOTH_PASS
    tooth = tooth_pass_frequency(speed, flutes)
    caption = [
        f"Force bandwidth: usable to 1/({USABLE_SAMPLES_PER_PERIOD} T) (the twice-differenced"
        " encoders follow within about 3 %), nothing above Nyquist 1/(2 T). A tooth pass of"
        f" f = n z / 60 Hz needs T <= 1/({USABLE_SAMPLES_PER_PERIOD} f):"
        f" {tooth:.0f} Hz ({speed:.0f} min⁻¹, {flutes} flutes) needs"
        f" {format_duration(required_sample_period(tooth))}."
    ]
    for period in sorted(periods, reverse=True):
        usable = 1.0 / (USABLE_SAMPLES_PER_PERIOD * period)
        if usable < tooth:
            caption.append(
                f"Sampled every {format_duration(period)}: cannot see a {tooth:.0f} Hz tooth"
                f" pass; it follows the force to {usable:.4g} Hz (Nyquist {0.5 / period:.4g}"
                f" Hz), a tooth pass up to {usable * 60.0 / flutes:.4g} min⁻¹ with"
                f" {flutes} flutes."
            )
    table.caption = " ".join(caption)
    return head, table


@click.command("inspect")
@click.argument("file", type=click.Path(dir_okay=True, path_type=Path))
@click.option(
    "--machine",
    "machine",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Machine file whose [signals] table maps the file's columns to channels.",
)
@resample_option()
def inspect_command(file: Path, machine: Path | None, resample: str | None) -> None:
    """Show what a trace FILE holds: its channels, sample periods, ranges and gaps.

    FILE may be a cutforce trace (.parquet, .csv), a generic CSV export, a TwinCAT Scope CSV,
    a SINUMERIK trace XML or a TDMS file. Without --machine every channel of the file is
    listed with the force bandwidth its sample period allows; with --machine its [signals]
    table maps columns to channels, and the mapped trace is shown.
    """
    with fail_on_error():
        console = Console()
        if machine is None:
            from cutforce.io import describe_file

            head, table = describe_tables(describe_file(file, resample=resample))
            console.print(head)
            console.print(table)
            return
        from cutforce.io.mapping import load_signal_mapping

        summary = _summarise(file, load_signal_mapping(machine), resample)
        console.print(channel_table(summary))
        console.print(summary_table(summary))
