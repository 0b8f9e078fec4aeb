"""``cutforce identify``: sweep trace + machine file → stage file (+ Bode plot) and a verdict.

By default (``--model auto``) the model is chosen by its error on held-out bins of the sweep
(:func:`~cutforce.identification.select.identify_stage`), the lumped values carry their
total uncertainty (statistical and model structure) and the command prints the verdict
(:func:`~cutforce.identification.verdict.verdict`): the residual per octave band, the model
chosen and why, and warnings. ``--model dual`` or ``chain`` fits that model only.

Exit codes follow :mod:`cutforce.cli`: 0 on success, 1 when identification fails (one
``error: ...`` line on stderr), 2 on usage errors.
"""

from __future__ import annotations

import math
from pathlib import Path

import click
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cutforce.cli.common import fail_on_error, numbers_option, resample_option, stderr
from cutforce.estimation import EstimatorSettings, read_trace
from cutforce.estimation.calibration import (
    Calibration,
    calibrate_observer,
    calibration_band,
    choose_observer,
)
from cutforce.identification import DEFAULT_COHERENCE_THRESHOLD, FitResult, save_stage
from cutforce.identification import identify as run_identification
from cutforce.identification.result import unit_of
from cutforce.identification.select import Identification, identify_stage
from cutforce.identification.stage_file import StageFile, read_stage_file, save_identification
from cutforce.identification.uncertainty import LUMPED
from cutforce.identification.verdict import KALMAN_GUESS, Verdict, verdict
from cutforce.machine import Machine, load_machine
from cutforce.models.chain import WORKPIECE_SITES
from cutforce.observers import make_observer
from cutforce.trace import Trace

__all__ = [
    "calibration_line", "identify", "observer_table", "selection_table", "summary_tables",
    "verdict_table",
]  # fmt: skip

# display units at the edge: dead times in ms, everything else SI
_DISPLAY = {"s": ("ms", 1e3)}


def _fmt(value: float, sigma: float, unit: str) -> tuple[str, str, str, str]:
    shown_unit, factor = _DISPLAY.get(unit, (unit, 1.0))
    v, s = value * factor, sigma * factor
    if math.isinf(v):
        return "inf", "-", "", shown_unit
    text = f"{v:.5g}"
    if math.isnan(s):
        return text, "(on bound)", "", shown_unit
    rel = f"{100.0 * s / abs(v):.2g} %" if v != 0 else ""
    return text, f"± {s:.2g}", rel, shown_unit


def summary_tables(result: FitResult, title: str = "") -> list[Table]:
    """Rich tables: parameters ± uncertainty, modes found and fitted, residual per band.

    Parameters
    ----------
    result : FitResult
        The identification.
    title : str
        Title of the parameter table.

    Returns
    -------
    list of rich.table.Table
    """
    frf = result.frf
    params = Table(
        title=escape(title) or None,
        caption=(
            f"{result.model} model, {result.n_masses} masses; usable band"
            f" {frf.band[0]:.4g}–{frf.band[1]:.4g} Hz (coherence ≥ {frf.coherence_threshold:g},"
            f" {frf.n_segments} segments of {frf.segment_length}); one standard deviation"
            " from the fit (statistical only)"
        ),
    )
    for name, justify in (("parameter", "left"), ("value", "right"), ("uncertainty", "right"),
                          ("rel.", "right"), ("unit", "left")):
        params.add_column(name, justify=justify)  # type: ignore[arg-type]
    for key, value in result.parameters.items():
        if key.startswith("mode_"):
            continue  # higher-mode factors are listed with the modes
        params.add_row(key, *_fmt(value, result.uncertainties[key], unit_of(key)))
    params.add_row(
        "rigid_mass (M_t + J_r/R²)",
        *_fmt(result.rigid_mass, result.derived_uncertainties["rigid_mass"], "kg"),
    )

    modes = Table(
        title="modes (R·α_m/F_m)",
        caption="measured: dips/peaks located in the FRF; extra factor: a mode above the"
        " mechanics' own, fitted as a pole/zero factor (not used by the observers)",
    )
    for name in ("mode", "antiresonance [Hz]", "measured", "resonance [Hz]", "measured"):
        modes.add_column(name, justify="right")
    modes.add_column("fitted as", no_wrap=True)
    n_mech = result.n_masses - 1
    ma, mr = result.measured_antiresonances, result.measured_resonances
    pairs = zip(result.antiresonances, result.resonances, strict=True)
    for i, (fa, fr) in enumerate(pairs, start=1):
        sa = result.derived_uncertainties.get(f"antiresonance_{i}", math.nan)
        sr = result.derived_uncertainties.get(f"resonance_{i}", math.nan)
        modes.add_row(
            str(i), f"{fa:.1f} ± {sa:.2g}", f"{ma[i - 1]:.1f}" if i <= ma.size else "-",
            f"{fr:.1f} ± {sr:.2g}", f"{mr[i - 1]:.1f}" if i <= mr.size else "-",
            "mechanics" if i <= n_mech else "extra factor",
        )

    bands = Table(
        title="fit residual (RMS, unweighted)",
        caption=f"coherence-weighted residual RMS {result.residual_rms:.3g}",
    )
    for name in ("band [Hz]", "bins", "a_t/F_m [dB]", "[deg]", "R·α_m/F_m [dB]", "[deg]"):
        bands.add_column(name, justify="right")
    for k, b in enumerate(result.bands):
        label = "all" if k == len(result.bands) - 1 else f"{b.f_low:.4g}–{b.f_high:.4g}"
        bands.add_row(label, str(b.n_bins), f"{b.table_db:.3f}", f"{b.table_deg:.2f}",
                      f"{b.motor_db:.3f}", f"{b.motor_deg:.2f}")
    return [params, modes, bands]


