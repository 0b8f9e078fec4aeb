"""``cutforce simulate``: a test on a preset stage of the virtual machine, written as a trace.

The classic tests (``sweep``, ``idle``, ``cut``, ``sine-load``) and the process scenarios of
:mod:`cutforce.simulation.scenarios` (tool events, wear, chatter and the legitimate changes a
monitor must not alarm on), whose parameters are given with ``--event-time``, ``--flute``,
``--chip-size`` or ``--param NAME=VALUE``. What happened (event times, chatter onset,
contact windows) is in the trace's metadata (``meta.extra``), never in a logged column.
"""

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
from cutforce.simulation.scenarios import PROCESS_SCENARIOS, scenario_parameters
from cutforce.trace import UNITS, Trace

__all__ = ["parse_scenario_params", "simulate", "trace_summary_table"]


def _parameter_help() -> str:
    """One clause per process scenario: its parameters (SI units, module doc of scenarios)."""
    parts = []
    for name in PROCESS_SCENARIOS:
        names = [k for k in scenario_parameters(name) if k not in ("duration", "depth")]
        parts.append(f"{name}: {', '.join(names) if names else '-'}")
    return "; ".join(parts)


def _value(text: str) -> int | float | str:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_scenario_params(pairs: tuple[str, ...]) -> dict[str, Any]:
    """Parse ``--param NAME=VALUE`` pairs (numbers as int or float, else text).

    Parameters
    ----------
    pairs : tuple of str
        ``"name=value"`` each.

    Returns
    -------
    dict

    Raises
    ------
    click.BadParameter
        If a pair has no ``=`` or no name.
    """
    out: dict[str, Any] = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        if not sep or not name.strip() or not text.strip():
            raise click.BadParameter(f"{pair!r} is not NAME=VALUE", param_hint="'--param'")
        out[name.strip().replace("-", "_")] = _value(text.strip())
    return out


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
@click.option("--scenario", required=True,
              type=click.Choice(simulation.SCENARIOS + PROCESS_SCENARIOS),
              help="Test to simulate: sweep, idle, cut, sine-load, or a process scenario (a"
              " cut through the process model; see --param).")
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
@click.option("--event-time", type=click.FloatRange(min=0.0), metavar="SECONDS",
              help="breakage, chipping: when the flute breaks or chips [s, on the trace's"
              " clock] (default: the middle of full engagement).")
@click.option("--flute", type=click.IntRange(min=0),
              help="breakage, chipping: which flute (0-based, default 0).")
@click.option("--chip-size", type=click.FloatRange(min=0.0, min_open=True), metavar="MM",
              help="chipping: radius loss of the flute [mm] (default: a third of the feed per"
              " tooth).")
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE",
              help="A process scenario's parameter, SI units, repeatable: "
              + _parameter_help()
              + ". Every process scenario also takes depth [m]; --duration is the"
              " full-engagement time.")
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
    event_time: float | None,
    flute: int | None,
    chip_size: float | None,
    params: tuple[str, ...],
    output: Path,
) -> None:
    """Simulate a test on a preset stage and write the trace.

    Options left out take the simulator's defaults. A process scenario's events (when a
    flute broke or chipped, by how much) and its chatter truth are written to the trace's
    metadata (Parquet), not to its columns.
    """
    scenario_params = parse_scenario_params(params)
    named = {"time": event_time, "flute": flute,
             "radius_loss": None if chip_size is None else chip_size * 1e-3}
    scenario_params.update({k: v for k, v in named.items() if v is not None})
    if scenario_params and scenario not in PROCESS_SCENARIOS:
        given = ", ".join(sorted(scenario_params))
        raise click.UsageError(f"scenario {scenario!r} takes no scenario parameters ({given});"
                               f" they are for {', '.join(PROCESS_SCENARIOS)}")
    options: dict[str, Any] = {
        "spindle_speed": spindle_speed,
        "duration": duration,
        "run": run_index,
        "seed": seed,
        "sine_frequency": sine_frequency,
    }
    options = {key: value for key, value in options.items() if value is not None}
    if scenario_params:
        options["scenario_params"] = scenario_params
    with fail_on_error():
        cfg = simulation.load_preset(preset)
        with TraceProgress(stderr(), f"simulating {scenario}") as progress:
            trace = simulation.simulate(cfg, scenario, progress=progress, **options)
        path = save_trace(trace, output)
        Console().print(trace_summary_table(load_trace(path), path))
