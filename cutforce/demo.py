"""``cutforce demo``: the 2016 paper's whole study on the virtual stage ``paper2016``.

What a user of a real machine would do, on simulated logs, with every file left in the
output folder so that the commands can be rerun on them:

1. **machine file** ``machine.toml``: catalog values only (torque constant, lead, designed
   current-loop bandwidth, encoder resolutions, logging period;
   :func:`~cutforce.simulation.catalog_machine`);
2. **identification**: a swept-sine test (``sweep.parquet``), fitted with ``model="auto"``
   (a chain with as many modes as the sweep shows) → ``stage.toml``, read back as what the
   estimators use;
3. **per spindle speed** of the paper's Table 2 (1000 … 12 000 min⁻¹): five idling runs and
   a cutting test (``traces/``), friction maps from the idling runs for every estimator and
   lag setting (``friction/``, :func:`cutforce.estimation.friction_maps`), and every
   registered estimator with and without phase-lag compensation on the cut, scored against
   the dynamometer (:func:`cutforce.estimation.compare_cut`);
4. ``report.html`` (:func:`cutforce.reporting.write_report`), ``errors.json``, the error
   table (as ``cutforce study spindle-sweep`` prints it) and the commands to run next.

The estimators see only what the files hold: the traces are written without
``force_true``, the stage comes from the stage file, the friction from the maps. Seeds
follow :func:`~cutforce.studies.run_seed`, so the numbers equal those of
:func:`~cutforce.studies.spindle_sweep_study` on the same stage (a test checks this).
The speeds are tasks of :func:`cutforce.batch.map_tasks`: serially in this process by
default, or on a dask cluster (``scheduler="local"`` or an address); the results are the
same. Serial is the default because the tasks are unequal (the 1000 min⁻¹ test, 1 mm/s
feed, takes about 40 % of the work) and a local cluster's start-up costs more than it
saves on few cores (measured on 2 cores: 11.9 s on a local cluster, 9.8 s serially).

What it prints goes through ``log``: lines of text, and the finished
:class:`~cutforce.estimation.SpindleSweepResult` where the error table belongs (the command
line draws it); the library itself prints nothing.
"""

from __future__ import annotations

import contextlib
import json
import math
import shlex
import time
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cutforce import simulation
from cutforce.batch import map_tasks
from cutforce.estimation import (
    DEFAULT_DESIGN,
    CutComparison,
    EstimatorDesign,
    EstimatorSettings,
    FrictionChoice,
    SpindleSweepRecord,
    SpindleSweepResult,
    compare_cut,
    friction_maps,
    read_trace,
    read_traces,
)
from cutforce.friction import FrictionMap, save_friction
from cutforce.identification import FitResult, identify, read_stage_file, save_stage
from cutforce.identification.stage_file import StageFile, load_stage
from cutforce.io import save_trace
from cutforce.io.atomic import atomic_write_text
from cutforce.machine import Machine, load_machine
from cutforce.methods import METHODS
from cutforce.reporting import Provenance, write_report
from cutforce.simulation import StageConfig, catalog_machine
from cutforce.stage import StageParameters
from cutforce.studies import (
    DEFAULT_SPINDLE_SPEEDS,
    DISCARD_RUNS,
    IDLE_RUNS,
    LAG_SETTINGS,
    run_seed,
)

__all__ = [
    "DEMO_PRESET",
    "DEMO_SEED",
    "QUICK_DURATION",
    "QUICK_SPEEDS",
    "DemoLog",
    "DemoResult",
    "IdentifiedStage",
    "ProgressFactory",
    "SpeedResult",
    "SpeedTask",
    "identify_virtual_stage",
    "next_commands",
    "run_demo",
    "run_speed",
]

DEMO_PRESET = "paper2016"
DEMO_SEED = 0
#: ``--quick``: two speeds (a slow one and the one nearest the resonances), short cuts.
QUICK_SPEEDS: tuple[float, ...] = (2000.0, 10000.0)
QUICK_DURATION = 0.2  # s of full engagement per run (preset: 1 s)

