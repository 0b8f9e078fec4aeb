"""The HTML report: identification, friction, estimates, error over speed, provenance.

``write_report("report.html", fit=fit, stage=stage_file, friction={"7000": fmap},
estimates=[compare_cut(cut, stage)], sweep_result=result, provenance=Provenance(...))``.
Each section appears only when its data is given; the provenance section always does. The
page is rendered completely in memory, then written atomically: a failure anywhere leaves
no file (and an existing report untouched).
"""

from __future__ import annotations

import datetime as dt
import math
import os
import platform
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

from cutforce._version import __version__
from cutforce.estimation import CutComparison, EstimatorDesign, SpindleSweepResult
from cutforce.friction.map import FrictionMap
from cutforce.identification.result import FitResult, unit_of
from cutforce.identification.stage_file import StageFile
from cutforce.io.atomic import atomic_write_text
from cutforce.reporting.html import Cell, esc, figure, page, paragraph, section, table
from cutforce.stage import StageParameters

__all__ = ["INFORMATION_BARRIER", "Provenance", "render_report", "versions", "write_report"]

INFORMATION_BARRIER = (
    "The estimators saw only what a real machine provides: the logged current command, motor"
    " angle and table position of each trace (trace.without_truth()), the catalog values of"
    " the machine file, the parameters identified from the sweep (stage file) and the"
    " friction maps identified from idling runs. The dynamometer force (force_measured) was"
    " used only to score the estimates. No simulator plant value, true friction, true delay"
    " or true force (force_true) reached an estimator."
)

_STAGE_UNITS = {
    "torque_constant": "N·m/A", "screw_lead": "m/rev", "motor_inertia": "kg·m²",
    "table_mass": "kg", "stiffness": "N/m", "motor_damping": "N·m·s/rad",
    "table_damping": "N·s/m", "omega_cc": "rad/s", "omega_comp": "rad/s",
    "current_dead_time": "s", "motor_dead_time": "s", "table_dead_time": "s",
}
_DESIGN_UNITS = {"cutoff": "Hz", "bin_width": "m", "velocity_cutoff": "Hz"}
_PACKAGES = ("numpy", "scipy", "numba", "matplotlib", "pyarrow", "pydantic", "click", "rich")


@dataclass(frozen=True)
class Provenance:
    """Where a report's numbers come from.

    Parameters
    ----------
    command : str
        The command line that made the report.
    preset : str or None
        Simulator preset (simulated data only).
    seeds : mapping of str to int
        Seeds used (what → seed).
    inputs : mapping of str to str
        Input files (role → path).
    stage_source : str
        Where the stage parameters came from.
    design : EstimatorDesign or None
        Observer LPF and friction-map choices.
    facts : mapping of str to str
        Anything else worth recording (durations, timings, skipped estimators).
    barrier : str
        What the estimators saw (the information-barrier statement).
    """

    command: str = ""
    preset: str | None = None
    seeds: Mapping[str, int] = field(default_factory=dict)
    inputs: Mapping[str, str] = field(default_factory=dict)
    stage_source: str = ""
    design: EstimatorDesign | None = None
    facts: Mapping[str, str] = field(default_factory=dict)
    barrier: str = INFORMATION_BARRIER


