"""``cutforce identify``: sweep trace + machine file → stage file (+ Bode plot).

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

from cutforce.cli.common import fail_on_error, resample_option, stderr
from cutforce.estimation import read_trace
from cutforce.identification import DEFAULT_COHERENCE_THRESHOLD, FitResult, save_stage
from cutforce.identification import identify as run_identification
from cutforce.identification.result import unit_of
from cutforce.machine import load_machine

__all__ = ["identify", "summary_tables"]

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
              show_default=True, help="Dual-inertia model, N-mass chain, or auto: a chain"
              " with as many modes as the sweep shows (dual-inertia if it shows one).")
@click.option("--masses", "n_masses", type=click.IntRange(min=2),
              help="Number of masses of the chain (default 3).")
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
    resample: str | None,
) -> None:
    """Identify the stage from a swept-sine SWEEP trace.

    SWEEP is a cutforce trace (.parquet, .csv) or a CNC export whose columns the machine
    file's [signals] table maps (see cutforce inspect).

    Estimates a_t/F_m and R·α_m/F_m, fits the model with the current-response lag and
    the dead times, prints the parameters and writes the stage file the observers load.
    """
    with fail_on_error():
        if model != "chain" and n_masses not in (None, 2):
            raise ValueError(f"--masses {n_masses} needs --model chain")
        machine = load_machine(machine_path)
        # a sweep needs no reference force: a mapped dynamometer column may be absent
        trace = read_trace(sweep, machine, reference=False, resample=resample)
        result = run_identification(
            trace, machine, model=model, n_masses=n_masses,
            coherence_threshold=coherence_threshold,
        )
        path = save_stage(
            result, output, source=f"identified from {sweep.name} ({model} model)",
            sweep=str(sweep), machine=str(machine_path),
        )
        console = Console()
        for table in summary_tables(result, f"{sweep} → {path}"):
            console.print(table)
        if not result.success:
            stderr().print(f"warning: the optimizer did not converge: {result.message}")
        if plot_path is not None:
            from cutforce.identification.plot import plot_fit  # matplotlib only when asked

            console.print(f"plot: {escape(str(plot_fit(result, plot_path)))}")