ProgressFactory = Callable[[str], AbstractContextManager[Callable[[float], None]]]
"""``progress(description)`` returns a context manager yielding a ``callback(fraction)``."""
DemoLog = Callable[[str | SpindleSweepResult], None]
"""``log(item)``: a line of text to show, or the error table's data where it belongs."""


# ---------------------------------------------------------------------------------------------
# One spindle speed: a task for cutforce.batch.map_tasks (picklable in, small out)


@dataclass(frozen=True)
class SpeedTask:
    """Everything one spindle speed needs (picklable, for a worker process).

    Parameters
    ----------
    config : StageConfig
        The virtual machine (only the simulator reads it).
    machine : Machine
        Catalog data (the machine file).
    stage : StageParameters
        What the estimators know (the stage file, with its chain).
    spindle_speed : float
        [min⁻¹].
    methods : tuple of str
        Estimators.
    cut_duration : float or None
        Full-engagement time per run [s] (None: the preset's).
    seed : int
        Base seed (:func:`~cutforce.studies.run_seed`).
    design : EstimatorDesign
        Observer LPF and friction-map choices.
    out_dir : Path
        The demo folder (``traces/`` and ``friction/`` below it).
    stage_label : str
        The stage file's name, recorded in the friction maps.
    """

    config: StageConfig
    machine: Machine
    stage: StageParameters
    spindle_speed: float
    methods: tuple[str, ...]
    cut_duration: float | None
    seed: int
    design: EstimatorDesign
    out_dir: Path
    stage_label: str = "stage.toml"


@dataclass(frozen=True)
class SpeedResult:
    """What one spindle speed gives back.

    Parameters
    ----------
    spindle_speed : float
        [min⁻¹].
    records : tuple of SpindleSweepRecord
        One per (lag setting, method), as the spindle-sweep study orders them.
    comparison : CutComparison
        The scored estimates of the cut (cropped to the window, for the report).
    friction : dict
        (method, lag setting) → the friction map used.
    files : tuple of Path
        Files written.
    """

    spindle_speed: float
    records: tuple[SpindleSweepRecord, ...]
    comparison: CutComparison
    friction: dict[tuple[str, bool], FrictionMap]
    files: tuple[Path, ...]


def _tag(speed: float) -> str:
    return f"{round(speed):05d}"


def _friction_file(out_dir: Path, speed: float, method: str, lag: bool) -> Path:
    """Path of a friction map in the demo folder."""
    return out_dir / "friction" / f"{_tag(speed)}-{method}-{'lag' if lag else 'raw'}.parquet"


def run_speed(task: SpeedTask) -> SpeedResult:
    """Simulate, log, build the friction maps and score the estimates of one speed.

    Parameters
    ----------
    task : SpeedTask
        The speed and everything it needs.

    Returns
    -------
    SpeedResult
    """
    cfg, speed, machine = task.config, task.spindle_speed, task.machine
    traces_dir = task.out_dir / "traces"
    files: list[Path] = []
    for run in range(1, IDLE_RUNS + 2):
        scenario = "idle" if run <= IDLE_RUNS else "cut"
        trace = simulation.simulate(cfg, scenario, spindle_speed=speed, run=run,
                                    seed=run_seed(task.seed, speed, run),
                                    duration=task.cut_duration)
        name = f"idle-{_tag(speed)}-run{run}" if scenario == "idle" else f"cut-{_tag(speed)}"
        # the log a machine with a dynamometer would write: no true force
        files.append(save_trace(trace.without_truth(), traces_dir / f"{name}.parquet"))

    # from here on only the files: what a user of the machine has
    idle = read_traces(files[:IDLE_RUNS], machine)
    cut = read_trace(files[IDLE_RUNS], machine)
    settings = EstimatorSettings.for_machine(machine, design=task.design)
    friction = friction_maps(idle, task.stage, settings, task.methods, LAG_SETTINGS,
                             discard=DISCARD_RUNS, stage_label=task.stage_label)
    choices: dict[tuple[str, bool], FrictionChoice | None] = {}
    for (method, lag), fmap in friction.items():
        path = save_friction(fmap, _friction_file(task.out_dir, speed, method, lag))
        files.append(path)
        choices[(method, lag)] = FrictionChoice(fmap, path.name)
    comparison = compare_cut(
        cut, task.stage, methods=task.methods, lag_settings=LAG_SETTINGS, friction=choices,
        machine=machine, design=task.design, label=files[IDLE_RUNS].name,
        spindle_speed=speed, flutes=cfg.cutting.flutes,  # a process parameter the machinist chose
    )
    # the simulated dynamometer is in every cut trace, so every run is scored
    records = comparison.sweep_records()
    return SpeedResult(speed, tuple(records), comparison, friction, tuple(files))