def versions() -> dict[str, str]:
    """Versions of Python, cutforce and the numerical packages."""
    out = {"cutforce": __version__, "python": platform.python_version(),
           "platform": platform.platform()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


# ---------------------------------------------------------------------------------------------
# formatting


def _value(value: float | None, sigma: float | None, unit: str) -> list[str | Cell]:
    """Value, uncertainty, relative uncertainty, unit (dead times shown in ms)."""
    if value is None:
        return ["-", "", "", unit]
    factor, shown = (1e3, "ms") if unit == "s" else (1.0, unit)
    v = value * factor
    if math.isinf(v):
        return ["inf", "", "", shown]
    if sigma is None:
        return [f"{v:.5g}", "", "", shown]
    s = sigma * factor
    if math.isnan(s):
        return [f"{v:.5g}", Cell("(on bound)", "muted"), "", shown]
    rel = f"{100.0 * s / abs(v):.2g} %" if v != 0 else ""
    return [f"{v:.5g}", f"± {s:.2g}", rel, shown]


def _n(value: float | None, digits: int = 2) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _lag(flag: bool | None) -> str:
    return "?" if flag is None else ("on" if flag else "off")


# ---------------------------------------------------------------------------------------------
# sections


def _identification(fit: FitResult) -> list[str]:
    from cutforce.reporting import figures  # deferred: matplotlib only to draw

    frf = fit.frf
    body = [
        paragraph(
            f"Swept-sine identification: H1 estimates of a_t/F_m and R·α_m/F_m"
            f" (F_m = K_t·I/R), usable band {frf.band[0]:.4g}–{frf.band[1]:.4g} Hz (coherence ≥"
            f" {frf.coherence_threshold:g}), fitted with the {fit.model} model"
            f" ({fit.n_masses} masses) including the current-response lag ω_comp and the dead"
            f" times. Optimizer {'converged' if fit.success else 'did NOT converge'}"
            f" ({fit.message}); weighted residual RMS {fit.residual_rms:.3g}."
        ),
        figure(figures.fit_png(fit), "measured and fitted frequency responses",
               "Measured (blue) and fitted (red dashed) magnitude, phase and coherence of"
               " a_t/F_m (left) and R·α_m/F_m (right); grey: outside the usable band; vertical"
               " lines: fitted resonances (red) and antiresonances (green). Paper Figs. 10–11."),
    ]
    rows = []
    ma, mr = fit.measured_antiresonances, fit.measured_resonances
    n_mech = fit.n_masses - 1
    pairs = zip(fit.antiresonances, fit.resonances, strict=True)
    for i, (fa, fr) in enumerate(pairs, start=1):
        sa = fit.derived_uncertainties.get(f"antiresonance_{i}", math.nan)
        sr = fit.derived_uncertainties.get(f"resonance_{i}", math.nan)
        rows.append([str(i), f"{fa:.1f} ± {sa:.2g}", f"{ma[i - 1]:.1f}" if i <= ma.size else "-",
                     f"{fr:.1f} ± {sr:.2g}", f"{mr[i - 1]:.1f}" if i <= mr.size else "-",
                     "mechanics" if i <= n_mech else "extra factor"])
    body.append(table(
        ["mode", "antiresonance [Hz]", "measured", "resonance [Hz]", "measured", "fitted as"],
        rows, numeric=range(5),
        caption="Modes of R·α_m/F_m: fitted (± one standard deviation) and located in the"
                " measured FRF. Paper: 321, 355, 376, 432 Hz.",
    ))
    band_rows = []
    for k, b in enumerate(fit.bands):
        label = "all" if k == len(fit.bands) - 1 else f"{b.f_low:.4g}–{b.f_high:.4g}"
        band_rows.append([label, str(b.n_bins), f"{b.table_db:.3f}", f"{b.table_deg:.2f}",
                          f"{b.motor_db:.3f}", f"{b.motor_deg:.2f}"])
    body.append(table(
        ["band [Hz]", "bins", "a_t/F_m [dB]", "[deg]", "R·α_m/F_m [dB]", "[deg]"], band_rows,
        numeric=range(1, 6), caption="Fit residual per octave (RMS, unweighted).",
    ))
    return body


def _parameters(fit: FitResult | None, stage: StageFile | StageParameters | None) -> list[str]:
    body = []
    headers = ["parameter", "value", "uncertainty (1σ)", "rel.", "unit"]
    if fit is not None:
        rows = [[key, *_value(value, fit.uncertainties.get(key, math.nan), unit_of(key))]
                for key, value in fit.parameters.items() if not key.startswith("mode_")]
        rows.append(["rigid_mass (M_t + J_r/R²)",
                     *_value(fit.rigid_mass, fit.derived_uncertainties["rigid_mass"], "kg")])
        body.append(table(headers, rows, numeric=(1, 2, 3), caption=(
            f"Fitted parameters ({fit.model} model, {fit.n_masses} masses); uncertainties are"
            " one standard deviation from the fit's Jacobian (statistical only); '(on bound)':"
            " the parameter ended on a bound.")))
    if stage is not None:
        params = stage.stage if isinstance(stage, StageFile) else stage
        sigma = stage.uncertainties if isinstance(stage, StageFile) else {}
        values = params.to_dict()
        rows = [[key, *_value(values[key], sigma.get(key), unit)]
                for key, unit in _STAGE_UNITS.items()]
        where = (f" read from {stage.path}" if isinstance(stage, StageFile) and stage.path
                 else "")
        body.append(table(headers, rows, numeric=(1, 2, 3), caption=(
            f"What the estimators use{where} (source: {params.source or 'not recorded'}):"
            " catalog values (torque constant, lead, designed current-loop bandwidth) and"
            " identified ones. A chain's translational masses are lumped into table_mass.")))
    return body


def _friction(maps: Mapping[str, FrictionMap], panels: int) -> list[str]:
    from cutforce.reporting import figures  # deferred: matplotlib only to draw

    body = [figure(figures.friction_png(maps, max_panels=panels), "friction per idling run",
                   "Total friction T̂_fric/R + F̂_fric identified from idling runs of the cutting"
                   " trajectory, per run and as the map (mean of the kept runs) the observers"
                   " subtract by position (paper Figs. 6–7)."
                   + (f" First {panels} of {len(maps)} maps shown." if len(maps) > panels
                      else ""))]
    if len(maps) > 1:
        body.append(figure(figures.friction_feeds_png(maps), "friction maps per feed rate",
                           "The maps of all feed rates (paper Fig. 8)."))
    n_runs = max(fm.per_run_deviation.size for fm in maps.values())
    rows = []
    for label, fm in maps.items():
        gone = set(fm.discarded)
        devs: list[str | Cell] = []
        for i in range(n_runs):
            if i >= fm.per_run_deviation.size:
                devs.append("")
                continue
            run = fm.runs[i] if i < len(fm.runs) else i + 1
            text = _n(float(fm.per_run_deviation[i]))
            devs.append(Cell(f"{text} (discarded)", "muted") if run in gone else text)
        kept = [v for r, v in zip(fm.runs, fm.per_run_deviation, strict=False) if r not in gone]
        feed = fm.feed_speed
        rows.append([label, fm.method, _lag(fm.lag_compensation),
                     "-" if feed is None else f"{feed * 1e3:.4g}", *devs,
                     _n(float(np.mean(kept))) if kept else "-",
                     str(int(np.isfinite(fm.positive).sum() + np.isfinite(fm.negative).sum())),
                     f"{fm.bin_width * 1e6:.4g}"])
    headers = ["map", "method", "lag", "feed [mm/s]", *[f"run {i + 1} [N]" for i in range(n_runs)],
               "kept mean [N]", "bins", "bin [µm]"]
    body.append(table(headers, rows, numeric=range(3, len(headers)), caption=(
        "Per-run deviation: RMS over the position bins of (run curve − map), the paper's"
        " 'standard deviation with respect to the mean' (paper: 4.32, 3.85, 4.14 N for runs"
        " 3–5); discarded runs are the warm-up runs left out of the mean.")))
    return body


def _estimates(cases: Sequence[CutComparison]) -> list[str]:
    from cutforce.reporting import figures  # deferred: matplotlib only to draw

    body = [paragraph(
        "Each estimator ran on the logged signals only; the scoring is the paper's Fig. 19"
        " metric: standard deviation of (estimate − dynamometer) over the scoring window"
        " after the 400 Hz 8th-order zero-phase Butterworth on both, the dynamometer first"
        " passed through the observer's own low-pass (the paper filtered both alike)."
    )]
    for k, case in enumerate(cases):
        body.append(f'<h3 id="cut-{k + 1}">{esc(case.label)}</h3>')
        facts = [f"scoring window {case.window[0]:.4g}–{case.window[1]:.4g} s"]
        if case.spindle_speed is not None:
            facts.append(f"spindle speed {case.spindle_speed:g} min⁻¹")
        if case.tooth_pass_frequency is not None:
            facts.append(f"tooth pass {case.tooth_pass_frequency:.4g} Hz")
        if case.feed_rate is not None:
            facts.append(f"feed {case.feed_rate * 1e3:.4g} mm/s")
        body.append(paragraph("; ".join(facts) + "."))
        if not case.has_reference:
            body.append(paragraph("This trace has no reference force (force_measured): the"
                                  " estimates are shown but not scored.", "note"))
        rows = []
        for lag in case.lag_settings:
            scored = [r.error_std for r in case.runs
                      if r.lag_compensation == lag and r.error_std is not None]
            best = min(scored) if scored else None
            for r in (r for r in case.runs if r.lag_compensation == lag):
                err = _n(r.error_std)
                rows.append([figures.method_name(r.method), _lag(lag),
                             Cell(err, "best") if r.error_std == best and best is not None
                             else err, _n(r.estimate_std), _n(r.reference_std),
                             r.friction_label or "none (not compensated)", r.friction_note])
        body.append(table(
            ["estimator", "lag comp.", "error std [N]", "estimate std [N]",
             "dynamometer std [N]", "friction map", "note"], rows, numeric=(2, 3, 4),
            caption="Bold: the smallest error per lag setting."))
        body.append(figure(figures.time_png(case), f"time traces of {case.label}",
                           "Estimate (colour: with the last lag setting, grey dashed: the"
                           " other) and dynamometer after the comparison filter (paper Figs."
                           " 12, 14, 16, 18)."))
        body.append(figure(figures.spectrum_png(case), f"spectra of {case.label}",
                           "Amplitude spectra (Hann-windowed Welch) of estimate and dynamometer"
                           " over the scoring window, tooth-pass harmonics marked (paper Figs."
                           " 13, 15, 17)."))
    return body


def _sweep(result: SpindleSweepResult) -> list[str]:
    from cutforce.reporting import figures  # deferred: matplotlib only to draw

    lags = tuple(dict.fromkeys(r.lag_compensation for r in result.records))
    headers = ["n [min⁻¹]", "f_tp [Hz]"]
    headers += [f"{figures.method_name(m)} {'lag' if lag else 'raw'}" for lag in lags
                for m in result.methods]
    headers += ["dynamometer std [N]",
                f"friction dev. kept runs [N] ({result.methods[-1]} map, lag {_lag(lags[-1])})"]
    rows = []
    for speed in result.spindle_speeds:
        last = result.record(speed, result.methods[-1], lags[-1])
        row: list[str | Cell] = [f"{speed:g}", f"{last.tooth_pass_frequency:.4g}"]
        for lag in lags:
            errs = [result.error(speed, m, lag) for m in result.methods]
            best = min(errs)
            row += [Cell(_n(e), "best") if e == best else _n(e) for e in errs]
        row += [_n(last.reference_std), _n(last.kept_friction_deviation)]
        rows.append(row)
    if result.seed >= 0:  # a simulated study (reports from files mark theirs with -1)
        duration = "the preset's" if result.cut_duration is None else f"{result.cut_duration:g} s"
        study = (
            f" Full engagement per run {duration}; base seed {result.seed}; friction bins"
            f" {result.design.bin_width * 1e6:g} µm, maps per estimator and lag setting from"
            f" 5 idling runs (runs 1–2 discarded); stage: {result.stage_source or 'not recorded'}."
        )
    else:
        study = " Each trace with the friction map made for its estimator and lag setting."
    caption = (
        "Error std [N] (raw: without, lag: with phase-lag compensation); bold: the smallest"
        f" per speed and lag setting; observer LPF g = {result.design.cutoff:g} Hz, order"
        f" {result.design.order}.{study} Paper: MEDOB below 5 N up to 10 000 min⁻¹; lag"
        " compensation helps up to 10 000 min⁻¹."
    )
    return [
        figure(figures.sweep_png(result), "error std over spindle speed",
               "Standard deviation of the estimation error per estimator over spindle speed,"
               " (a) without and (b) with phase-lag compensation (paper Fig. 19)."),
        table(headers, rows, numeric=range(len(headers)), caption=caption),
    ]


def _provenance(prov: Provenance, generated: str) -> list[str]:
    rows = [["generated", generated]]
    if prov.command:
        rows.append(["command", prov.command])
    if prov.preset:
        rows.append(["simulator preset", prov.preset])
    rows += [[f"seed: {k}", str(v)] for k, v in prov.seeds.items()]
    rows += [[f"input: {k}", v] for k, v in prov.inputs.items()]
    if prov.stage_source:
        rows.append(["stage parameters", prov.stage_source])
    if prov.design is not None:
        rows += [[f"design: {k}" + (f" [{_DESIGN_UNITS[k]}]" if k in _DESIGN_UNITS else ""),
                  f"{v:g}" if isinstance(v, float) else str(v)]
                 for k, v in prov.design.to_dict().items()]
    rows += [[k, v] for k, v in prov.facts.items()]
    return [
        f'<p class="barrier"><strong>What the estimators saw.</strong> {esc(prov.barrier)}</p>',
        table(["what", "value"], rows),
        table(["package", "version"], [[k, v] for k, v in versions().items()]),
    ]


# ---------------------------------------------------------------------------------------------
# entry points


def render_report(
    *,
    title: str = "cutforce report",
    fit: FitResult | None = None,
    stage: StageFile | StageParameters | None = None,
    friction: Mapping[str, FrictionMap] | None = None,
    estimates: Sequence[CutComparison] = (),
    sweep_result: SpindleSweepResult | None = None,
    provenance: Provenance | None = None,
    notes: Sequence[str] = (),
    friction_panels: int = 6,
) -> str:
    """Return the report as one self-contained HTML document (see :func:`write_report`)."""
    generated = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    parts: list[tuple[str, str, list[str]]] = []
    if notes:
        parts.append(("notes", "Summary", [paragraph(n) for n in notes]))
    if fit is not None:
        parts.append(("identification", "Identification (sweep)", _identification(fit)))
    if fit is not None or stage is not None:
        parts.append(("parameters", "Identified parameters", _parameters(fit, stage)))
    if friction:
        parts.append(("friction", "Friction from idling runs", _friction(friction,
                                                                         friction_panels)))
    if estimates:
        parts.append(("estimates", "Force estimates vs dynamometer", _estimates(estimates)))
    if sweep_result is not None:
        parts.append(("error-vs-speed", "Estimation error over spindle speed",
                      _sweep(sweep_result)))
    parts.append(("provenance", "Provenance", _provenance(provenance or Provenance(),
                                                          generated)))
    rendered = [(a, f"{i + 1} {t}", section(a, f"{i + 1} {t}", b))
                for i, (a, t, b) in enumerate(parts)]
    return page(title, f"cutforce {__version__}, generated {generated}", rendered)


def write_report(
    path: str | os.PathLike[str],
    *,
    title: str = "cutforce report",
    fit: FitResult | None = None,
    stage: StageFile | StageParameters | None = None,
    friction: Mapping[str, FrictionMap] | None = None,
    estimates: Sequence[CutComparison] = (),
    sweep_result: SpindleSweepResult | None = None,
    provenance: Provenance | None = None,
    notes: Sequence[str] = (),
    friction_panels: int = 6,
) -> Path:
    """Write the HTML report, atomically; sections appear only for the data given.

    Parameters
    ----------
    path : str or path-like
        Target ``.html`` file; its directory must exist.
    title : str
        Page title.
    fit : FitResult, optional
        Identification: FRF fit figure, modes, residuals and fitted parameters.
    stage : StageFile or StageParameters, optional
        What the estimators used (with uncertainties from a stage file).
    friction : mapping of str to FrictionMap, optional
        Label → friction map: per-run curves, maps per feed, per-run deviation table.
    estimates : sequence of CutComparison
        Cutting tests (:func:`~cutforce.reporting.compare_cut`): error table, time-domain
        comparison and spectra per trace.
    sweep_result : SpindleSweepResult, optional
        Error std over spindle speed (paper Fig. 19) with its table.
    provenance : Provenance, optional
        Command, inputs, seeds, design, what the estimators saw; versions are added.
    notes : sequence of str
        Paragraphs for a summary section at the top.
    friction_panels : int
        Largest number of per-run friction panels.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    FileNotFoundError
        If the directory does not exist.
    """
    path = Path(path)
    directory = path.parent
    if not directory.is_dir():
        raise FileNotFoundError(f"{path}: directory {str(directory)!r} does not exist")
    text = render_report(
        title=title, fit=fit, stage=stage, friction=friction, estimates=estimates,
        sweep_result=sweep_result, provenance=provenance, notes=notes,
        friction_panels=friction_panels,
    )
    return atomic_write_text(path, text)
