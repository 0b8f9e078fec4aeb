"""Estimate one cut with every method and lag setting, and score each: :func:`compare_cut`.

This is the one place where "estimates and scores of a cut for a set of methods and lag
settings" are computed; the spindle-sweep study, the demo and ``cutforce report`` call it.
Every estimator sees only ``trace.without_truth()`` with the stage and the friction map
made for it (:func:`~cutforce.estimation.friction.select_friction`,
:func:`~cutforce.estimation.friction.friction_maps`); the dynamometer ``force_measured``
(if any) is used for scoring only, with the paper's Fig. 19 metric
(:func:`~cutforce.evaluation.score_estimate`) over
:func:`~cutforce.evaluation.scoring_window`. The true force of a simulated trace is never
read.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from cutforce.estimation.design import DEFAULT_DESIGN, EstimatorDesign, EstimatorSettings
from cutforce.estimation.estimator import estimate_force
from cutforce.estimation.friction import FrictionChoice
from cutforce.estimation.motion import feed_motion
from cutforce.estimation.sweep import SpindleSweepRecord
from cutforce.evaluation.metrics import Scores, score_estimate, scoring_window
from cutforce.machine import Machine
from cutforce.methods import PAPER_METHODS
from cutforce.observers import ForceEstimate
from cutforce.stage import StageParameters
from cutforce.trace import Trace

__all__ = ["CROP_MARGIN", "CutComparison", "EstimateRun", "compare_cut"]

#: Time [s] kept on each side of the scoring window when estimates are stored for figures.
CROP_MARGIN = 0.1


@dataclass(frozen=True)
class EstimateRun:
    """One estimator configuration on one trace, with its score.

    Parameters
    ----------
    method : str
        Estimator name.
    lag_compensation : bool
        Phase-lag compensation (paper Fig. 9) on.
    estimate : ForceEstimate
        The estimate, cropped to the scoring window ± :data:`CROP_MARGIN` unless asked
        otherwise; ``force_measured`` is the dynamometer on the estimate's time stamps.
    friction_label : str
        Friction map used ("" for none).
    friction_note : str
        Lesser mismatches of that map (see :class:`FrictionChoice`).
    error_std, estimate_std, reference_std : float or None
        Paper Fig. 19 metric and the spreads of estimate and reference [N]
        (:func:`~cutforce.evaluation.score_estimate`); None without a reference force.
    friction_deviation : tuple of float
        The friction map's per-run deviation [N] (empty without a map).
    """

    method: str
    lag_compensation: bool
    estimate: ForceEstimate
    friction_label: str = ""
    friction_note: str = ""
    error_std: float | None = None
    estimate_std: float | None = None
    reference_std: float | None = None
    friction_deviation: tuple[float, ...] = ()


@dataclass(frozen=True)
class CutComparison:
    """All estimates of one cutting trace.

    Parameters
    ----------
    label : str
        Name shown in the report (normally the file name).
    runs : tuple of EstimateRun
        Ordered by lag setting, then method (as the spindle-sweep study).
    window : (float, float)
        Scoring window [s] on the estimates' time stamps.
    spindle_speed : float or None
        [min⁻¹]; marks the tooth-pass harmonics when known.
    flutes : int or None
        Teeth of the tool.
    feed_rate : float or None
        Feed speed [m/s] (unsigned).
    """

    label: str
    runs: tuple[EstimateRun, ...]
    window: tuple[float, float]
    spindle_speed: float | None = None
    flutes: int | None = None
    feed_rate: float | None = None

    @property
    def methods(self) -> tuple[str, ...]:
        """Methods in run order."""
        return tuple(dict.fromkeys(r.method for r in self.runs))

    @property
    def lag_settings(self) -> tuple[bool, ...]:
        """Lag settings in run order."""
        return tuple(dict.fromkeys(r.lag_compensation for r in self.runs))

    @property
    def has_reference(self) -> bool:
        """Whether the estimates were scored against a dynamometer force."""
        return any(r.error_std is not None for r in self.runs)

    @property
    def tooth_pass_frequency(self) -> float | None:
        """Spindle speed / 60 · flutes [Hz], if both are known."""
        if self.spindle_speed is None or self.flutes is None:
            return None
        return self.spindle_speed / 60.0 * self.flutes

    def sweep_records(self) -> tuple[SpindleSweepRecord, ...]:
        """Return the scored runs as error-over-speed records, in run order.

        Raises
        ------
        ValueError
            If the spindle speed is unknown or a run was not scored (no reference).
        """
        if self.spindle_speed is None:
            raise ValueError(f"{self.label}: the spindle speed is not known")
        records = []
        for r in self.runs:
            if r.error_std is None or r.estimate_std is None or r.reference_std is None:
                raise ValueError(f"{self.label}: the {r.method} estimate has no reference to"
                                 " score against")
            records.append(SpindleSweepRecord(
                spindle_speed=float(self.spindle_speed), method=r.method,
                lag_compensation=r.lag_compensation, error_std=r.error_std,
                estimate_std=r.estimate_std, reference_std=r.reference_std,
                tooth_pass_frequency=(math.nan if self.tooth_pass_frequency is None
                                      else self.tooth_pass_frequency),
                friction_deviation=r.friction_deviation, cut_window=self.window,
            ))
        return tuple(records)

    def run(self, method: str, lag_compensation: bool) -> EstimateRun:
        """Return the run of one estimator configuration.

        Raises
        ------
        KeyError
            If that configuration was not estimated.
        """
        for r in self.runs:
            if r.method == method and r.lag_compensation == lag_compensation:
                return r
        raise KeyError(f"{self.label}: no {method} estimate with lag_compensation="
                       f"{lag_compensation}")


def _crop(estimate: ForceEstimate, window: tuple[float, float], margin: float) -> ForceEstimate:
    """Return the estimate's samples within ``window`` ± ``margin`` [s]."""
    keep = np.flatnonzero(
        (estimate.time >= window[0] - margin) & (estimate.time <= window[1] + margin)
    )
    if keep.size == 0:
        return estimate
    part = slice(int(keep[0]), int(keep[-1]) + 1)
    measured = None if estimate.force_measured is None else estimate.force_measured[part]
    return dataclasses.replace(
        estimate, time=estimate.time[part], force=estimate.force[part],
        valid=estimate.valid[part], force_measured=measured, status=estimate.status[part],
    )