# ---------------------------------------------------------------------------------------------
# The whole demo


@dataclass(frozen=True)
class DemoResult:
    """What the demo made.

    Parameters
    ----------
    out_dir : Path
        The demo folder.
    report : Path
        ``report.html``.
    sweep_result : SpindleSweepResult
        Error std per speed × method × lag setting.
    fit : FitResult
        The identification.
    stage : StageParameters
        What the estimators used (read from the stage file).
    files : tuple of Path
        Every file written.
    flutes : int
        Flutes of the simulated tool (a process parameter, as the machinist knows it).
    timings : dict of str to float
        Wall time per step [s] (``identification``, ``cutting tests``, ``report``,
        ``total``).
    methods : tuple of str
        Estimators run.
    """

    out_dir: Path
    report: Path
    sweep_result: SpindleSweepResult
    fit: FitResult
    stage: StageParameters
    files: tuple[Path, ...]
    flutes: int
    timings: dict[str, float] = field(default_factory=dict)
    methods: tuple[str, ...] = ()


def _machine_toml(machine: Machine, preset: str) -> str:
    catalog = machine.catalog()
    lines = [
        f"# Catalog data of the virtual machine (preset {preset}): what a data sheet gives.",
        "# Write the same for your machine; see cutforce inspect --help for [signals].",
        f'name = "{machine.name or preset}"',
        "",
        "[drive]",
        f"torque_constant = {catalog['torque_constant']!r}          # N·m/A",
        f"screw_lead = {catalog['screw_lead']!r}               # m per revolution",
        f"current_loop_bandwidth = {catalog['current_loop_bandwidth']!r}  # rad/s, design value",
    ]
    if catalog["motor_counts_per_rev"] or catalog["linear_resolution"]:
        lines += ["", "[encoders]"]
        if catalog["motor_counts_per_rev"]:
            lines.append(f"motor_counts_per_rev = {catalog['motor_counts_per_rev']!r}")
        if catalog["linear_resolution"]:
            lines.append(f"linear_resolution = {catalog['linear_resolution']!r}")
    if catalog["sample_period"]:
        lines += ["", "[signals]", f"sample_period = {catalog['sample_period']!r}  # s"]
    return "\n".join(lines) + "\n"


def _progress(factory: ProgressFactory | None, description: str) -> AbstractContextManager[Any]:
    return contextlib.nullcontext(None) if factory is None else factory(description)


@dataclass(frozen=True)
class IdentifiedStage:
    """What :func:`identify_virtual_stage` wrote and read back.

    Parameters
    ----------
    machine : Machine
        Read from ``machine.toml``.
    fit : FitResult
    stage_file : StageFile
    stage : StageParameters
        Read from ``stage.toml``: what the estimators use.
    sweep_duration : float
        [s].
    files : list of Path
        ``machine.toml``, ``sweep.parquet``, ``stage.toml``.
    """

    machine: Machine
    fit: FitResult
    stage_file: StageFile
    stage: StageParameters
    sweep_duration: float
    files: list[Path]