def selection_table(ident: Identification) -> Table:
    """Rich table: the lumped values with statistical, model-structure and total 1σ.

    Parameters
    ----------
    ident : Identification
        From :func:`~cutforce.identification.select.identify_stage`.

    Returns
    -------
    rich.table.Table
    """
    rho_a = ident.correlation("lag_time_constant", "motor_dead_time")
    rho_b = ident.correlation("lag_time_constant", "table_dead_time")
    table = Table(
        title="what the observers get (lumped), with the total uncertainty",
        caption=(
            "σ: one standard deviation; statistical from the fit, structure from the"
            " equivalent models and the band refits; total = both (root sum of squares);"
            f" correlation of the extra lag τ with T_a {rho_a:+.2f}, with T_b {rho_b:+.2f}"
        ),
    )
    for name, justify in (("quantity", "left"), ("value", "right"), ("σ stat.", "right"),
                          ("σ structure", "right"), ("σ total", "right"), ("rel.", "right"),
                          ("unit", "left")):
        table.add_column(name, justify=justify)  # type: ignore[arg-type]
    units = {"motor_inertia": "kg·m²", "table_mass": "kg", "rigid_mass": "kg",
             "lag_time_constant": "s", "motor_dead_time": "s", "table_dead_time": "s"}
    labels = {"motor_inertia": "J_r", "table_mass": "M_t", "rigid_mass": "M_t + J_r/R²",
              "lag_time_constant": "τ (extra lag)", "motor_dead_time": "T_a",
              "table_dead_time": "T_b"}
    for name in LUMPED:
        value, total, unit = ident.lumped[name], ident.uncertainties[name], units[name]
        shown, factor = _DISPLAY.get(unit, (unit, 1.0))
        rel = f"{100.0 * total / abs(value):.2g} %" if value else ""
        table.add_row(labels[name], f"{value * factor:.5g}",
                      f"{ident.statistical[name] * factor:.2g}",
                      f"{ident.structural[name] * factor:.2g}", f"{total * factor:.2g}", rel,
                      shown)
    return table


def verdict_table(result: Verdict) -> Table:
    """Rich table: the candidate models with their validation error, the chosen one marked.

    Parameters
    ----------
    result : Verdict
        The verdict.

    Returns
    -------
    rich.table.Table
    """
    table = Table(title="model selection (error on held-out bins of the sweep)",
                  caption=f"chosen: {escape(result.model)} — {escape(result.reason)}")
    for name, justify in (("candidate", "left"), ("validation error", "right"),
                          ("", "left")):
        table.add_column(name, justify=justify)  # type: ignore[arg-type]
    for label, error, plausible in result.candidates:
        mark = "chosen" if label == result.model else ("" if plausible else "implausible")
        table.add_row(escape(label), f"{error:.4g}", mark)
    return table


def calibration_line(ident: Identification, cal: Calibration) -> str:
    """One line: the model MEDOB was calibrated to, in which band, and by how much.

    Parameters
    ----------
    ident : Identification
    cal : Calibration
        From :func:`~cutforce.estimation.calibration.calibrate_observer` on ``ident``.

    Returns
    -------
    str
    """
    label = escape(ident.candidates[cal.chosen].label)
    band = f"{cal.band[0]:.4g}–{cal.band[1]:.4g} Hz"
    err = cal.errors[cal.chosen]
    left_out = ""
    if cal.skew_excluded:
        n = len(cal.skew_excluded)
        left_out = (f"; {n} equivalent model{'s' if n > 1 else ''} left out: T_b − T_a off the"
                    " measured encoder skew")
    if cal.chosen == ident.chosen:
        return (f"calibration: MEDOB keeps the chosen model {label}: its force-free output in"
                f" {band} is the smallest of the equivalent models ({err:.3g} of the thrust)"
                + left_out)
    return (f"calibration: MEDOB uses {label} (T_a {1e3 * cal.stage.motor_dead_time:.3f} ms,"
            f" T_b {1e3 * cal.stage.table_dead_time:.3f} ms): its force-free output in {band}"
            f" is {err:.3g} of the thrust against {cal.identified_error:.3g} for the chosen"
            " model, which the Kalman observer keeps" + left_out)