def compare_cut(
    trace: Trace,
    stage: StageParameters | Mapping[str, StageParameters],
    *,
    methods: Sequence[str] = PAPER_METHODS,
    lag_settings: Sequence[bool] = (False, True),
    friction: Mapping[tuple[str, bool], FrictionChoice | None] | None = None,
    machine: Machine | None = None,
    design: EstimatorDesign = DEFAULT_DESIGN,
    window: tuple[float, float] | None = None,
    match_lpf: bool = True,
    label: str = "",
    spindle_speed: float | None = None,
    flutes: int | None = None,
    crop: bool = True,
) -> CutComparison:
    """Estimate the force of one cutting trace with every estimator and score it.

    Parameters
    ----------
    trace : Trace
        The logged cut; only ``trace.without_truth()`` reaches the estimators, and the
        dynamometer ``force_measured`` (if any) is used for scoring only.
    stage : StageParameters or mapping of str to StageParameters
        Catalog and identified parameters (the stage file; its ``chain`` for Kalman), or
        one per method (:meth:`~cutforce.identification.stage_file.StageFile.observer_stage`:
        MEDOB's calibrated parameters).
    methods : sequence of str
        Estimators.
    lag_settings : sequence of bool
        Phase-lag compensation settings to run.
    friction : mapping, optional
        (method, lag setting) → friction map to subtract; missing or None: no friction
        compensation for that configuration.
    machine : Machine, optional
        Catalog data beyond the stage (encoder resolutions for Kalman,
        :meth:`~cutforce.estimation.design.EstimatorSettings.for_machine`).
    design : EstimatorDesign
        Observer LPF (``cutoff``, ``order``), the same for every estimator.
    window : (float, float), optional
        Scoring window [s]; default :func:`~cutforce.evaluation.scoring_window` (the
        trace's ``cut_window``, else the valid stretch all estimates share less a margin at
        each end).
    match_lpf : bool
        Score against the reference through the observer's own low-pass too
        (:func:`~cutforce.evaluation.score_estimate`).
    label : str
        Name of the trace in the report.
    spindle_speed : float, optional
        [min⁻¹]; default ``trace.meta.spindle_speed``.
    flutes : int, optional
        Teeth of the tool (tooth-pass marks).
    crop : bool
        Keep only the window ± :data:`CROP_MARGIN` of each estimate (scores are computed
        before), so that a report of long traces stays small in memory and in transit.

    Returns
    -------
    CutComparison
    """
    observed = trace.without_truth()
    friction = friction or {}
    estimates: list[tuple[str, bool, ForceEstimate, FrictionChoice | None]] = []
    for lag in lag_settings:
        for method in methods:
            choice = friction.get((method, lag))
            settings = EstimatorSettings.for_machine(machine, method, lag, design)
            fmap = None if choice is None else choice.friction
            st = stage[method] if isinstance(stage, Mapping) else stage
            estimates.append((method, lag, estimate_force(observed, st, fmap, settings),
                              choice))
    if window is None:
        window = scoring_window([e for _, _, e, _ in estimates],
                                observed.meta.extra.get("cut_window"),
                                observed.meta.source or "trace")
    runs = []
    for method, lag, est, choice in estimates:
        scores: Scores | None = None
        if est.force_measured is not None and np.isfinite(est.force_measured).any():
            scores = score_estimate(est, window, match_lpf)
        runs.append(
            EstimateRun(
                method,
                lag,
                _crop(est, window, CROP_MARGIN) if crop else est,
                friction_label="" if choice is None else choice.label,
                friction_note="" if choice is None else choice.note,
                error_std=None if scores is None else scores.error_std,
                estimate_std=None if scores is None else scores.estimate_std,
                reference_std=None if scores is None else scores.reference_std,
                friction_deviation=() if choice is None else tuple(
                    float(v) for v in choice.friction.per_run_deviation),
            )
        )
    try:
        feed: float | None = feed_motion(observed).feed_speed
    except ValueError:
        feed = None
    return CutComparison(
        label=label or str(trace.meta.source or "cut"),
        runs=tuple(runs),
        window=(float(window[0]), float(window[1])),
        spindle_speed=spindle_speed if spindle_speed is not None else trace.meta.spindle_speed,
        flutes=flutes,
        feed_rate=feed,
    )
