"""``cutforce study bandwidth|spindle-sweep|monitoring|robustness``: a study as tables or JSON.

``--json`` prints one JSON array with one object per case, one case per line (method and
frequency, or spindle speed, method and lag setting, plus the figures; for ``monitoring``
one monitored part with its events and the truth it is scored against); ``robustness``
prints one JSON object with ``cases``, ``members`` and ``summary``. Otherwise a rich table
(``monitoring``: the markdown tables of
:func:`~cutforce.studies.monitoring_score.format_report`) goes to stdout. Progress goes to
stderr.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import click
import numpy as np
from rich import box
from rich.console import Console
from rich.table import Table

from cutforce.cli.common import (
    TraceProgress,
    dump_json,
    dump_records,
    fail_on_error,
    numbers_option,
    stderr,
)
from cutforce.estimation import SpindleSweepResult
from cutforce.studies import (
    DEFAULT_SPINDLE_SPEEDS,
    BandwidthResult,
    bandwidth_study,
    default_frequencies,
    identified_stage,
    resolve_preset,
    spindle_sweep_study,
)

if TYPE_CHECKING:
    from cutforce.studies.robustness import RobustnessResult

__all__ = ["bandwidth_table", "robustness_summary", "robustness_tables", "spindle_sweep_table",
           "study"]


def _cell(db: float, deg: float) -> str:
    return f"{db:+.2f} dB {deg:+.1f}°"


def bandwidth_table(result: BandwidthResult) -> Table:
    """Tabulate a bandwidth study: per frequency, response and deviation of each method.

    Parameters
    ----------
    result : BandwidthResult
        Study result.

    Returns
    -------
    rich.table.Table
    """
    table = Table(
        title=f"estimation bandwidth, preset {result.preset} ({result.sine_amplitude:g} N sine)",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
        caption=(
            f"observer LPF (g/(s+g))^{result.design.order}, g = {result.design.cutoff:g} Hz;"
            f" lag compensation {'on' if result.lag_compensation else 'off'};"
            + (
                " table held still;"
                if result.spindle_speed is None
                else f" load during the {result.spindle_speed:g} min^-1 feed, friction"
                " compensated from idling runs;"
            )
            + f" stage: {result.stage_source};"
            " cells: amplitude in dB, phase in degrees;"
            f" deviation = response / design response; {result.elapsed:.1f} s"
        ),
    )
    table.add_column("f [Hz]", justify="right")
    first = result.for_method(result.methods[0])
    table.add_column("design", justify="right")
    for m in result.methods:
        table.add_column(m, justify="right")
        table.add_column(f"{m} deviation", justify="right")
    per_method = {m: result.for_method(m) for m in result.methods}
    for i, rec in enumerate(first):
        row = [
            f"{rec.frequency:.4g}",
            _cell(20 * math.log10(rec.design_amplitude_ratio), rec.design_phase),
        ]
        for m in result.methods:
            r = per_method[m][i]
            row.append(_cell(r.amplitude_db, r.phase))
            row.append(_cell(r.deviation_db, r.deviation_phase))
        table.add_row(*row)
    return table


def spindle_sweep_table(result: SpindleSweepResult) -> Table:
    """Tabulate a spindle sweep: error std per speed × method, "without → with" lag comp.

    One column per estimator keeps four estimators within an 80-column terminal. The
    reference spread is shown as MEDOB (the paper's estimator) filters it, when it is in
    the study.

    Parameters
    ----------
    result : SpindleSweepResult
        Study result.

    Returns
    -------
    rich.table.Table
    """
    duration = "preset default" if result.cut_duration is None else f"{result.cut_duration:g} s"
    shown = "medob" if "medob" in result.methods else result.methods[-1]
    table = Table(
        title=f"estimation error std [N], preset {result.preset} (cf. paper Fig. 19)",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
        padding=(0, 1),
        collapse_padding=True,
        caption=(
            "cells: without → with phase-lag compensation; bold: the smallest with it."
            " Error: estimate − dynamometer, both through the 400 Hz 8th-order zero-phase"
            " low-pass"
            + (" (the dynamometer also through the observer's own)" if result.match_lpf else "")
            + ", over the full-engagement window. ref: std of the dynamometer force (as"
            f" {shown} filters it); friction repeatability: see --json or the report;"
            f" cut duration {duration}; seed {result.seed}; observer LPF"
            f" g = {result.design.cutoff:g} Hz, order {result.design.order}; friction bins"
            f" {result.design.bin_width * 1e6:g} um; {result.elapsed:.1f} s"
        ),
    )
    table.add_column("n\n1/min", justify="right", no_wrap=True)
    table.add_column("f_tp\nHz", justify="right", no_wrap=True)
    for method in result.methods:
        table.add_column(f"{method}\nraw → lag", justify="right", no_wrap=True)
    table.add_column("ref\nN", justify="right", no_wrap=True)
    for speed in result.spindle_speeds:
        lagged = {m: result.error(speed, m, True) for m in result.methods}
        best = min(lagged.values())
        record = result.record(speed, shown, True)
        row = [f"{speed:g}", f"{record.tooth_pass_frequency:.4g}"]
        for m in result.methods:
            cell = f"{result.error(speed, m, False):.2f} → {lagged[m]:.2f}"
            row.append(f"[bold]{cell}[/]" if lagged[m] == best else cell)
        row.append(f"{record.reference_std:.2f}")
        table.add_row(*row)
    return table


def preset_option(default: str) -> Any:
    """Return the ``--preset NAME|FILE`` option of a study, with its default preset."""
    return click.option("--preset", default=default, show_default=True,
                        help="Simulator preset name or TOML file.")


STAGE_OPTION = click.option(
    "--stage",
    "stage_source",
    type=click.Choice(["identified", "nominal"]),
    default="identified",
    show_default=True,
    help="Estimator parameters: identified from a simulated sweep as cutforce identify does"
    " (model chosen by validation), or the preset's nominal (data-sheet) values.",
)


@click.group("study")
def study() -> None:
    """Run an end-to-end study on the virtual stage (paper Figs. 4 and 19, stage family)."""


@study.command("bandwidth")
@preset_option("ideal")
@click.option(
    "--frequencies",
    callback=numbers_option("frequency"),
    help="Load frequencies [Hz], comma-separated (default: 25 log-spaced, 10-1000).",
)
@click.option(
    "--seed",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Random seed of the simulated runs.",
)
@click.option(
    "--spindle-speed",
    type=click.FloatRange(min=0.0, min_open=True),
    help="Apply the load during the feed of this spindle speed's cutting trajectory"
    " [min^-1], friction compensated from idling runs (default: table held still).",
)
@STAGE_OPTION
@click.option("--json", "as_json", is_flag=True, help="Print one JSON record per case.")
def bandwidth_command(
    preset: str,
    frequencies: list[float] | None,
    seed: int,
    spindle_speed: float | None,
    stage_source: str,
    as_json: bool,
) -> None:
    """Amplitude and phase of DOB, MEDOB and Kalman under a sinusoidal load (paper Fig. 4)."""
    freqs = default_frequencies() if frequencies is None else frequencies
    with fail_on_error():
        cfg = resolve_preset(preset)
        stage = identified_stage(cfg, seed=seed) if stage_source == "identified" else None
        with TraceProgress(Console(stderr=True), "bandwidth study") as progress:
            result = bandwidth_study(
                cfg,
                freqs,
                stage=stage,
                spindle_speed=spindle_speed,
                seed=seed,
                progress=progress,
            )
        if as_json:
            click.echo(dump_records(result.to_records()))
        else:
            Console().print(bandwidth_table(result))


@study.command("spindle-sweep")
@preset_option("paper2016")
@click.option(
    "--speeds",
    callback=numbers_option("spindle speed"),
    help="Spindle speeds [min^-1], comma-separated "
    f"(default: {','.join(f'{s:g}' for s in DEFAULT_SPINDLE_SPEEDS)}).",
)
@click.option(
    "--duration",
    type=click.FloatRange(min=0.0, min_open=True),
    help="Full-engagement time per run [s] (default: the preset's).",
)
@click.option(
    "--seed",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Base random seed (each run derives its own).",
)
@STAGE_OPTION
@click.option(
    "--no-lpf-matching",
    "strict",
    is_flag=True,
    help="Score against the dynamometer through the 400 Hz comparison filter only (the"
    " paper's literal procedure); by default the reference also passes the observer's own"
    " low-pass, so the score is the error against the estimator's design response.",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON record per case.")
def spindle_sweep_command(
    preset: str,
    speeds: list[float] | None,
    duration: float | None,
    seed: int,
    stage_source: str,
    strict: bool,
    as_json: bool,
) -> None:
    """Error std of thrust, DOB, MEDOB and Kalman over spindle speed (paper Figs. 12-19)."""
    with fail_on_error():
        cfg = resolve_preset(preset)
        stage = identified_stage(cfg, seed=seed) if stage_source == "identified" else None
        with TraceProgress(Console(stderr=True), "spindle sweep") as progress:
            result = spindle_sweep_study(
                cfg,
                DEFAULT_SPINDLE_SPEEDS if speeds is None else speeds,
                stage=stage,
                cut_duration=duration,
                seed=seed,
                progress=progress,
                match_lpf=not strict,
            )
        if as_json:
            click.echo(dump_records(result.to_records()))
        else:
            Console().print(spindle_sweep_table(result))


def robustness_summary(result: RobustnessResult) -> dict[str, Any]:
    """Return the study's summary: ratio distributions, coverage, targets, failures.

    Parameters
    ----------
    result : RobustnessResult
        Study result.

    Returns
    -------
    dict
        ``ratio`` (per method: min, q10, median, q90, max of identified/reference),
        ``error_median`` (per method and side [N]), ``coverage_2sigma`` (per lumped quantity
        and ``all``), ``coverage_2sigma_determined``
        (:meth:`~cutforce.studies.robustness.RobustnessResult.determined_coverage`),
        ``fallbacks`` (Kalman cases that ran MEDOB), ``targets``
        (:meth:`~cutforce.studies.robustness.RobustnessResult.targets`), ``failures``,
        ``members``, ``elapsed`` [s].
    """
    methods = sorted({r.method for r in result.records})
    return {
        "members": len(result.members),
        "cases": len(result.records),
        "seed": result.seed,
        "cut_duration": result.cut_duration,
        "fractional_delay": result.fractional_delay,
        "ratio": {m: result.ratio_distribution(m) for m in methods},
        "error_median": {m: {w: float(np.median(result.errors(m, w)))
                             for w in ("identified", "reference")} for m in methods},
        "coverage_2sigma": result.coverage(),
        "coverage_2sigma_determined": result.determined_coverage(),
        "fallbacks": sum(1 for r in result.records
                         if r.method == "kalman" and r.estimator != "kalman"),
        "targets": result.targets(),
        "failures": list(result.failures),
        "elapsed": result.elapsed,
    }


def robustness_tables(result: RobustnessResult) -> list[Table]:
    """Tabulate a robustness study: per member and speed, and the ratio distribution.

    Parameters
    ----------
    result : RobustnessResult
        Study result.

    Returns
    -------
    list of rich.table.Table
        The cases (error std identified / reference per method), then the distribution of
        identified/reference, the 2σ coverage and the targets.
    """
    methods = [m for m in ("medob", "kalman") if any(r.method == m for r in result.records)]
    cases = Table(
        title=f"stage family {result.seed}: error std [N], identified / reference",
        box=box.SIMPLE_HEAD, pad_edge=False, padding=(0, 1), collapse_padding=True,
        caption=(
            "reference: the same estimator given the member's true lumped parameters, lag"
            " and dead times (study only); kalman→medob: the Kalman case fell back to MEDOB"
            f"; cut {result.cut_duration:g} s; fractional delay"
            f" {'on' if result.fractional_delay else 'off'}; {result.elapsed:.0f} s"
        ),
    )
    for name in ("member", "f1\nHz", "speed", "f_tp\nHz"):
        cases.add_column(name, justify="right", no_wrap=True)
    for m in methods:
        cases.add_column(f"{m}\nident / ref", justify="right", no_wrap=True)
    by_case: dict[tuple[str, float], dict[str, Any]] = {}
    for r in result.records:
        by_case.setdefault((r.member, r.spindle_speed), {})[r.method] = r
    for (member, _), recs in by_case.items():
        first = next(iter(recs.values()))
        row = [member.removeprefix("family-"), f"{first.first_resonance:.0f}", first.speed_label,
               f"{first.tooth_pass_frequency:.0f}"]
        for m in methods:
            r = recs.get(m)
            if r is None:
                row.append("-")
                continue
            used = "" if r.estimator == r.method else f" ({r.method}→{r.estimator})"
            row.append(f"{r.error_identified:.2f} / {r.error_reference:.2f}{used}")
        cases.add_row(*row)

    summary = robustness_summary(result)
    dist = Table(title="identified / reference", box=box.SIMPLE_HEAD, pad_edge=False)
    for name in ("method", "min", "10 %", "median", "90 %", "max", "median error [N]"):
        dist.add_column(name, justify="right")
    for m in methods:
        q = summary["ratio"][m]
        e = summary["error_median"][m]
        dist.add_row(m, *(f"{q[k]:.2f}" for k in ("min", "q10", "median", "q90", "max")),
                     f"{e['identified']:.2f} / {e['reference']:.2f}")

    t = summary["targets"]
    cov = summary["coverage_2sigma"]
    det = summary["coverage_2sigma_determined"]
    targets = Table(title="targets (issue 11)", box=box.SIMPLE_HEAD, pad_edge=False)
    for name in ("target", "measured", "met"):
        targets.add_column(name)
    rows = [
        ("MEDOB median identified/reference ≤ 1.2", f"{t['medob_ratio_median']:.2f}",
         t["medob_median_met"]),
        ("MEDOB every case ≤ 1.5× (or +0.3 N where ref < 0.6 N)",
         f"{100 * t['medob_cases_within']:.0f} % of cases; max ratio {t['medob_ratio_max']:.2f}",
         t["medob_worst_met"]),
        ("Kalman never worse than MEDOB by > 0.2 N",
         f"max {t['kalman_minus_medob_max']:+.2f} N", t["kalman_never_worse_met"]),
        ("Kalman better than MEDOB in the median",
         f"{summary['error_median'].get('kalman', {}).get('identified', math.nan):.2f} vs"
         f" {summary['error_median']['medob']['identified']:.2f} N",
         t["kalman_better_median_met"]),
        ("true lumped value within 2σ for ≥ 90 %",
         f"{100 * cov['all']:.0f} % ("
         + ", ".join(f"{k} {100 * v:.0f} %" for k, v in cov.items() if k != "all")
         + f"); {100 * det['coverage']:.0f} % of the {det['determined']:.0f} of"
         f" {det['parameters']:.0f} whose σ is at most half the value",
         t["coverage_met"]),
    ]
    for name, measured, met in rows:
        targets.add_row(name, measured, "yes" if met else "[red]no[/]")
    return [cases, dist, targets]


@study.command("robustness")
@click.option("--stages", "n_stages", type=click.IntRange(min=1), default=30, show_default=True,
              help="Members of the stage family (family-<seed>-0 ...).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Family seed, and base seed of every simulated run.")
@click.option("--first", "first_member", type=click.IntRange(min=0), default=0,
              show_default=True, help="Index of the first member.")
@click.option("--duration", type=click.FloatRange(min=0.0, min_open=True),
              help="Full-engagement time per idling run and cut [s] (default 0.4).")
@click.option("--fractional-delay/--whole-samples", default=False, show_default=True,
              help="Dead times as fractional delays (Lagrange) or rounded to whole samples,"
              " in every estimator alike.")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object: cases, members and summary.")
def robustness_command(
    n_stages: int,
    seed: int,
    first_member: int,
    duration: float | None,
    fractional_delay: bool,
    as_json: bool,
) -> None:
    """Rate identified against true-parameter MEDOB and Kalman on a stage family.

    Per member: simulated sweep → identify (model chosen by validation) → five idling runs
    → friction map → the cuts at four spindle speeds (tooth pass below, near, at and above
    the first resonance), each estimator also run with the member's true lumped
    parameters, lag and dead times (the reference, computed here only). Member K reruns
    alone with --stages 1 --first K; its preset is family-SEED-K (cutforce simulate
    --preset family-SEED-K).
    """
    from cutforce.studies.robustness import DEFAULT_CUT_DURATION, robustness_study

    with fail_on_error():
        with TraceProgress(Console(stderr=True), "robustness study") as progress:
            result = robustness_study(
                n_stages, seed, first_member=first_member,
                cut_duration=DEFAULT_CUT_DURATION if duration is None else duration,
                fractional_delay=fractional_delay, progress=progress,
            )
        for failure in result.failures:
            stderr().print(f"warning: member failed: {failure}", soft_wrap=True, markup=False)
        if as_json:
            out = {"cases": result.to_records(),
                   "members": [m.to_dict() for m in result.members],
                   "summary": robustness_summary(result)}
            click.echo(dump_json(out))
        else:
            console = Console()
            for table in robustness_tables(result):
                console.print(table)


@study.command("monitoring")
@preset_option("paper2016")
@click.option(
    "--speeds",
    callback=numbers_option("spindle speed"),
    help="Spindle speeds [min^-1], comma-separated (default: the preset's cutting.spindle_speeds;"
    " paper2016 1000,2000,4000,7000,10000,12000, a stage-family member its four).",
)
@click.option("--method", type=click.Choice(("kalman", "medob", "dob")), default="kalman",
              show_default=True, help="Estimator the monitors are fed by.")
@STAGE_OPTION
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Base random seed (each part derives its own).")
@click.option("--scheduler", metavar="ADDRESS",
              help="Run the programs on this dask scheduler (default: a local cluster).")
@click.option("--serial", is_flag=True, help="Run the programs one after another, without dask.")
@click.option("--quick", is_flag=True,
              help="A reduced run (the preset's highest speed, paper2016 12 000 min^-1; 8 s of"
              " normal cutting, 2 breakages, one chatter part, 3 wear parts, serial): a smoke"
              " test, not the targets.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON record per part.")
def monitoring_command(
    preset: str,
    speeds: list[float] | None,
    method: str,
    stage_source: str,
    seed: int,
    scheduler: str | None,
    serial: bool,
    quick: bool,
    as_json: bool,
) -> None:
    """Measure the tool monitors' targets on the virtual stage, through the user chain.

    Breakage, chipping, the smallest chip, false alarms on normal cutting with the
    legitimate changes, chatter, teach-in and wear (docs/monitoring.md). The stage is
    identified as cutforce identify does (model chosen by validation); the overload limit
    of each program is six times its planned peak force. The full run on paper2016 (six
    speeds, an hour of normal cutting, 777 parts) takes about five minutes on two cores.
    """
    from cutforce.studies.monitoring import monitoring_study
    from cutforce.studies.monitoring_score import format_report

    options: dict = {}
    if quick:
        options = {"normal_seconds": 8.0, "breakage_trials": 2, "chipping_trials": 0,
                   "chip_trials": 0, "chatter_trials": 1, "wear_parts": 3}
        serial = serial or scheduler is None
    if serial and scheduler is not None:
        raise click.UsageError("--serial and --scheduler exclude each other")
    with fail_on_error():
        cfg = resolve_preset(preset)
        if quick and not speeds:
            speeds = [max(cfg.cutting.spindle_speeds)]
        stage = identified_stage(cfg, seed=seed) if stage_source == "identified" else None
        with TraceProgress(Console(stderr=True), "monitoring study") as progress:
            result = monitoring_study(
                cfg, speeds, stage=stage,
                method=method, seed=seed, scheduler=scheduler, serial=serial,
                progress=progress, **options,
            )  # fmt: skip
        if as_json:
            click.echo(dump_records([r.to_dict() for r in result.records]))
        else:
            click.echo(format_report(result))