def identify_virtual_stage(
    cfg: StageConfig, out_dir: Path, seed: int, progress: ProgressFactory | None = None
) -> IdentifiedStage:
    """Write the machine file, simulate the sweep, identify, write and read the stage file.

    Parameters
    ----------
    cfg : StageConfig
        The virtual machine.
    out_dir : Path
        Existing folder for ``machine.toml``, ``sweep.parquet`` and ``stage.toml``.
    seed : int
        Seed of the sweep.
    progress : callable, optional
        Progress display factory.

    Returns
    -------
    IdentifiedStage
    """
    machine_path = out_dir / "machine.toml"
    atomic_write_text(machine_path, _machine_toml(catalog_machine(cfg), cfg.name))
    machine = load_machine(machine_path)
    with _progress(progress, "simulating the sweep") as callback:
        extra = {} if callback is None else {"progress": callback}
        sweep = simulation.simulate(cfg, "sweep", seed=seed, **extra)
    sweep_path = save_trace(sweep.without_truth(), out_dir / "sweep.parquet")
    fit = identify(read_trace(sweep_path, machine), machine, model="auto")
    stage_path = save_stage(fit, out_dir / "stage.toml",
                            source="identified from sweep.parquet (auto model)",
                            sweep="sweep.parquet", machine="machine.toml")
    return IdentifiedStage(machine, fit, read_stage_file(stage_path, machine),
                       load_stage(stage_path, machine), sweep.duration,
                       [machine_path, sweep_path, stage_path])


def run_demo(
    out_dir: Path,
    *,
    quick: bool = False,
    seed: int = DEMO_SEED,
    scheduler: str | None = None,
    progress: ProgressFactory | None = None,
    command: str = "",
    log: DemoLog | None = None,
) -> DemoResult:
    """Run the paper's study on ``paper2016`` end to end, write files and the report.

    Parameters
    ----------
    out_dir : Path
        Folder for all files (created).
    quick : bool
        Two speeds (:data:`QUICK_SPEEDS`) and :data:`QUICK_DURATION` s cuts instead of the
        paper's six speeds and the preset's 1 s.
    seed : int
        Base seed.
    scheduler : str, optional
        Where the spindle speeds run: None serially in this process, ``"local"`` on a
        local dask cluster, else the address of a dask scheduler (its workers must see
        ``out_dir``).
    progress : callable, optional
        Progress display factory (see :data:`ProgressFactory`); closed before anything is
        logged.
    command : str
        The command line, for the report's provenance.
    log : callable, optional
        Receives the summary lines and the error table's data (a
        :class:`~cutforce.estimation.SpindleSweepResult`), in order (see :data:`DemoLog`);
        :func:`next_commands` gives what to run next.

    Returns
    -------
    DemoResult
    """
    show: DemoLog = log if log is not None else (lambda item: None)
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    for sub in ("", "traces", "friction"):
        (out_dir / sub).mkdir(parents=True, exist_ok=True)
    cfg = simulation.load_preset(DEMO_PRESET)
    speeds = QUICK_SPEEDS if quick else DEFAULT_SPINDLE_SPEEDS
    duration = QUICK_DURATION if quick else None
    shown = f"{QUICK_DURATION:g} s" if quick else f"{cfg.trajectory.cut_duration:g} s"
    show(
        f"cutforce demo: the 2016 paper's study on the virtual stage {cfg.name},"
        f" {len(speeds)} spindle speeds, {shown} of full engagement per run"
        + (" (--quick)" if quick else "")
    )

    ident = identify_virtual_stage(cfg, out_dir, seed, progress)
    machine, fit, stage, files = ident.machine, ident.fit, ident.stage, ident.files
    t_ident = time.perf_counter()
    res = ", ".join(f"{f:.0f}" for f in fit.resonances)
    show(
        f" 1 identification: {ident.sweep_duration:.1f} s swept-sine log → {fit.model} model,"
        f" {fit.n_masses} masses (resonances {res} Hz) → {files[2]}"
        f" [{t_ident - t_start:.1f} s]"
    )

    methods = tuple(METHODS)
    # absolute paths: workers of another cluster do not share our working directory
    tasks = [SpeedTask(cfg, machine, stage, s, methods, duration, seed, DEFAULT_DESIGN,
                       out_dir.absolute(), "stage.toml") for s in speeds]
    with _progress(progress, "idling runs, cuts, friction maps, estimates") as callback:
        if scheduler is None:
            outcomes: list[SpeedResult] = map_tasks(run_speed, tasks, serial=True,
                                                    progress=callback)
        else:
            outcomes = map_tasks(run_speed, tasks, None if scheduler == "local" else scheduler,
                                 progress=callback)
    t_cuts = time.perf_counter()
    result = SpindleSweepResult(
        preset=cfg.name, records=tuple(r for o in outcomes for r in o.records),
        cut_duration=duration, seed=seed, design=DEFAULT_DESIGN, stage_source=stage.source,
        elapsed=t_cuts - t_ident,
    )
    for o in outcomes:
        files.extend(o.files)
    show(
        f" 2 cutting tests: {len(speeds)} speeds × ({IDLE_RUNS} idling runs + 1 cut),"
        f" {len(methods) * len(LAG_SETTINGS)} friction maps and estimates each"
        f" ({', '.join(methods)}; without and with lag compensation)"
        f" [{t_cuts - t_ident:.1f} s]"
    )
    show(result)

    files.append(_write_json(out_dir / "errors.json", result))
    with _progress(progress, "writing the report"):
        report = write_report(
            out_dir / "report.html",
            title=f"cutforce demo: the 2016 paper's study on the virtual stage {cfg.name}",
            fit=fit, stage=ident.stage_file,
            friction={f"{o.spindle_speed:g} min⁻¹, medob": o.friction[("medob", True)]
                      for o in outcomes if ("medob", True) in o.friction},
            estimates=[o.comparison for o in outcomes],
            sweep_result=result,
            provenance=_provenance(cfg, seed, speeds, duration, methods, stage, command,
                                   {"identification": t_ident - t_start,
                                    "cutting tests": t_cuts - t_ident}),
            notes=_notes(result, quick),
        )
    files.append(report)
    t_end = time.perf_counter()
    size = sum(p.stat().st_size for p in files if p.exists())
    show(f" 3 report: {report} ({report.stat().st_size / 1e6:.1f} MB)"
         f" [{t_end - t_cuts:.1f} s]")
    show(f"   files in {out_dir}: machine.toml, stage.toml, sweep.parquet,"
         f" traces/ ({len(speeds) * (IDLE_RUNS + 1)}), friction/"
         f" ({len(speeds) * len(methods) * len(LAG_SETTINGS)}), errors.json,"
         f" report.html; {size / 1e6:.0f} MB in all")
    timings = {"identification": t_ident - t_start, "cutting tests": t_cuts - t_ident,
               "report": t_end - t_cuts, "total": t_end - t_start}
    return DemoResult(out_dir, report, result, fit, stage, tuple(files), cfg.cutting.flutes,
                      timings, methods)