def observer_table(trace: Trace, machine: Machine, stage_file: StageFile,
                   tooth_pass: list[float], judged: Verdict) -> Table:
    """Rich table: per tooth pass, MEDOB's and Kalman's force-free output and the advice.

    Both observers run as ``cutforce estimate`` would build them from the stage file just
    written (MEDOB with its calibration, Kalman on the identified chain) over the force-free
    sweep; the one with the smaller output in the band around a tooth pass
    (:func:`~cutforce.estimation.calibration.calibration_band` of it alone) errs less there
    (:func:`~cutforce.estimation.calibration.choose_observer`, the robustness study's
    fall-back). Where the verdict left the inertia split or the extra lag undetermined the
    advice is MEDOB.

    Parameters
    ----------
    trace : Trace
        The sweep.
    machine : Machine
    stage_file : StageFile
        As written by this identification.
    tooth_pass : list of float
        [Hz].
    judged : Verdict
        Its warnings.

    Returns
    -------
    rich.table.Table
    """
    doubts = sorted({w.code for w in judged.warnings} & set(KALMAN_GUESS))
    observers, failed = {}, ""
    for method in ("medob", "kalman"):
        try:
            observers[method] = make_observer(
                method, stage_file.observer_stage(method), sample_period=trace.sample_period,
                **EstimatorSettings.for_machine(machine, method).observer_options())
        except ValueError as exc:  # a Kalman design the identified chain does not allow
            failed = " ".join(str(exc).split())
    caption = ("force-free output RMS on the sweep in the band around each tooth pass: the"
               " smaller one errs less there")
    if doubts:
        caption += f"; MEDOB throughout, the verdict warned {', '.join(doubts)}"
    if failed:
        caption += f"; no Kalman observer: {failed}"
    table = Table(title="which observer for which tooth pass (--method)",
                  caption=escape(caption))
    for name in ("tooth pass [Hz]", "band [Hz]", "MEDOB [N]", "Kalman [N]", "use"):
        table.add_column(name, justify="right" if name != "use" else "left")
    for f in sorted(tooth_pass):
        band = calibration_band([f])
        chosen, outputs = choose_observer(observers, trace, band)
        use = "medob" if doubts else chosen
        table.add_row(f"{f:.4g}", f"{band[0]:.4g}–{band[1]:.4g}", f"{outputs['medob']:.3g}",
                      f"{outputs['kalman']:.3g}" if "kalman" in outputs else "-", use)
    return table


def _print_verdict(console: Console, result: Verdict) -> None:
    """Print the verdict: residual per octave, the model and why, the warnings."""
    console.print(verdict_table(result))
    bands = Table(title="verdict: residual per octave (RMS)")
    for name in ("band [Hz]", "a_t/F_m [dB]", "[deg]", "R·α_m/F_m [dB]", "[deg]"):
        bands.add_column(name, justify="right")
    for k, b in enumerate(result.bands):
        label = "all" if k == len(result.bands) - 1 else f"{b.f_low:.4g}–{b.f_high:.4g}"
        bands.add_row(label, f"{b.table_db:.2f}", f"{b.table_deg:.1f}", f"{b.motor_db:.2f}",
                      f"{b.motor_deg:.1f}")
    console.print(bands)
    console.print(f"verdict: model {escape(result.model)} — {escape(result.reason)}")
    if not result.warnings:
        console.print("verdict: no warnings")
    for w in result.warnings:
        console.print(f"[yellow]{escape(f'warning [{w.code}]')}[/]: {escape(w.message)}")


@click.command("identify")
@click.argument("sweep", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--machine", "machine_path", required=True,
              type=click.Path(dir_okay=False, path_type=Path),
              help="Machine file (TOML) with the catalog values.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Stage file to write (TOML).")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Also draw measured vs fitted FRFs (e.g. fit.png).")
@click.option("--model", type=click.Choice(["auto", "dual", "chain"]), default="auto",
              show_default=True, help="auto: the candidate models (dual-inertia, 2-5 mass"
              " chains, higher modes as factors, lag forms) fitted without held-out bins,"
              " the one with the lowest error on them chosen, with a verdict; dual or chain:"
              " fit that model only.")
