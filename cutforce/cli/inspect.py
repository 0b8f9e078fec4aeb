"""``cutforce inspect FILE [--machine M.toml]``: what a trace file holds, as rich tables.

Prints the channels (name, unit, source column, min, max), then the detected format, sample
count, sample period, duration and gaps. Gaps are reported, not refused; every other check of
:mod:`cutforce.io.validate` applies, so a bad file gives one ``error: ...`` line and exit 1.
"""

from __future__ import annotations

from pathlib import Path

import click
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cutforce.cli.common import fail_on_error
from cutforce.io.mapping import ReadResult, load_signal_mapping
from cutforce.io.readers import read_file
from cutforce.io.validate import format_duration
from cutforce.trace import UNITS

__all__ = ["channel_table", "inspect_command", "summary_table"]

_MAX_GAPS_SHOWN = 10


def channel_table(result: ReadResult) -> Table:
    """Tabulate the channels of a read trace.

    Parameters
    ----------
    result : ReadResult
        From :func:`cutforce.io.readers.read_file`.

    Returns
    -------
    rich.table.Table
        Rows ``channel, unit, column, min, max`` (SI units; ``column`` is the file's column,
        with the unit the file states in brackets).
    """
    table = Table(title=escape(str(result.trace.meta.source or "")))
    table.add_column("channel")
    table.add_column("unit")
    table.add_column("column")
    table.add_column("min", justify="right")
    table.add_column("max", justify="right")
    for name, values in result.trace.channels().items():
        column = result.columns.get(name, name)
        if name in result.units:
            column += f" [{result.units[name]}]"
        low, high = (f"{values.min():.6g}", f"{values.max():.6g}") if len(values) else ("-", "-")
        table.add_row(name, UNITS[name], escape(column), low, high)
    return table


def summary_table(result: ReadResult) -> Table:
    """Tabulate format, samples, sample period, duration and gaps of a read trace.

    Parameters
    ----------
    result : ReadResult
        From :func:`cutforce.io.readers.read_file`.

    Returns
    -------
    rich.table.Table
        Two columns, ``property`` and ``value``; the first gaps follow, one row each.
    """
    trace = result.trace
    period = result.time_base.sample_period
    gaps = result.time_base.gaps
    table = Table(show_header=False)
    table.add_column("property")
    table.add_column("value")
    table.add_row("format", result.format)
    table.add_row("samples", str(len(trace)))
    table.add_row("sample period", f"{format_duration(period)} ({1.0 / period:.6g} Hz)")
    table.add_row("duration", f"{trace.duration:.6g} s")
    missing = sum(g.missing for g in gaps)
    table.add_row("gaps", f"{len(gaps)} ({missing} samples missing)" if gaps else "none")
    for gap in gaps[:_MAX_GAPS_SHOWN]:
        hole = format_duration(gap.duration)
        table.add_row("", f"before {gap.row}: {gap.missing} missing ({hole})")
    if len(gaps) > _MAX_GAPS_SHOWN:
        table.add_row("", f"... and {len(gaps) - _MAX_GAPS_SHOWN} more")
    return table


@click.command("inspect")
@click.argument("file", type=click.Path(dir_okay=True, path_type=Path))
@click.option(
    "--machine",
    "machine",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Machine file whose [signals] table maps the file's columns to channels.",
)
def inspect_command(file: Path, machine: Path | None) -> None:
    """Show the channels, sample period, duration and gaps of a trace FILE.

    FILE may be a cutforce trace (.parquet, .csv), a generic CSV export, a TwinCAT Scope CSV,
    a SINUMERIK trace XML or a TDMS file. Columns are mapped to channels by the machine file's
    [signals] table; without --machine they must be named canonically.
    """
    with fail_on_error():
        mapping = load_signal_mapping(machine) if machine is not None else None
        result = read_file(file, mapping, allow_gaps=True)
        console = Console()
        console.print(channel_table(result))
        console.print(summary_table(result))