def _write_json(path: Path, result: SpindleSweepResult) -> Path:
    def plain(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, list | tuple):
            return [plain(v) for v in value]
        if isinstance(value, float) and not math.isfinite(value):
            return None
        return value

    text = json.dumps([plain(r) for r in result.to_records()], indent=1, allow_nan=False)
    return atomic_write_text(path, text + "\n")


def _provenance(
    cfg: StageConfig,
    seed: int,
    speeds: Sequence[float],
    duration: float | None,
    methods: Sequence[str],
    stage: StageParameters,
    command: str,
    timings: dict[str, float],
) -> Provenance:
    return Provenance(
        command=command or "cutforce demo",
        preset=cfg.name,
        seeds={"sweep": seed, "base seed of the runs": seed},
        inputs={"machine file": "machine.toml (catalog values of the preset's [nominal] table)",
                "stage file": "stage.toml (identified from sweep.parquet)",
                "traces": "traces/*.parquet (written without force_true)",
                "friction maps": "friction/*.parquet (one per speed, estimator and lag"
                                 " setting)"},
        stage_source=stage.source,
        design=DEFAULT_DESIGN,
        facts={
            "spindle speeds [min⁻¹]": ", ".join(f"{s:g}" for s in speeds),
            "full engagement per run": "the preset's" if duration is None else f"{duration:g} s",
            "run seeds": "base·10⁷ + 10·n + k; runs k = 1–5 idling, 6 the cut",
            "idling runs": f"{IDLE_RUNS} per speed, runs 1–{DISCARD_RUNS} discarded",
            "estimators": ", ".join(methods),
            **{f"time: {k}": f"{v:.1f} s" for k, v in timings.items()},
        },
    )


