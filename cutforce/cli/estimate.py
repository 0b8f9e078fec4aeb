"""``cutforce estimate``: CNC exports → force files, one per input (batches on dask).

Usage::

    cutforce estimate TRACE... --machine M.toml --stage STAGE.toml [--friction F.parquet]
        [--method medob|dob|thrust|kalman] [--no-lag-compensation] [--resample hold|linear]
        [--scheduler ADDRESS | --serial] [--format parquet|csv] -o OUT

Traces are read with the machine file's ``[signals]`` mapping and streamed: chunks of the
input through the estimator into the output file, so memory does not grow with the input;
the library behind the command is :mod:`cutforce.estimation` (:func:`run_estimate
<cutforce.estimation.jobs.run_estimate>`; the output layout in
:mod:`cutforce.estimation.estimates`), batches run through :mod:`cutforce.batch`. One
``error: ...`` line per failed input on stderr, naming the file and the column or row.
Nothing is half-written: every file is written to a temporary file and renamed.

Several inputs write one file each into the folder OUT, named
``<input stem>.force.<format>``. If some inputs fail, the others are still estimated and
written (each file complete); the failures are reported and the exit code is 1. An output
left by an earlier run for a failed input is not touched.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import click
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cutforce.cli.common import (
    TraceProgress,
    error_line,
    fail_on_error,
    fmt,
    load_estimator,
    machine_option,
    method_option,
    resample_option,
    stage_option,
    stderr,
    warn,
)

if TYPE_CHECKING:
    from cutforce.estimation import EstimateSummary

__all__ = ["estimate", "estimate_table"]

_FORMATS = ("parquet", "csv")


def estimate_table(summaries: Sequence[EstimateSummary], caption: str = "") -> Table:
    """Tabulate estimate summaries: samples, valid share, force mean/peak, error std, output.

    Parameters
    ----------
    summaries : sequence of EstimateSummary
        One per input.
    caption : str
        Table caption.

    Returns
    -------
    rich.table.Table
    """
    table = Table(caption=caption or None)
    for name, justify in (("input", "left"), ("samples", "right"), ("valid", "right"),
                          ("mean [N]", "right"), ("peak |F| [N]", "right"),
                          ("error std [N]", "right"), ("output", "left")):
        table.add_column(name, justify=justify, overflow="fold")  # type: ignore[arg-type]
    for s in summaries:
        share = 100.0 * s.valid / s.samples if s.samples else math.nan
        table.add_row(
            escape(s.source), str(s.samples), f"{fmt(share, '.1f')} %",
            fmt(s.force_mean, ".4g"), fmt(s.force_peak, ".4g"),
            fmt(s.error_std, ".3g") if s.has_reference else "no reference",
            escape(s.output),
        )
    return table


@click.command("estimate")
@click.argument("traces", nargs=-1, required=True, type=click.Path(path_type=Path))
@machine_option()
@stage_option()
@click.option("--friction", "friction_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Friction map written by cutforce friction (same --method and lag setting).")
@method_option("Observer.")
@click.option("--no-lag-compensation", "no_lag", is_flag=True,
              help="Use the signals as logged (no current-response filter, no dead-time"
              " alignment).")
@resample_option()
@click.option("--scheduler", metavar="ADDRESS",
              help="Run the inputs on this dask scheduler (tcp://host:8786); its workers must"
              " see the same files.")
@click.option("--serial", is_flag=True, help="Run the inputs one after another, without dask.")
@click.option("--format", "fmt", type=click.Choice(_FORMATS), default="parquet",
              show_default=True, help="Format of the files written into a folder OUT.")
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path),
              help="A .csv or .parquet file for one input; a folder (created) for several.")
def estimate(
    traces: tuple[Path, ...],
    machine_path: Path,
    stage_path: Path,
    friction_path: Path | None,
    method: str,
    no_lag: bool,
    resample: str | None,
    scheduler: str | None,
    serial: bool,
    fmt: str,
    output: Path,
) -> None:
    """Estimate the cutting force of each TRACE and write it with its time stamps.

    Output columns: time [s] (when the force acted, the estimator's delay removed), force
    [N], force_measured [N] (if the trace has a reference), valid (bool), friction_margin
    [N] (how far the friction subtracted may be off where the direction of motion is in
    doubt, 0 elsewhere). Several TRACEs
    write OUT/<stem>.force.<format>, as tasks on a local dask cluster (one worker process
    per core), on --scheduler, or with --serial one after another: the results are
    identical. A failing TRACE is reported (exit code 1); the others are still written.
    """
    from cutforce import estimation
    from cutforce.batch import map_tasks
    from cutforce.evaluation import SCORE_MARGIN

    if serial and scheduler is not None:
        raise click.UsageError("--serial and --scheduler exclude each other")
    if len(traces) > 1 and output.suffix.lower() in estimation.OUTPUT_SUFFIXES \
            and not output.is_dir():
        raise click.BadParameter(f"{output}: {len(traces)} inputs need a folder, not a file"
                                 " name", param_hint="'-o' / '--output'")
    console, err = Console(), stderr()
    with fail_on_error():
        files = load_estimator(machine_path, stage_path, friction_path, method, err,
                               lag_compensation=not no_lag)  # fmt: skip
        machine, stage, settings, fmap = files.machine, files.stage, files.settings, files.friction
        outputs, folder = estimation.output_paths(list(traces), output, fmt)
        if folder:
            output.mkdir(exist_ok=True)
        elif not output.parent.is_dir():
            raise FileNotFoundError(f"{output}: directory {str(output.parent)!r} does not exist")
        provenance = {"stage": str(stage_path), "friction": str(friction_path or ""),
                      "machine": str(machine_path), "lag_compensation": not no_lag}
        # workers of another cluster may run elsewhere: give them absolute paths
        where = (lambda p: p.absolute()) if scheduler else (lambda p: p)
        jobs = [
            estimation.EstimateJob(where(src), where(dst), machine, stage, settings, fmap,
                                   provenance, resample)
            for src, dst in zip(traces, outputs, strict=True)
        ]
        with TraceProgress(err, f"estimating ({method})") as progress:
            results = map_tasks(estimation.run_estimate, jobs, scheduler, serial=serial,
                                return_exceptions=True, progress=progress)

    done, failed = [], []
    for source, target, result in zip(traces, outputs, results, strict=True):
        if isinstance(result, estimation.EstimateSummary):
            for message in result.warnings:
                warn(err, message)
            done.append(_as_given(result, source, target))
        elif isinstance(result, ValueError | OSError) or type(result).__name__ == "KilledWorker":
            failed.append((source, result))
        else:
            raise result
    if done:
        lag = "on" if not no_lag else "off"
        caption = (
            f"method {method}, lag compensation {lag}, friction "
            f"{friction_path or 'none'}. Mean and peak over valid samples; error std:"
            " estimate − reference, both through the 400 Hz 8th-order zero-phase low-pass"
            " (the reference also through the observer's LPF), over the longest valid"
            f" stretch less {SCORE_MARGIN * 1e3:g} ms at each end."
        )
        console.print(estimate_table(done, caption))
    for source, exc in failed:
        message = " ".join(str(exc).split()) or type(exc).__name__
        if str(source) not in message and source.name not in message:
            message = f"{source}: {message}"
        err.print(error_line(ValueError(message)), soft_wrap=True)
    if failed:
        raise click.exceptions.Exit(1)


def _as_given(summary: EstimateSummary, source: Path, target: Path) -> EstimateSummary:
    """Return the summary with the file names as the user gave them (not absolute)."""
    return dataclasses.replace(summary, source=str(source), output=str(target))
