"""Estimation error over spindle speed (paper Section 5.3, Figs. 12–19).

Per spindle speed, the paper's procedure on the virtual machine:

1. five idling runs of the cutting trajectory (runs 1–5, each with its own seed);
2. a friction map per estimator configuration from them, runs 1–2 discarded
   (:func:`~cutforce.estimation.friction_maps`), made with the *same* method,
   lag-compensation setting and LPF as the estimate it will compensate;
3. a cutting test on the same trajectory (run 6);
4. every estimator with and without phase-lag compensation on ``trace.without_truth()``,
   scored by the paper's Fig. 19 metric over the full-engagement window
   ``meta.extra["cut_window"]`` (:func:`~cutforce.estimation.compare_cut`, the function the
   demo and ``cutforce report`` use too).

Scoring uses ``force_measured`` (the simulated dynamometer), as the paper did; the true
force is never read.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Literal

from cutforce.estimation import (
    DEFAULT_DESIGN,
    EstimatorDesign,
    EstimatorSettings,
    FrictionChoice,
    SpindleSweepRecord,
    SpindleSweepResult,
    compare_cut,
    friction_maps,
)
from cutforce.methods import METHODS
from cutforce.simulation import StageConfig, catalog_machine, simulate
from cutforce.stage import StageParameters
from cutforce.studies.common import (
    DISCARD_RUNS,
    IDLE_RUNS,
    resolve_preset,
    resolve_stage,
    run_seed,
)
from cutforce.trace import Trace

__all__ = [
    "DEFAULT_SPINDLE_SPEEDS",
    "LAG_SETTINGS",
    "SWEEP_METHODS",
    "SpindleSweepRecord",
    "SpindleSweepResult",
    "spindle_sweep_study",
]

#: Paper Table 2 range, the speeds of Figs. 12–19 [min⁻¹].
DEFAULT_SPINDLE_SPEEDS: tuple[float, ...] = (1000.0, 2000.0, 4000.0, 7000.0, 10000.0, 12000.0)
SWEEP_METHODS: tuple[str, ...] = tuple(METHODS)
LAG_SETTINGS: tuple[bool, ...] = (False, True)


def _check_speeds(speeds: Sequence[float]) -> tuple[float, ...]:
    out = tuple(float(s) for s in speeds)
    if not out:
        raise ValueError("at least one spindle speed is needed")
    bad = [s for s in out if not (s > 0 and math.isfinite(s))]
    if bad:
        raise ValueError(f"spindle speeds must be positive [min^-1], got {bad}")
    if len({round(s) for s in out}) != len(out):
        raise ValueError(f"spindle speeds must differ by at least 1 min^-1, got {list(out)}")
    return out


def spindle_sweep_study(
    preset: StageConfig | str = "paper2016",
    spindle_speeds: Sequence[float] = DEFAULT_SPINDLE_SPEEDS,
    *,
    stage: StageParameters | None = None,
    methods: Sequence[str] = SWEEP_METHODS,
    cut_duration: float | None = None,
    design: EstimatorDesign = DEFAULT_DESIGN,
    seed: int = 0,
    progress: Callable[[float], None] | None = None,
    match_lpf: bool = True,
) -> SpindleSweepResult:
    """Estimation error of thrust, DOB, MEDOB and Kalman over spindle speed (paper Fig. 19).

    Parameters
    ----------
    preset : StageConfig or str
        Simulator preset (default ``"paper2016"``).
    spindle_speeds : sequence of float
        [min⁻¹]; default 1000, 2000, 4000, 7000, 10 000, 12 000.
    stage : StageParameters, optional
        What the estimators know; default ``nominal_stage(preset)`` (the command line
        defaults to the stage identified from a simulated sweep, see
        :func:`~cutforce.studies.common.identified_stage`).
    methods : sequence of str
        Estimators.
    cut_duration : float, optional
        Full-engagement time per run [s]; default the preset's. Shorter runs make the
        study faster (tests) at the cost of a shorter scoring window.
    design : EstimatorDesign
        Observer LPF and friction-map choices, the same for every speed and method.
    seed : int
        Base seed; run k at speed n uses ``run_seed(seed, n, k)``.
    progress : callable, optional
        Called with the completed fraction (0..1) after each simulated run.
    match_lpf : bool
        See :func:`~cutforce.evaluation.score_estimate`.

    Returns
    -------
    SpindleSweepResult
        One record per (speed, lag setting, method).
    """
    t_start = time.perf_counter()
    cfg = resolve_preset(preset)
    stage = resolve_stage(cfg, stage)
    speeds = _check_speeds(spindle_speeds)
    methods = tuple(methods)
    if cut_duration is not None and not cut_duration > 0:
        raise ValueError(f"cut_duration must be positive, got {cut_duration}")
    flutes = cfg.cutting.flutes  # a process parameter the machinist chose, not plant truth
    n_sims = len(speeds) * (IDLE_RUNS + 1)
    done = 0

    def simulated(scenario: Literal["idle", "cut"], speed: float, run: int) -> Trace:
        nonlocal done
        trace = simulate(
            cfg,
            scenario,
            spindle_speed=speed,
            run=run,
            seed=run_seed(seed, speed, run),
            duration=cut_duration,
        )
        done += 1
        if progress is not None:
            progress(done / n_sims)
        return trace

    machine = catalog_machine(cfg)  # catalog encoder resolutions for the Kalman observer
    settings = EstimatorSettings.for_machine(machine, design=design)
    records: list[SpindleSweepRecord] = []
    for speed in speeds:
        # what the machine logs: the estimators never see force_true
        idle = [simulated("idle", speed, k).without_truth() for k in range(1, IDLE_RUNS + 1)]
        cut = simulated("cut", speed, IDLE_RUNS + 1)
        maps = friction_maps(idle, stage, settings, methods, LAG_SETTINGS, discard=DISCARD_RUNS)
        comparison = compare_cut(
            cut, stage, methods=methods, lag_settings=LAG_SETTINGS,
            friction={key: FrictionChoice(fmap, f"idling runs at {speed:g} min^-1")
                      for key, fmap in maps.items()},
            machine=machine, design=design, match_lpf=match_lpf,
            spindle_speed=speed, flutes=flutes, crop=True,
        )
        records.extend(comparison.sweep_records())
    return SpindleSweepResult(
        preset=cfg.name,
        records=tuple(records),
        cut_duration=cut_duration,
        seed=seed,
        design=design,
        stage_source=stage.source,
        elapsed=time.perf_counter() - t_start,
        match_lpf=match_lpf,
    )
