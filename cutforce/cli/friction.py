"""``cutforce friction``: idling runs of the cutting trajectory → friction map (.parquet).

Usage::

    cutforce friction IDLE... --machine M.toml --stage STAGE.toml [--discard 2]
        [--method medob] [--no-lag-compensation] [--resample hold|linear] -o FRICTION.parquet

The runs are read with the machine file's ``[signals]`` mapping, each as a stream (read again
for each pass, so memory does not grow with a run); the library behind it is
:func:`cutforce.estimation.build_friction_map`. The map is written atomically.
"""

from __future__ import annotations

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
    fail_on_error,
    fmt,
    machine_option,
    method_option,
    resample_option,
    stage_option,
    stderr,
)
from cutforce.estimation.design import DISCARD_RUNS

if TYPE_CHECKING:
    from cutforce.friction import FrictionMap

__all__ = ["friction", "repeatability_table"]


def _parquet_suffix(ctx: click.Context, param: click.Parameter, value: Path) -> Path:
    if value.suffix.lower() != ".parquet":
        raise click.BadParameter(f"{value}: a friction map is a .parquet file")
    return value


def _mm(span: Sequence[float] | None) -> str:
    return "-" if span is None else f"{span[0] * 1e3:.2f}–{span[1] * 1e3:.2f}"


def repeatability_table(fmap: FrictionMap, title: str = "") -> Table:
    """Tabulate a friction map's runs: feed, positions, deviation from the mean.

    Parameters
    ----------
    fmap : FrictionMap
        A map built by :func:`cutforce.estimation.build_friction_map` (its provenance
        names the inputs and each run's feed motion).
    title : str
        Table title.

    Returns
    -------
    rich.table.Table
        One row per run: run, file, feed [mm/s], positions at feed [mm] per direction,
        deviation [N] (RMS over bins of run curve − map), kept or discarded.
    """
    inputs, motions = fmap.provenance.inputs, fmap.provenance.motions
    kept = [d for r, d in zip(fmap.runs, fmap.per_run_deviation, strict=True)
            if r not in fmap.discarded]
    lag = fmap.lag_compensation
    mean_kept = float(sum(kept) / len(kept)) if kept else math.nan
    table = Table(
        title=escape(title) or None,
        caption=(
            f"method {fmap.method}, lag compensation {'on' if lag else 'off'}, first"
            f" {len(fmap.discarded)} run(s) discarded (warm-up); "
            f"+x {_mm(fmap.coverage(1))} mm, −x {_mm(fmap.coverage(-1))} mm, "
            f"bins {fmap.bin_width * 1e6:.4g} µm. Feed: median of the smoothed table speed"
            " above half its 99th percentile (0.05 % histogram bins); deviation: RMS over"
            f" bins of (run − mean of the kept runs); kept runs {fmt(mean_kept, '.3g')} N"
            " on average (paper: 3.9–4.3 N)"
        ),
    )
    for name, justify in (("run", "right"), ("file", "left"), ("feed [mm/s]", "right"),
                          ("+x at feed [mm]", "right"), ("−x at feed [mm]", "right"),
                          ("deviation [N]", "right"), ("", "left")):
        table.add_column(name, justify=justify, overflow="fold")  # type: ignore[arg-type]
    for i, (run, deviation) in enumerate(zip(fmap.runs, fmap.per_run_deviation, strict=True)):
        motion = motions[i] if i < len(motions) else None
        feed = math.nan if motion is None else motion.feed_speed
        ranges = {} if motion is None else motion.ranges
        table.add_row(
            str(run), escape(inputs[i]) if i < len(inputs) else "",
            fmt(feed * 1e3), _mm(ranges.get(1)), _mm(ranges.get(-1)),
            fmt(float(deviation), ".3g"),
            "discarded" if run in fmap.discarded else "kept",
        )
    return table


@click.command("friction")
@click.argument("idle", nargs=-1, required=True, type=click.Path(path_type=Path))
@machine_option()
@stage_option()
@click.option("--discard", type=click.IntRange(min=0), default=DISCARD_RUNS, show_default=True,
              help="Leading (warm-up) runs left out of the mean.")
@method_option("Observer the map is made for; estimate with the same.")
@click.option("--no-lag-compensation", "no_lag", is_flag=True,
              help="Make the map for estimates without phase-lag compensation.")
@resample_option()
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              callback=_parquet_suffix, help="Friction map to write (.parquet).")
def friction(
    idle: tuple[Path, ...],
    machine_path: Path,
    stage_path: Path,
    discard: int,
    method: str,
    no_lag: bool,
    resample: str | None,
    output: Path,
) -> None:
    """Build the friction map from IDLE runs of the cutting trajectory (no cutting).

    Give the runs in the order they were made (the first --discard ones warm the machine
    up). They must repeat one trajectory: the same directions, overlapping positions and
    feed speeds within 20 %. Prints each run's deviation from the mean (repeatability).
    """
    from cutforce.estimation import EstimatorSettings, TraceFile, build_friction_map
    from cutforce.friction import save_friction
    from cutforce.identification.stage_file import load_stage
    from cutforce.machine import load_machine

    with fail_on_error():
        machine = load_machine(machine_path)
        stage = load_stage(stage_path, machine, method)
        if not output.parent.is_dir():
            raise FileNotFoundError(f"{output}: directory {str(output.parent)!r} does not exist")
        runs = [TraceFile(path, machine, reference=False, resample=resample) for path in idle]
        settings = EstimatorSettings.for_machine(machine, method, not no_lag)
        with TraceProgress(stderr(), "friction: reading idle runs") as progress:
            fmap = build_friction_map(runs, stage, settings, discard=discard,
                                      stage_label=str(stage_path), progress=progress)
        path = save_friction(fmap, output)
        Console().print(repeatability_table(fmap, f"friction map {path}"))
