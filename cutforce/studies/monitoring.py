"""Monitoring study: the monitors' targets measured through the whole user chain.

Per spindle speed and program, one task (:func:`run_program`, picklable for
:func:`cutforce.batch.map_tasks`) does what a user of a real machine would do:

1. five idling runs of the program's trajectory → friction map (runs 1–2 discarded);
2. parts of the program, each simulated on the virtual stage, estimated from the logged
   signals only (``trace.without_truth()``, the identified stage, that friction map);
3. the monitors on each estimate and the logged table position — nothing else: spindle
   speed, flute count and force limit are the machinist's process data (the limit is
   :func:`planned_force_limit` of the program: from the planned cut, handbook
   coefficients, never the simulated force). The first
   ``TEACH_PARTS`` good parts of a program are monitored without a reference (first-part
   mode) and taught; the later parts are monitored against that reference.

The simulator's truth (event times, chatter onset and frequency, contact windows) is read only
afterwards, to score (:mod:`cutforce.studies.monitoring_score`).

Programs: ``straight`` (the paper's slot; it also carries the breakage, chipping,
missing-tool, deep-cut and overload parts), the legitimate changes ``depth-step``
(×2 and ×0.5), ``width-step``, ``feed-override``, ``air-cut``, ``reversal``, ``tool-mode``
(the straight slot with the default tool mode, stable at this depth), ``chatter`` (a
4-flute slot 1.5× deeper than the analytic stability limit, and parts at 0.15× of it)
and ``wear`` (a series of parts with a growing wear land).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cutforce.batch import map_tasks
from cutforce.estimation import DEFAULT_DESIGN, EstimatorDesign, EstimatorSettings
from cutforce.estimation.friction import build_friction_map
from cutforce.monitoring import (
    DEFAULT_CONFIG,
    MonitorConfig,
    MonitorEvent,
    ProcessInfo,
    TeachIn,
    WearTrend,
    monitor_estimate,
    monitor_input,
)
from cutforce.observers import make_observer
from cutforce.simulation import StageConfig, catalog_machine, simulate
from cutforce.simulation.milling import MillingConditions, feed_force_series
from cutforce.simulation.process import ProcessPlan, ToolEvent, ToolMode, Wear
from cutforce.simulation.scenarios import scenario_plan
from cutforce.stage import StageParameters
from cutforce.studies.common import DISCARD_RUNS, IDLE_RUNS, resolve_preset, resolve_stage

__all__ = [
    "DEFAULT_MONITOR_SPEEDS",
    "FORCE_LIMIT_RATIO",
    "HANDBOOK_COEFFICIENTS",
    "TEACH_PARTS",
    "PartRecord",
    "PartSpec",
    "ProgramTask",
    "monitoring_study",
    "planned_force_limit",
    "planned_peak_force",
    "run_program",
]

#: paper2016's speeds (its ``cutting.spindle_speeds``); the study's default is the preset's own.
DEFAULT_MONITOR_SPEEDS: tuple[float, ...] = (1000.0, 2000.0, 4000.0, 7000.0, 10000.0, 12000.0)
#: The overload limit of a program over its planned peak feed force (paper2016's 60 N is
#: six times the 10.1 N its slot plans, rounded down to two significant digits).
FORCE_LIMIT_RATIO = 6.0
#: Cutting coefficients the machinist plans with: aluminium, handbook values (Altintas; the
#: paper2016 preset's). A stage-family member's workpiece differs from them by up to ±20 %.
HANDBOOK_COEFFICIENTS: dict[str, float] = {"Ktc": 796e6, "Krc": 168e6, "Kte": 27.7e3,
                                           "Kre": 30.8e3}  # fmt: skip
#: Good parts taught per program before the others are monitored against them.
TEACH_PARTS = 3
#: Tool events happen this many revolutions or more into full engagement, and this many
#: before its end: the chipping detector judges from about 40 revolutions after the load
#: became steady (:class:`~cutforce.monitoring.MonitorConfig` ``steady_load``), breakage
#: after the warm-up; the detections need room to happen.
EVENT_MARGIN_REVOLUTIONS = (60, 45)
#: Depth of the stable chatter-program parts, as a fraction of the analytic limit (the edge
#: forces make the simulated cut unstable at finite amplitude well below the linear limit).
STABLE_RATIO = 0.15
#: Wear land each part of the wear series adds [m] (each stands for many parts of wear).
WEAR_PER_PART = 0.02e-3
#: Chip sizes of the smallest-chip curve, as fractions of the feed per tooth.
CHIP_FRACTIONS: tuple[float, ...] = (0.05, 0.1, 0.2, 1 / 3, 0.5, 0.75, 1.0)
LEGITIMATE: tuple[tuple[str, dict[str, Any]], ...] = (
    ("straight", {}),
    ("depth-step", {"ratio": 2.0}),
    ("depth-step", {"ratio": 0.5}),
    ("width-step", {}),
    ("feed-override", {}),
    ("air-cut", {}),
    ("reversal", {}),
    ("tool-mode", {}),
)


@dataclass(frozen=True)
class PartSpec:
    """One simulated part of a program.

    Parameters
    ----------
    label : str
        What it is: ``normal``, ``breakage``, ``chipping``, ``chatter``, ``stable``,
        ``missing-tool``, ``deep``, ``overload``, ``wear``.
    plan : ProcessPlan
        What the simulator cuts (same trajectory as the program's idling runs).
    seed : int
    teach : bool
        A good part taught to the reference (monitored in first-part mode).
    """

    label: str
    plan: ProcessPlan
    seed: int
    teach: bool = False


@dataclass(frozen=True)
class ProgramTask:
    """All parts of one program at one speed, and what estimation needs."""

    config: StageConfig
    stage: StageParameters
    method: str
    design: EstimatorDesign
    monitor: MonitorConfig
    spindle_speed: float
    flutes: int
    force_limit: float
    program: str
    idle_plan: ProcessPlan
    parts: tuple[PartSpec, ...]
    seed: int


@dataclass(frozen=True)
class PartRecord:
    """What monitoring one part gave, with the simulator's truth for scoring.

    Parameters
    ----------
    program, label : str
    spindle_speed : float
        [min⁻¹].
    flutes : int
    teach : bool
    monitored_with_reference : bool
    cutting_time : float
        Time the tool was in the material [s] (truth).
    truth_events : tuple of dict
        Tool events of the simulation (time, flute, kind, radius_loss).
    chatter : dict or None
        Chatter truth (onset, frequency, stability limit) with a tool mode.
    events : tuple of MonitorEvent
    warnings : tuple of str
    feed_per_tooth : float
        [m].
    force_limit : float
        The overload limit the program was monitored with [N] (:func:`planned_force_limit`).
    """

    program: str
    label: str
    spindle_speed: float
    flutes: int
    teach: bool
    monitored_with_reference: bool
    cutting_time: float
    truth_events: tuple[dict[str, Any], ...]
    chatter: dict[str, Any] | None
    events: tuple[MonitorEvent, ...]
    warnings: tuple[str, ...]
    feed_per_tooth: float
    force_limit: float = math.nan

    @property
    def revolution(self) -> float:
        """Spindle revolution [s]."""
        return 60.0 / self.spindle_speed

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        out = dataclasses.asdict(self)
        out["events"] = [e.to_dict() for e in self.events]
        return out


def planned_peak_force(config: StageConfig, plan: ProcessPlan) -> float:
    """Largest feed force [N] the program's cut plans, at full engagement (either direction).

    What a machinist (or the CAM system) computes from the program: the tool (flutes,
    diameter, helix), the feed per tooth and each block's depth and immersion, with
    :data:`HANDBOOK_COEFFICIENTS` and no runout. Nothing of a simulated run is read.

    Parameters
    ----------
    config : StageConfig
        The preset's cutting table (tool and feed; its coefficients are not used).
    plan : ProcessPlan
        The program (its ``cutting`` overrides apply).

    Returns
    -------
    float
        max |feed force| over a tooth period, the blocks and both feed directions [N].
    """
    c = {**config.cutting.model_dump(), **plan.cutting}
    phi = np.linspace(0.0, 2.0 * math.pi / c["flutes"], 512, endpoint=False)
    centre = np.full_like(phi, 0.5 * c["diameter"])  # full engagement of a long block
    peak = 0.0
    for block in plan.blocks:
        for direction in (1, -1):
            start, stop = block.engagement(c["diameter"], direction)
            tool = MillingConditions(
                flutes=int(c["flutes"]), diameter=c["diameter"],
                helix_angle=math.radians(c["helix_angle"]), axial_depth=block.axial_depth,
                feed_per_tooth=c["feed_per_tooth"], start_angle=start, exit_angle=stop,
                n_axial=int(c["n_axial"]), **HANDBOOK_COEFFICIENTS,
            )  # fmt: skip
            force: NDArray = feed_force_series(phi, centre, 2.0 * c["diameter"], tool)
            peak = max(peak, float(np.max(np.abs(force))))
    return peak


def planned_force_limit(config: StageConfig, plan: ProcessPlan,
                        ratio: float = FORCE_LIMIT_RATIO) -> float:  # fmt: skip
    """Overload limit of a program [N]: ``ratio`` × its planned peak, two significant digits.

    Rounded down (a machinist's round number): paper2016's slot plans 10.1 N, its limit is
    60 N.

    Parameters
    ----------
    config : StageConfig
    plan : ProcessPlan
        The program's nominal cut (:func:`planned_peak_force`).
    ratio : float

    Returns
    -------
    float
    """
    raw = ratio * planned_peak_force(config, plan)
    if not raw > 0:
        raise ValueError(f"program {plan.name!r} plans no cutting force")
    scale = 10.0 ** (math.floor(math.log10(raw)) - 1)
    return float(math.floor(raw / scale * (1 + 1e-12)) * scale)


def _seed(*parts: float) -> int:
    return int(np.random.SeedSequence([round(p) for p in parts]).generate_state(1)[0])


def run_program(task: ProgramTask) -> list[PartRecord]:
    """Idle runs, friction map, then every part estimated and monitored (module doc).

    Parameters
    ----------
    task : ProgramTask

    Returns
    -------
    list of PartRecord
        In the order of ``task.parts``.
    """
    cfg, speed = task.config, task.spindle_speed
    settings = EstimatorSettings.for_machine(catalog_machine(cfg), method=task.method,
                                             design=task.design)  # fmt: skip
    idle = [
        simulate(cfg, "idle", spindle_speed=speed, process=task.idle_plan, run=k,
                 seed=_seed(task.seed, k)).without_truth()
        for k in range(1, IDLE_RUNS + 1)
    ]  # fmt: skip
    fmap = build_friction_map(idle, task.stage, settings, discard=DISCARD_RUNS)
    observer = make_observer(task.method, task.stage, friction=fmap,
                             sample_period=cfg.timing.sample_period,
                             **settings.observer_options())  # fmt: skip
    process = ProcessInfo(speed, task.flutes, force_limit=task.force_limit)
    taught = []
    reference: TeachIn | None = None
    wear: WearTrend | None = None
    records = []
    for k, part in enumerate(task.parts):
        cut = simulate(cfg, "cut", spindle_speed=speed, process=part.plan,
                       run=IDLE_RUNS + 1 + k % 3, seed=part.seed)  # fmt: skip
        # what the machine logs, and only that, goes to the estimator and the monitors
        estimate = observer.estimate(cut.without_truth())
        data = monitor_input(cut.without_truth(), estimate)
        use_ref = None if part.teach else reference
        refused = ()
        try:
            result = monitor_estimate(data, process, sample_period=estimate.sample_period,
                                      config=task.monitor, reference=use_ref, wear=wear,
                                      delay=estimate.delay, keep_teeth=False)  # fmt: skip
        except ValueError as exc:  # the reference refused this part: monitor it without
            refused = (str(exc),)
            use_ref = None
            result = monitor_estimate(data, process, sample_period=estimate.sample_period,
                                      config=task.monitor, delay=estimate.delay,
                                      keep_teeth=False)  # fmt: skip
        if part.teach:
            taught.append(result.part)
            if len(taught) == sum(p.teach for p in task.parts):
                reference = TeachIn(taught, task.monitor)
                wear = WearTrend(reference, task.monitor)
        extra = cut.meta.extra
        records.append(PartRecord(
            program=task.program, label=part.label, spindle_speed=speed, flutes=task.flutes,
            teach=part.teach, monitored_with_reference=use_ref is not None,
            cutting_time=float(sum(b - a for a, b in extra["contact_windows"])),
            truth_events=tuple(extra["events"]), chatter=extra.get("chatter"),
            events=result.events, warnings=refused + result.warnings,
            feed_per_tooth=float(extra["feed_per_tooth"]), force_limit=task.force_limit,
        ))  # fmt: skip
    return records


# -- building the programs ----------------------------------------------------------------------


def _full_window(config: StageConfig, plan: ProcessPlan, speed: float) -> tuple[float, float]:
    """(start, end) of full engagement of a straight plan [s] (scenarios._Pass geometry)."""
    tr = config.trajectory
    c = {**config.cutting.model_dump(), **plan.cutting}
    v = c["feed_per_tooth"] * c["flutes"] * speed / 60.0
    block = plan.blocks[0]
    t_full = tr.dwell + v / tr.acceleration + tr.approach / v + 0.5 * c["diameter"] / v
    return t_full, t_full + (block.stop - block.start - 0.5 * c["diameter"]) / v


def _event_plans(config: StageConfig, speed: float, duration: float, kind: str,
                 losses: Sequence[float], rng: np.random.Generator) -> list[PartSpec]:  # fmt: skip
    """Parts of the straight program with one tool event each, at a random time and flute."""
    base = scenario_plan(config, "straight", speed, {"duration": duration})
    t0, t1 = _full_window(config, base, speed)
    rev = 60.0 / speed
    lo, hi = t0 + EVENT_MARGIN_REVOLUTIONS[0] * rev, t1 - EVENT_MARGIN_REVOLUTIONS[1] * rev
    out = []
    for loss in losses:
        t = float(rng.uniform(lo, hi))
        flute = int(rng.integers(config.cutting.flutes))
        event = ToolEvent(t, flute, kind, float(loss) if kind == "chipping" else 0.0)  # type: ignore[arg-type]
        out.append(PartSpec(kind, dataclasses.replace(base, events=(event,)),
                            _seed(speed, t * 1e6, flute, loss * 1e9)))  # fmt: skip
    return out


def _event_duration(speed: float) -> float:
    """Full-engagement time of a tool-event part [s]: room for the margins."""
    return max(0.3, (sum(EVENT_MARGIN_REVOLUTIONS) + 10) * 60.0 / speed)


def build_tasks(
    config: StageConfig, stage: StageParameters, speeds: Sequence[float], *, method: str,
    design: EstimatorDesign, monitor: MonitorConfig, normal_seconds: float,
    breakage_trials: int, chipping_trials: int, chip_trials: int, chatter_trials: int,
    wear_parts: int, seed: int,
) -> list[ProgramTask]:  # fmt: skip
    """Return the study's tasks (see the module docstring).

    ``normal_seconds`` is the total time of normal cutting to simulate, spread over the
    speeds and the legitimate programs.
    """
    rng = np.random.default_rng(seed)
    fz = config.cutting.feed_per_tooth
    z = config.cutting.flutes
    per_program = normal_seconds / (len(speeds) * len(LEGITIMATE))
    parts_per_program = max(TEACH_PARTS + 1, round(per_program / 8.0))
    duration = max(0.2, per_program / parts_per_program)
    common = {"config": config, "stage": stage, "method": method, "design": design,
              "monitor": monitor}  # fmt: skip
    tasks = []
    for speed in speeds:
        # one limit for the programs of the preset's cut: the straight slot's plan
        limit = planned_force_limit(config, scenario_plan(config, "straight", speed,
                                                          {"duration": duration}))  # fmt: skip
        for name, params in LEGITIMATE:
            scenario = "straight" if name == "tool-mode" else name
            plan = scenario_plan(config, scenario, speed, {"duration": duration, **params})
            if name == "tool-mode":  # the default tool mode; the paper's depth is stable
                plan = dataclasses.replace(plan, tool_mode=ToolMode(), name="tool-mode")
            label = f"{name}" + "".join(f" {k}={v:g}" for k, v in params.items())
            parts = [PartSpec("normal", plan, _seed(seed, speed, k, len(tasks)), k < TEACH_PARTS)
                     for k in range(parts_per_program)]  # fmt: skip
            if name == "straight":  # what the reference must catch, after teach-in
                parts.append(PartSpec("missing-tool", dataclasses.replace(plan, events=tuple(
                    ToolEvent(0.0, j, "breakage") for j in range(z))), _seed(seed, speed, 91)))
                parts.append(PartSpec("deep", dataclasses.replace(plan, blocks=tuple(
                    dataclasses.replace(b, axial_depth=1.6 * b.axial_depth) for b in plan.blocks)),
                    _seed(seed, speed, 92)))
                parts.append(PartSpec("overload", dataclasses.replace(plan, blocks=tuple(
                    dataclasses.replace(b, axial_depth=15.0 * b.axial_depth) for b in plan.blocks)),
                    _seed(seed, speed, 93)))  # fmt: skip
            task_seed = _seed(seed, speed, len(tasks))
            tasks.append(ProgramTask(**common, spindle_speed=speed, flutes=z,
                                     force_limit=limit, program=label, idle_plan=plan,
                                     parts=tuple(parts), seed=task_seed))  # fmt: skip
        # tool events: their own straight program (the trajectory fits the event margins)
        dur = _event_duration(speed)
        events = _event_plans(config, speed, dur, "breakage", [0.0] * breakage_trials, rng)
        events += _event_plans(config, speed, dur, "chipping", [fz / 3] * chipping_trials, rng)
        for frac in CHIP_FRACTIONS:
            events += _event_plans(config, speed, dur, "chipping", [frac * fz] * chip_trials, rng)
        if events:
            base = scenario_plan(config, "straight", speed, {"duration": dur})
            tasks.append(ProgramTask(**common, spindle_speed=speed, flutes=z, force_limit=limit,
                                     program="tool events", idle_plan=base, parts=tuple(events),
                                     seed=_seed(seed, speed, 77)))  # fmt: skip
        # chatter: a 4-flute slot above and below the analytic limit
        if chatter_trials:
            p = {"duration": 0.5, "flutes": 4, "runout": 0.0}
            loud = scenario_plan(config, "chatter", speed, {**p, "depth_ratio": 1.5})
            quiet = scenario_plan(config, "chatter", speed, {**p, "depth_ratio": STABLE_RATIO})
            parts = [PartSpec("chatter", loud, _seed(seed, speed, 50 + k))
                     for k in range(chatter_trials)]  # fmt: skip
            parts += [PartSpec("stable", quiet, _seed(seed, speed, 60 + k))
                      for k in range(chatter_trials)]  # fmt: skip
            tasks.append(ProgramTask(**common, spindle_speed=speed, flutes=4,
                                     force_limit=planned_force_limit(config, loud),
                                     program="chatter", idle_plan=loud, parts=tuple(parts),
                                     seed=_seed(seed, speed, 88)))  # fmt: skip
    if wear_parts:
        speed = 7000.0 if 7000.0 in speeds else float(speeds[len(speeds) // 2])
        plan = scenario_plan(config, "straight", speed, {"duration": 1.0})
        w0 = Wear()
        v = config.cutting.feed_per_tooth * z * speed / 60.0
        per_part = 1.0 * v + config.cutting.diameter  # path cut by one part [m]
        step = WEAR_PER_PART / (w0.rate * per_part)  # wear land added per part
        parts = [PartSpec("wear", dataclasses.replace(plan, wear=dataclasses.replace(
            w0, cut_length=k * step * per_part)), _seed(seed, 99, k), k < TEACH_PARTS)
            for k in range(TEACH_PARTS + wear_parts)]  # fmt: skip
        tasks.append(ProgramTask(**common, spindle_speed=speed, flutes=z,
                                 force_limit=planned_force_limit(config, plan), program="wear",
                                 idle_plan=plan, parts=tuple(parts),
                                 seed=_seed(seed, 99)))  # fmt: skip
    return tasks


@dataclass(frozen=True)
class MonitoringStudyResult:
    """Every part of the study, with how it was run.

    Parameters
    ----------
    records : tuple of PartRecord
    preset, method : str
    speeds : tuple of float
    elapsed : float
        Wall-clock time [s].
    settings : dict
        The study's arguments.
    """

    records: tuple[PartRecord, ...]
    preset: str
    method: str
    speeds: tuple[float, ...]
    elapsed: float = field(default=0.0, compare=False)
    settings: dict[str, Any] = field(default_factory=dict)

    def of(self, label: str) -> list[PartRecord]:
        """Return the records of one label."""
        return [r for r in self.records if r.label == label]


def monitoring_study(
    preset: StageConfig | str = "paper2016",
    spindle_speeds: Sequence[float] | None = None,
    *,
    stage: StageParameters | None = None,
    method: str = "kalman",
    design: EstimatorDesign = DEFAULT_DESIGN,
    config: MonitorConfig = DEFAULT_CONFIG,
    normal_seconds: float = 3600.0,
    breakage_trials: int = 10,
    chipping_trials: int = 10,
    chip_trials: int = 4,
    chatter_trials: int = 2,
    wear_parts: int = 12,
    seed: int = 0,
    scheduler: str | None = None,
    serial: bool = False,
    progress: Callable[[float], None] | None = None,
) -> MonitoringStudyResult:
    """Measure the monitoring targets on the virtual stage (module docstring).

    Parameters
    ----------
    preset : StageConfig or str
        Simulator preset.
    spindle_speeds : sequence of float, optional
        [min⁻¹]; default the preset's ``cutting.spindle_speeds`` (paper2016:
        :data:`DEFAULT_MONITOR_SPEEDS`; a stage-family member: tooth pass at 0.35, 0.8, 1.0
        and 1.4 × its first resonance).
    stage : StageParameters, optional
        What the estimator knows; default the preset's nominal stage (the command line
        identifies it from a simulated sweep first,
        :func:`~cutforce.studies.common.identified_stage`: the model chosen by
        validation, as ``cutforce identify`` does).
    method : str
        Estimator (``kalman`` by default: the project's most accurate).
    design : EstimatorDesign
    config : MonitorConfig
        The monitors' settings (the same for every speed and program).
    normal_seconds : float
        Total time of normal cutting [s] over all speeds and legitimate programs (the
        false-alarm hour: 3600).
    breakage_trials, chipping_trials : int
        Parts per speed with a breakage / a chipping of f_z/3 at random times and flutes.
    chip_trials : int
        Parts per speed and chip size of the smallest-chip curve.
    chatter_trials : int
        Chatter parts and stable parts per speed (4-flute slot).
    wear_parts : int
        Parts of the wear series after teach-in (0: none).
    seed : int
    scheduler : str, optional
        dask scheduler; default a LocalCluster (:func:`cutforce.batch.map_tasks`).
    serial : bool
        Run in this process.
    progress : callable, optional
        Fraction of tasks done.

    Returns
    -------
    MonitoringStudyResult
    """
    t0 = time.perf_counter()
    cfg = resolve_preset(preset)
    stage = resolve_stage(cfg, stage)
    if spindle_speeds is None:
        spindle_speeds = cfg.cutting.spindle_speeds
    speeds = tuple(float(s) for s in spindle_speeds)
    if not speeds or any(not (s > 0 and math.isfinite(s)) for s in speeds):
        raise ValueError(f"spindle speeds must be positive [min^-1], got {list(spindle_speeds)}")
    if not normal_seconds > 0:
        raise ValueError(f"normal_seconds must be positive, got {normal_seconds!r}")
    tasks = build_tasks(
        cfg, stage, speeds, method=method, design=design, monitor=config,
        normal_seconds=normal_seconds, breakage_trials=breakage_trials,
        chipping_trials=chipping_trials, chip_trials=chip_trials,
        chatter_trials=chatter_trials, wear_parts=wear_parts, seed=seed,
    )  # fmt: skip
    # the longest tasks first, so that the last worker is not left with one
    order = sorted(range(len(tasks)), key=lambda i: -_task_weight(tasks[i]))
    results = map_tasks(run_program, [tasks[i] for i in order], scheduler, serial=serial,
                        progress=progress)  # fmt: skip
    by_task: list[list[PartRecord]] = [[] for _ in tasks]
    for i, recs in zip(order, results, strict=True):
        by_task[i] = recs
    records = tuple(r for recs in by_task for r in recs)
    settings = {
        "normal_seconds": normal_seconds, "breakage_trials": breakage_trials,
        "chipping_trials": chipping_trials, "chip_trials": chip_trials,
        "chatter_trials": chatter_trials, "wear_parts": wear_parts, "seed": seed,
        "stage": stage.source, "config": config.to_dict(), "stable_ratio": STABLE_RATIO,
    }  # fmt: skip
    return MonitoringStudyResult(records, cfg.name, method, speeds,
                                 time.perf_counter() - t0, settings)  # fmt: skip


def _task_weight(task: ProgramTask) -> float:
    """Rough simulated time of a task [s of machine time]."""
    v = task.config.cutting.feed_per_tooth * task.flutes * task.spindle_speed / 60.0
    length = sum(abs(m.target - (task.idle_plan.start_position or 0.0))
                 for m in task.idle_plan.moves)  # fmt: skip
    return (len(task.parts) + IDLE_RUNS) * length / v