@click.option("--masses", "n_masses", type=click.IntRange(min=2),
              help="Number of masses of the chain with --model chain (default: as many modes"
              " as the sweep shows).")
@click.option("--tooth-pass", "tooth_pass", callback=numbers_option("tooth-pass frequency"),
              help="Expected tooth-pass frequencies [Hz] (spindle speed × flutes / 60),"
              " comma-separated: the verdict warns of resonances near their range, and"
              " MEDOB's parameters are calibrated for them (with --model auto: among the"
              " equivalent models, the one whose MEDOB output on the force-free sweep is"
              " smallest from 0.7 × the lowest to 1.5 × the highest, within 400–1000 Hz;"
              " written to [calibration], which --method medob then uses).")
@click.option("--workpiece", type=click.Choice(WORKPIECE_SITES),
              help="Where the workpiece is clamped, for the Kalman observer's chain: on the"
              " element the linear encoder reads (table), or on a structure beyond it that the"
              " sweep showed as the chain's outermost mass (outermost: a table top, fixture or"
              " pallet). Neither a sweep nor a cut can tell; unstated, the load goes on the"
              " table and the verdict warns where the chain has masses beyond it.")
@click.option("--coherence", "coherence_threshold", type=click.FloatRange(0.0, 1.0,
              min_open=True, max_open=True), default=DEFAULT_COHERENCE_THRESHOLD,
              show_default=True, help="Minimum coherence of the usable band.")
@resample_option()
def identify(
    sweep: Path,
    machine_path: Path,
    output: Path,
    plot_path: Path | None,
    model: str,
    n_masses: int | None,
    coherence_threshold: float,
    tooth_pass: list[float] | None,
    workpiece: str | None,
    resample: str | None,
) -> None:
    """Identify the stage from a swept-sine SWEEP trace.

    SWEEP is a cutforce trace (.parquet, .csv) or a CNC export whose columns the machine
    file's [signals] table maps (see cutforce inspect).

    Estimates a_t/F_m and R·α_m/F_m, fits the model with the current-response lag and
    the dead times, prints the parameters and writes the stage file the observers load.
    With --model auto (the default) the model is chosen by validation on held-out bins and
    a verdict follows: the residual per octave band, the model chosen and why, warnings.
    """
    with fail_on_error():
        if n_masses is not None and (model == "auto" or (model == "dual" and n_masses != 2)):
            raise ValueError(f"--masses {n_masses} needs --model chain (auto chooses the"
                             " number of masses by validation)")
        machine = load_machine(machine_path)
        stated = {} if workpiece is None else {"workpiece": workpiece}  # for [identification]
        # a sweep needs no reference force: a mapped dynamometer column may be absent
        trace = read_trace(sweep, machine, reference=False, resample=resample)
        console = Console()
        if model == "auto":
            ident = identify_stage(trace, machine, coherence_threshold=coherence_threshold)
            result = ident.fit
            judged = verdict(ident, None if tooth_pass is None
                             else (min(tooth_pass), max(tooth_pass)), workpiece)
            cal = None
            if tooth_pass is not None:
                try:
                    cal = calibrate_observer(trace, ident, calibration_band(tooth_pass))
                except ValueError as exc:  # a sweep too short for the band: no calibration
                    stderr().print(f"warning: {sweep}: MEDOB not calibrated: {exc}")
            path = save_identification(
                ident, output, verdict=judged, calibration=cal,
                source=f"identified from {sweep.name} ({ident.fit.spec.label()}, chosen by"
                " validation)", sweep=str(sweep), machine=str(machine_path),
                **stated,
            )
            for table in summary_tables(result, f"{sweep} → {path}")[:2]:
                console.print(table)  # the residual per band is the verdict's
            console.print(selection_table(ident))
            _print_verdict(console, judged)
            if cal is not None:
                console.print(calibration_line(ident, cal))
            if tooth_pass is not None:
                console.print(observer_table(trace, machine, read_stage_file(path, machine),
                                             tooth_pass, judged))
        else:
            result = run_identification(
                trace, machine, model=model, n_masses=n_masses,
                coherence_threshold=coherence_threshold,
            )
            path = save_stage(
                result, output, source=f"identified from {sweep.name} ({model} model)",
                sweep=str(sweep), machine=str(machine_path),
                **stated,
            )
            for table in summary_tables(result, f"{sweep} → {path}"):
                console.print(table)
            console.print(f"verdict: model {model} fixed by --model (no selection by"
                          " validation); the residual per band is above")
        if not result.success:
            stderr().print(f"warning: the optimizer did not converge: {result.message}")
        if plot_path is not None:
            from cutforce.identification.plot import plot_fit  # matplotlib only when asked

            console.print(f"plot: {escape(str(plot_fit(result, plot_path)))}")
