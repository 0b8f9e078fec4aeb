"""``cutforce report``: an HTML report from the files a user has.

Usage::

    cutforce report [CUT]... --machine M.toml --stage STAGE.toml [--sweep SWEEP]
        [--friction MAP_OR_FOLDER]... [--method thrust,dob,medob,kalman] [--lag both|on|off]
        [--window START,END] [--spindle-speed N] [--flutes Z] [--title TEXT] -o REPORT.html

One ``error: ...`` line on stderr naming the file when the report cannot be made. The
report is written atomically: nothing is left behind when a step fails.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import click
from rich import box
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cutforce.cli.common import (
    TraceProgress,
    command_line,
    fail_on_error,
    machine_option,
    stage_option,
    stderr,
)
from cutforce.estimation import (
    DEFAULT_DESIGN,
    CutComparison,
    EstimatorSettings,
    FrictionChoice,
    check_friction,
    compare_cut,
    feed_motion,
    read_trace,
    select_friction,
)
from cutforce.friction import FrictionMap, load_friction_maps
from cutforce.identification import DEFAULT_COHERENCE_THRESHOLD, FitResult, identify
from cutforce.identification.stage_file import StageFile, read_stage_file
from cutforce.machine import Machine, load_machine
from cutforce.methods import METHODS
from cutforce.reporting import Provenance, display_maps, sweep_from, write_report
from cutforce.stage import StageParameters

__all__ = ["error_table", "report_command"]

_LAGS = {"both": (False, True), "on": (True,), "off": (False,)}


def _methods(ctx: click.Context, param: click.Parameter, value: str | None) -> Any:
    if value is None:
        return None
    names = [m for m in (t.strip() for t in value.replace(" ", ",").split(",")) if m]
    known = tuple(METHODS)
    bad = [m for m in names if m not in known]
    if bad or not names:
        raise click.BadParameter(f"unknown method(s) {', '.join(bad) or '(none)'}; choose from"
                                 f" {', '.join(known)}")
    return tuple(dict.fromkeys(names))


def _window(ctx: click.Context, param: click.Parameter, value: str | None) -> Any:
    if value is None:
        return None
    parts = [p for p in value.replace(" ", ",").split(",") if p]
    try:
        start, end = (float(p) for p in parts)
    except ValueError:
        raise click.BadParameter(f"expected START,END in seconds, got {value!r}") from None
    if not (math.isfinite(start) and math.isfinite(end) and end > start):
        raise click.BadParameter(f"need START < END, got {value!r}")
    return (start, end)


def _configurations(
    maps: dict[str, FrictionMap], methods: tuple[str, ...] | None, lag: str | None
) -> tuple[tuple[str, ...], tuple[bool, ...]]:
    """Methods and lag settings: as asked, else those the maps were made for, else all."""
    if methods is None:
        found = tuple(dict.fromkeys(fm.method for fm in maps.values()))
        methods = tuple(m for m in METHODS if m in found) if maps else None
        methods = methods or tuple(METHODS)
    if lag is None:
        lags = (tuple(sorted({fm.lag_compensation for fm in maps.values()})) if maps
                else (False, True))
    else:
        lags = _LAGS[lag]
    return methods, lags


def _choices(
    path: Path,
    feed: float | None,
    maps: dict[str, FrictionMap],
    methods: Sequence[str],
    lags: Sequence[bool],
    machine: Machine,
    stages: Mapping[str, StageParameters],
) -> dict[tuple[str, bool], FrictionChoice | None]:
    """Return the friction map of every configuration for one trace (none without maps)."""
    if not maps:
        return {}
    out: dict[tuple[str, bool], FrictionChoice | None] = {}
    for method, lag in itertools.product(methods, lags):
        choice = select_friction(maps, method, lag, feed)
        if choice is None:
            have = "; ".join(
                f"{Path(k).name}: {fm.method}, lag {'on' if fm.lag_compensation else 'off'},"
                f" {_mm(fm.feed_speed)}" for k, fm in maps.items()
            )
            flag = "" if lag else " --no-lag-compensation"
            raise ValueError(
                f"{path}: no friction map for {method} with lag compensation"
                f" {'on' if lag else 'off'} at its feed {_mm(feed)} (maps: {have}); build one"
                f" with cutforce friction --method {method}{flag}, or choose --method/--lag"
            )
        settings = EstimatorSettings.for_machine(machine, method, lag, DEFAULT_DESIGN)
        notes = check_friction(choice.friction, settings, stages[method], choice.label)
        out[(method, lag)] = dataclasses.replace(choice, note="; ".join(notes))
    return out


def _mm(feed: float | None) -> str:
    return "feed unknown" if feed is None else f"{feed * 1e3:.4g} mm/s"


def error_table(cases: Sequence[CutComparison]) -> Table:
    """Rich table: error std [N] per trace × method, one cell per lag setting pair.

    Parameters
    ----------
    cases : sequence of CutComparison
        Scored traces.

    Returns
    -------
    rich.table.Table
        Cells ``raw → lag`` (without → with phase-lag compensation) when both were run.
    """
    lags = tuple(dict.fromkeys(lag for c in cases for lag in c.lag_settings))
    methods = tuple(dict.fromkeys(m for c in cases for m in c.methods))
    table = Table(
        box=box.SIMPLE_HEAD, pad_edge=False, padding=(0, 1), collapse_padding=True,
        title="estimation error std [N]",
        caption="estimate − dynamometer after the 400 Hz comparison filter",
    )
    table.add_column("trace")
    heading = " → ".join("lag" if lag else "raw" for lag in lags)
    for method in methods:
        table.add_column(f"{method}\n{heading}", justify="right", no_wrap=True)
    for case in cases:
        row = [escape(case.label)]
        for method in methods:
            cells = []
            for lag in lags:
                try:
                    err = case.run(method, lag).error_std
                except KeyError:
                    err = None
                cells.append("-" if err is None else f"{err:.2f}")
            row.append(" → ".join(cells))
        table.add_row(*row)
    return table


def _refit(sweep: Path, machine: Machine, stage_file: StageFile) -> FitResult:
    """Identify the sweep again, with the model and settings the stage file records."""
    ident = stage_file.identification
    # a model chosen by validation is chosen again (the file's model is the chosen one,
    # without the lag variant and the sweep's friction the selection fitted with)
    validated = ident.get("selection") == "validation" or "model_reason" in ident
    model = "auto" if validated else str(ident.get("model", "dual"))
    return identify(
        read_trace(sweep, machine), machine, model=model,
        n_masses=int(ident["n_masses"]) if model == "chain" and "n_masses" in ident else None,
        table_index=int(ident.get("table_index", 1)),
        segment_length=ident.get("segment_length"),
        coherence_threshold=float(ident.get("coherence_threshold",
                                            DEFAULT_COHERENCE_THRESHOLD)),
    )


def _differs(a: StageParameters, b: StageParameters) -> list[str]:
    out = []
    for key, va in a.to_dict().items():
        vb = b.to_dict()[key]
        if isinstance(va, float) and isinstance(vb, float) and math.isfinite(va) \
                and not math.isclose(va, vb, rel_tol=1e-6):
            out.append(key)
    return out


@click.command("report")
@click.argument("cuts", nargs=-1, metavar="[CUT]...",
                type=click.Path(dir_okay=False, path_type=Path))
@machine_option()
@stage_option("Stage file written by cutforce identify (what the estimators use).")
@click.option("--sweep", "sweep_path", type=click.Path(dir_okay=False, path_type=Path),
              help="The sweep trace: identified again for the FRF fit figure.")
@click.option("--friction", "friction_paths", multiple=True,
              type=click.Path(path_type=Path),
              help="Friction map (cutforce friction) or a folder of maps; repeatable.")
@click.option("--method", "methods", callback=_methods, metavar="LIST",
              help="Estimators, comma-separated (default: those the maps were made for, or"
                   " all without maps).")
@click.option("--lag", type=click.Choice(sorted(_LAGS)), default=None,
              help="Phase-lag compensation settings [default: those of the maps, or both].")
@click.option("--window", callback=_window, metavar="START,END",
              help="Scoring window [s] on the trace's clock (default: the full-engagement"
                   " window a simulated trace records, else the valid stretch less 25 ms at"
                   " each end).")
@click.option("--spindle-speed", type=click.FloatRange(min=0.0, min_open=True),
              help="Spindle speed [min^-1] of traces that do not record it (tooth-pass marks).")
@click.option("--flutes", type=click.IntRange(min=1), default=2, show_default=True,
              help="Teeth of the tool (tooth-pass frequency = speed/60 · flutes).")
@click.option("--title", default="cutforce report", show_default=True, help="Page title.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Report file to write (.html).")
@click.pass_context
def report_command(
    ctx: click.Context,
    cuts: tuple[Path, ...],
    machine_path: Path,
    stage_path: Path,
    sweep_path: Path | None,
    friction_paths: tuple[Path, ...],
    methods: tuple[str, ...] | None,
    lag: str | None,
    window: tuple[float, float] | None,
    spindle_speed: float | None,
    flutes: int,
    title: str,
    output: Path,
) -> None:
    """Write one self-contained HTML report (figures embedded) from your files.

    \b
    Sections, each only when its input is given:
    - identification (--sweep): measured vs fitted FRFs a_t/F_m and R·α_m/F_m with the
      usable band, modes and fit residuals (the sweep is identified again with the model
      and settings the stage file records);
    - identified parameters (--stage): values with uncertainties, what the estimators use;
    - friction (--friction): per-run curves, the map, discarded runs, per-run deviation;
    - force estimates (CUT...): each trace is estimated with every method and lag setting
      (only its current, motor angle and table position reach the estimators); with a
      reference force (force_measured) each estimate is scored (paper Fig. 19 metric) and
      compared with it in time and frequency, tooth-pass harmonics marked;
    - error over spindle speed: when scored traces at two or more spindle speeds are given;
    - provenance: command, inputs, versions, what the estimators saw.

    \b
    Friction: each estimate uses the map made for its method and lag setting whose feed
    lies within 20 % of the trace's; one that has none is an error. Without --friction,
    friction is not compensated (a warning says so). CUT files are read with the machine
    file's [signals] mapping (any format cutforce inspect reads).

    \b
    Example (files of cutforce demo):
      cutforce report --machine d/machine.toml --stage d/stage.toml --sweep d/sweep.parquet
        --friction d/friction d/traces/cut-*.parquet -o report.html
    """  # noqa: D301 (click's \b marks paragraphs it must not rewrap)
    err = stderr()
    with fail_on_error():
        if not output.parent.is_dir():
            raise FileNotFoundError(f"{output}: directory {str(output.parent)!r} does not exist")
        machine = load_machine(machine_path)
        stage_file = read_stage_file(stage_path, machine)
        stage = stage_file.observer_stage()  # with the identified chain, if any
        maps = load_friction_maps(list(friction_paths))
        use_methods, lags = _configurations(maps, methods, lag)
        # per method: MEDOB takes the file's calibrated parameters, if it has them
        stages = {m: stage_file.observer_stage(m) for m in use_methods}
        notes: list[str] = []
        fit = None
        if sweep_path is not None:
            with TraceProgress(err, "report: identifying the sweep"):
                fit = _refit(sweep_path, machine, stage_file)
            changed = _differs(fit.to_stage(), stage)
            if changed:
                notes.append(f"The sweep {sweep_path} gives other values than the stage file for"
                             f" {', '.join(changed)}: the identification section shows the"
                             " sweep's fit, the estimators used the stage file.")
        cases = []
        with TraceProgress(err, "report: estimating") as progress:
            for k, path in enumerate(cuts, start=1):
                trace = read_trace(path, machine)
                try:
                    feed: float | None = feed_motion(trace).feed_speed
                except ValueError:
                    feed = None
                choices = _choices(path, feed, maps, use_methods, lags, machine, stages)
                try:
                    cases.append(compare_cut(
                        trace, stages, methods=use_methods, lag_settings=lags,
                        friction=choices, machine=machine, design=DEFAULT_DESIGN,
                        window=window, label=path.name, flutes=flutes,
                        spindle_speed=spindle_speed if trace.meta.spindle_speed is None
                        else None,
                    ))
                except ValueError as exc:
                    message = " ".join(str(exc).split())
                    raise ValueError(message if str(path) in message
                                     else f"{path}: {message}") from None
                progress(k / len(cuts))
        if cuts and not maps:
            err.print("[yellow]warning:[/] no --friction map: the estimates include the"
                      " friction force", highlight=False)
        used = {c.friction_label for case in cases for c in case.runs if c.friction_label}
        shown = display_maps({k: v for k, v in maps.items() if k in used} or maps)
        provenance = Provenance(
            command=command_line(ctx),
            inputs={"machine file": str(machine_path), "stage file": str(stage_path),
                    **({"sweep": str(sweep_path)} if sweep_path else {}),
                    **{f"cut {i + 1}": str(p) for i, p in enumerate(cuts)},
                    **{f"friction {i + 1}": str(p) for i, p in enumerate(friction_paths)}},
            stage_source=stage.source, design=DEFAULT_DESIGN,
            facts={"estimators": ", ".join(use_methods),
                   "lag settings": ", ".join("on" if x else "off" for x in lags),
                   "friction maps": f"{len(maps)} read, {len(used)} used" if maps
                   else "none: friction not compensated"},
        )
        path = write_report(
            output, title=title, fit=fit, stage=stage_file, friction=shown or None,
            estimates=cases, sweep_result=sweep_from(cases, machine.name or "your machine"),
            provenance=provenance, notes=notes,
        )
        console = Console()
        if any(c.has_reference for c in cases):
            console.print(error_table([c for c in cases if c.has_reference]))
        console.print(f"report: {escape(str(path))} ({path.stat().st_size / 1e6:.2f} MB)")