def _notes(result: SpindleSweepResult, quick: bool) -> list[str]:
    notes = [
        "The paper's whole chain on simulated logs: identification from a swept-sine test,"
        " friction maps from five idling runs per feed rate, and four force estimators on"
        " the cutting tests, each scored against the (simulated) dynamometer."
    ]
    try:
        worst = max(result.error(s, "medob", True) for s in result.spindle_speeds
                    if s <= 10000.0)
        notes.append(f"MEDOB with phase-lag compensation: largest error std up to 10 000"
                     f" min⁻¹ {worst:.2f} N (paper: below 5 N).")
    except (KeyError, ValueError):
        pass
    if quick:
        notes.append("--quick: two spindle speeds and short cuts; run cutforce demo for the"
                     " paper's six speeds.")
    return notes


def next_commands(out_dir: Path, speed: float, flutes: int) -> list[str]:
    """Return the commands that rerun each step on the demo's files, then on your machine.

    Parameters
    ----------
    out_dir : Path
        The demo folder.
    speed : float
        The spindle speed [min⁻¹] whose files the examples use.
    flutes : int
        Flutes of the demo's tool (the monitors need them).

    Returns
    -------
    list of str
        Lines: a blank line, a heading ending in ``:``, commands indented by two spaces.
    """
    d = shlex.quote(str(out_dir))
    tag = _tag(speed)
    m, s = f"--machine {d}/machine.toml", f"--stage {d}/stage.toml"
    return [
        "",
        f"Rerun the steps on these files (e.g. the {speed:g} min⁻¹ test):",
        f"  cutforce identify {d}/sweep.parquet {m} -o {d}/stage-again.toml --plot {d}/fit.png",
        f"  cutforce friction {d}/traces/idle-{tag}-run*.parquet {m} {s}"
        f" -o {d}/my-friction.parquet",
        f"  cutforce estimate {d}/traces/cut-{tag}.parquet {m} {s} --friction"
        f" {d}/my-friction.parquet -o {d}/force-{tag}.csv",
        f"  cutforce report {m} {s} --sweep {d}/sweep.parquet --friction {d}/friction"
        f" {d}/traces/cut-{tag}.parquet -o {d}/report-{tag}.html",
        f"  cutforce report {m} {s} --friction {d}/friction {d}/traces/cut-*.parquet"
        f" -o {d}/report-all.html   # every speed: the table above again",
        f"  cutforce monitor {d}/traces/cut-{tag}.parquet {m} {s} --friction"
        f" {shlex.quote(str(_friction_file(out_dir, speed, 'kalman', True)))}"
        f" --spindle-speed {speed:g} --flutes {flutes} -o {d}/events-{tag}.jsonl"
        "   # tool monitors",
        "  cutforce live --demo   # the live page on a replayed cut in which a flute breaks",
        "",
        "On your own machine: write machine.toml with your drive's catalog values and"
        " the columns of your CNC's export ([signals]), then:",
        "  cutforce inspect SWEEP.csv --machine machine.toml",
        "  cutforce identify SWEEP.csv --machine machine.toml -o stage.toml --plot fit.png",
        "  cutforce friction IDLE1.csv ... IDLE5.csv --machine machine.toml"
        " --stage stage.toml -o friction.parquet",
        "  cutforce estimate CUT.csv --machine machine.toml --stage stage.toml"
        " --friction friction.parquet -o force.csv",
        "  cutforce report --machine machine.toml --stage stage.toml --sweep SWEEP.csv"
        " --friction friction.parquet CUT.csv -o report.html",
        "  cutforce monitor CUT.csv --machine machine.toml --stage stage.toml"
        " --friction friction.parquet --spindle-speed RPM --flutes Z -o events.jsonl",
    ]
