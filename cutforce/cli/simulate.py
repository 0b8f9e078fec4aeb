"""``cutforce simulate``: a test on a preset stage of the virtual machine, written as a trace."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cutforce import simulation
from cutforce.cli.common import TraceProgress, check_trace_suffix, fail_on_error, stderr
from cutforce.io import load_trace, save_trace
from cutforce.trace import UNITS, Trace

__all__ = ["simulate", "trace_summary_table"]


def trace_summary_table(trace: Trace, path: Path | str | None = None) -> Table:
    """Tabulate a trace: sample count, duration, sample period and each channel's range.

    Parameters
    ----------
    trace : Trace
        The trace to describe.
    path : path-like, optional
        File name for the table title.

    Returns
    -------
    rich.table.Table
        Rows ``channel, unit, min, max``; the caption gives samples, duration and period.
    """
    period = trace.sample_period
    table = Table(
        title=escape(str(path)) if path is not None else None,
        caption=(
            f"{len(trace)} samples, duration {trace.duration:.6g} s, "
            f"sample period {period:.6g} s ({1.0 / period:.6g} Hz)"
        ),
    )
    table.add_column("channel")
    table.add_column("unit")
    table.add_column("min", justify="right")
    table.add_column("max", justify="right")
    for name, values in trace.channels().items():
        if len(values):
            low, high = f"{values.min():.6g}", f"{values.max():.6g}"
        else:
            low = high = "-"
        table.add_row(name, UNITS[name], low, high)
    return table


@click.command("simulate")
@click.option(
    "--preset", required=True, help="Simulator preset name (e.g. paper2016) or a TOML file."
)
@click.option("--scenario", required=True, type=click.Choice(simulation.SCENARIOS),
              help="Test to simulate.")
@click.option("--spindle-speed", type=click.FloatRange(min=0.0), help="Spindle speed [min^-1].")
@click.option(
    "--duration", type=click.FloatRange(min=0.0, min_open=True), help="Trace duration [s]."
)
@click.option(
    "--run", "run_index", type=click.IntRange(min=1), help="Run index in a series (1-based)."
)
@click.option("--seed", type=click.IntRange(min=0), help="Random seed.")
@click.option(
    "--sine-frequency",
    type=click.FloatRange(min=0.0, min_open=True),
    help="Load frequency [Hz] of the sine-load scenario.",
)
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    callback=check_trace_suffix,
    help="Trace file to write (.parquet or .csv).",
)
def simulate(
    preset: str,
    scenario: str,
    spindle_speed: float | None,
    duration: float | None,
    run_index: int | None,
    seed: int | None,
    sine_frequency: float | None,
    output: Path,
) -> None:
    """Simulate a test on a preset stage and write the trace.

    Options left out take the simulator's defaults.
    """
    options: dict[str, Any] = {
        "spindle_speed": spindle_speed,
        "duration": duration,
        "run": run_index,
        "seed": seed,
        "sine_frequency": sine_frequency,
    }
    options = {key: value for key, value in options.items() if value is not None}
    with fail_on_error():
        cfg = simulation.load_preset(preset)
        with TraceProgress(stderr(), f"simulating {scenario}") as progress:
            trace = simulation.simulate(cfg, scenario, progress=progress, **options)
        path = save_trace(trace, output)
        Console().print(trace_summary_table(load_trace(path), path))
