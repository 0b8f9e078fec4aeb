"""``cutforce demo``: the paper's whole study on the virtual stage, with every file kept."""

from __future__ import annotations

from pathlib import Path

import click
from rich.console import Console

from cutforce import demo
from cutforce.cli.common import TraceProgress, command_line, fail_on_error, stderr
from cutforce.cli.study import spindle_sweep_table
from cutforce.estimation import SpindleSweepResult

__all__ = ["demo_command"]


@click.command("demo")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("cutforce-demo"),
    show_default=True,
    help="Directory for the demo's files.",
)
@click.option("--quick", is_flag=True, help="Two spindle speeds and 0.2 s cuts (a smoke test).")
@click.option("--seed", type=click.IntRange(min=0), default=demo.DEMO_SEED, show_default=True,
              help="Base random seed (each run derives its own).")
@click.option("--scheduler", metavar="ADDRESS",
              help="Run the spindle speeds on a dask cluster: 'local' starts one, or the"
              " address of a running scheduler (tcp://host:8786); default: one after"
              " another in this process.")
@click.pass_context
def demo_command(
    ctx: click.Context, out_dir: Path, quick: bool, seed: int, scheduler: str | None
) -> None:
    """Run the paper's study on the virtual stage paper2016 end to end.

    Identification from a sweep, friction maps from five idling runs per feed rate, cutting
    tests at 1000-12000 min^-1 estimated by thrust, DOB, MEDOB (and Kalman) with and
    without phase-lag compensation; writes the traces, machine and stage files, friction
    maps, errors.json and report.html into --out, prints the error table and the commands
    to rerun the steps on the files (and on your own machine).
    """
    console = Console()

    def show(item: str | SpindleSweepResult) -> None:
        if isinstance(item, SpindleSweepResult):
            console.print(spindle_sweep_table(item))
        else:
            console.print(item, markup=False, highlight=False)

    with fail_on_error():
        result = demo.run_demo(
            out_dir,
            quick=quick,
            seed=seed,
            scheduler=scheduler,
            progress=lambda what: TraceProgress(stderr(), f"demo: {what}"),
            command=command_line(ctx),
            log=show,
        )
    speed = result.sweep_result.spindle_speeds[-1]
    for line in demo.next_commands(out_dir, speed, result.flutes):
        if line.endswith(":"):  # a heading
            console.print(line, style="bold", markup=False, highlight=False, soft_wrap=True)
        else:
            console.print(line, markup=False, highlight=False, soft_wrap=True)
    console.print(f"total {result.timings['total']:.1f} s", highlight=False)
