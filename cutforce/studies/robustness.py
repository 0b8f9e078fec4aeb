"""Robustness over a family of stages nobody here designed (issue 11).

Per member of the seeded stage family (:mod:`cutforce.simulation.family`) the whole chain a
user runs on a new machine, with nothing but the logs and the catalog:

1. a simulated sweep → :func:`~cutforce.identification.select.identify_stage` (model chosen
   by validation, total uncertainties) → optionally
   :func:`~cutforce.estimation.calibration.calibrate_observer`: MEDOB's model chosen
   among the equivalent ones by its force-free output in the member's tooth-pass band;
2. per spindle speed (tooth pass at 0.35, 0.8, 1.0 and 1.4 times the first resonance:
   below, near, at, above): five idling runs → a friction map per estimator (runs 1–2
   discarded) → the cut → MEDOB and Kalman on ``trace.without_truth()``;
3. the same estimators given the member's true lumped parameters, true lag and true dead
   times (:mod:`.reference`; the reference, computed here only), with their own friction
   maps from the same idling runs;
4. score: std of (estimate − dynamometer) over the full-engagement window after the
   zero-phase 8th-order comparison low-pass, its cutoff at 1.5 times the tooth-pass
   frequency (at least 400 Hz, as the paper; at most 1 kHz, the top of the sweep), the
   dynamometer also through the observer's own low-pass (the default of
   :func:`~cutforce.evaluation.error_std`).

The Kalman observer runs on the identified chain; per speed it falls back to MEDOB where
MEDOB's output on the force-free sweep around the tooth pass is smaller (the chain then
misses something there; recorded as such), and at every speed where the identification
left the inertia split undetermined (J_r or M_t with σ above half its value: the chain is
then a guess, and the force-free output need not show it: on ``family-0-16``, M_t
6.1 ± 38 kg against 44 kg true, it preferred Kalman, which then erred by 86 N at the
resonance against MEDOB's 30 N), or the extra current lag (τ with σ above half its value
and above a sample period: the observer's timing is then a guess; on ``family-0-6``, τ
183 ± 105 µs against 7 µs true, Kalman erred by 7.1 N above the resonance against MEDOB's
1.5 N). Members run as independent tasks
(:func:`cutforce.batch.map_tasks`).
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cutforce.estimation import (
    DEFAULT_DESIGN,
    DISCARD_RUNS,
    EstimatorDesign,
    EstimatorSettings,
    build_friction_map,
)
from cutforce.estimation.calibration import (
    band_cutoff,
    calibrate_observer,
    calibration_band,
    choose_observer,
)
from cutforce.evaluation import error_std
from cutforce.identification.select import (
    LUMPED,
    UNDETERMINED_SPLIT,
    determined,
    identify_stage,
)
from cutforce.machine import Machine
from cutforce.observers import make_observer
from cutforce.simulation import StageConfig, catalog_machine, load_preset, simulate
from cutforce.simulation.family import family_name
from cutforce.stage import StageParameters
from cutforce.studies.common import IDLE_RUNS
from cutforce.studies.reference import reference_stage, true_lumped

if TYPE_CHECKING:
    from cutforce.observers.base import ForceEstimate

__all__ = [
    "ROBUSTNESS_METHODS",
    "SPEED_LABELS",
    "MemberRecord",
    "RobustnessRecord",
    "RobustnessResult",
    "comparison_cutoff",
    "robustness_study",
]

ROBUSTNESS_METHODS: tuple[str, ...] = ("medob", "kalman")
SPEED_LABELS: tuple[str, ...] = ("below", "near", "at", "above")
#: Default full-engagement time per cut [s] (shorter than a preset's: 120 cuts per study).
DEFAULT_CUT_DURATION = 0.4


def comparison_cutoff(tooth_pass_frequency: float) -> float:
    """Cutoff [Hz] of the comparison low-pass: 1.5 × tooth pass, within [400, 1000] Hz."""
    return band_cutoff(tooth_pass_frequency)


@dataclass(frozen=True)
class RobustnessRecord:
    """One member, spindle speed and method: identified against reference.

    Parameters
    ----------
    member : str
        Preset name (``family-<seed>-<k>``: reruns by name).
    first_resonance : float
        The member's first resonance [Hz] (truth; places the speeds).
    spindle_speed : float
        [min⁻¹].
    speed_label : str
        ``below``, ``near``, ``at`` or ``above`` the first resonance.
    tooth_pass_frequency, comparison_cutoff : float
        [Hz].
    method : str
        ``medob`` or ``kalman``.
    estimator : str
        What the identified case ran: the method, or ``medob`` where Kalman fell back.
    error_identified, error_reference : float
        Error std [N] with identified (and calibrated) parameters and with the truth.
    error_unguarded : float
        Kalman on the identified chain without the fall-back [N] (NaN for MEDOB).
    force_free : dict of str to float
        What the fall-back compared: each observer's output [N] on the force-free sweep in
        the band around this tooth pass (:func:`choose_observer`); empty where it did not
        ask (MEDOB cases, an undetermined split or lag, another fall-back rule).
    """

    member: str
    first_resonance: float
    spindle_speed: float
    speed_label: str
    tooth_pass_frequency: float
    comparison_cutoff: float
    method: str
    estimator: str
    error_identified: float
    error_reference: float
    error_unguarded: float = math.nan
    force_free: dict[str, float] = field(default_factory=dict)

    @property
    def ratio(self) -> float:
        """error_identified / error_reference."""
        return self.error_identified / self.error_reference

    def to_dict(self) -> dict[str, Any]:
        """Return the record as a JSON-serialisable dictionary (ratio included)."""
        return {**asdict(self), "ratio": self.ratio}


@dataclass(frozen=True)
class MemberRecord:
    """What identification found on one member, against the truth.

    Parameters
    ----------
    member, description : str
        Preset name and its description.
    modes : tuple of float
        True resonances of the free chain [Hz].
    model, reason : str
        The chosen model and why.
    lumped, uncertainties, truth : dict of str to float
        Identified lumped values, their total 1σ, and the true values (:data:`LUMPED`).
    correlation : dict of str to float
        ``tau_motor``, ``tau_table``: correlation of τ with T_a and T_b.
    calibration : dict
        The candidate the calibration chose, its and the identified model's force-free
        error, and its J_r, M_t, T_a, T_b (empty without calibration).
    chain_complete : bool
        False when the identified model leaves modes of the band to higher-mode factors
        (the Kalman observer's chain misses them).
    seconds : float
        Wall-clock time of the member [s].
    """

    member: str
    description: str
    modes: tuple[float, ...]
    model: str
    reason: str
    lumped: dict[str, float]
    uncertainties: dict[str, float]
    truth: dict[str, float]
    correlation: dict[str, float]
    calibration: dict[str, Any]
    chain_complete: bool
    seconds: float

    def covered(self, k: float = 2.0) -> dict[str, bool]:
        """Whether each true lumped value lies within ``k`` σ of the identified one."""
        return {name: abs(self.lumped[name] - self.truth[name]) <= k * self.uncertainties[name]
                for name in LUMPED}

    def determined(self, limit: float = UNDETERMINED_SPLIT) -> dict[str, bool]:
        """Whether each lumped value's σ is at most ``limit`` times the value.

        A σ above it covers almost anything (``family-0-0``'s dead times once had σ = 4.4 s
        from a singular Jacobian), so the coverage is also reported without those.
        """
        return {name: determined(self.lumped[name], self.uncertainties[name], limit)
                for name in LUMPED}

    def to_dict(self) -> dict[str, Any]:
        """Return the record as a JSON-serialisable dictionary."""
        return {**asdict(self), "modes": list(self.modes), "covered": self.covered(),
                "determined": self.determined()}


@dataclass(frozen=True)
class RobustnessResult:
    """All cases of a robustness study.

    Parameters
    ----------
    records : tuple of RobustnessRecord
        Per member, speed and method.
    members : tuple of MemberRecord
        Per member.
    seed : int
        Family seed (members ``family-<seed>-0`` …) and base seed of every run.
    cut_duration : float
        Full-engagement time per cut [s].
    fractional_delay, calibrate : bool
        The estimator options of the study.
    failures : tuple of str
        Members whose chain failed, with the error (counted against every target).
    elapsed : float
        Wall-clock time [s] (informational).
    """

    records: tuple[RobustnessRecord, ...]
    members: tuple[MemberRecord, ...]
    seed: int
    cut_duration: float
    fractional_delay: bool
    calibrate: bool
    failures: tuple[str, ...] = ()
    elapsed: float = field(default=0.0, compare=False)

    def errors(self, method: str, which: str = "identified") -> np.ndarray:
        """Error std [N] of every case of ``method`` (``identified``/``reference``)."""
        return np.array([getattr(r, f"error_{which}") for r in self.records
                         if r.method == method])

    def ratio_distribution(self, method: str) -> dict[str, float]:
        """Quantiles of identified/reference of ``method``: min, 10 %, median, 90 %, max."""
        ratio = np.array([r.ratio for r in self.records if r.method == method])
        q = np.quantile(ratio, [0.0, 0.1, 0.5, 0.9, 1.0])
        return dict(zip(("min", "q10", "median", "q90", "max"), map(float, q), strict=True))

    def coverage(self, k: float = 2.0) -> dict[str, float]:
        """Fraction of members whose true value lies within ``k``σ, per quantity and overall."""
        hits = {name: [m.covered(k)[name] for m in self.members] for name in LUMPED}
        out = {name: float(np.mean(v)) for name, v in hits.items()}
        out["all"] = float(np.mean([x for v in hits.values() for x in v]))
        return out

    def determined_coverage(self, k: float = 2.0) -> dict[str, float]:
        """Coverage over the parameters whose σ is informative (:meth:`MemberRecord.determined`).

        Returns ``coverage`` (fraction within ``k``σ among them), ``determined`` (how many)
        and ``parameters`` (how many in all).
        """
        pairs = [(m.covered(k)[name], m.determined()[name]) for m in self.members
                 for name in LUMPED]
        hits = [c for c, d in pairs if d]
        return {"coverage": float(np.mean(hits)) if hits else math.nan,
                "determined": float(len(hits)), "parameters": float(len(pairs))}

    def targets(self) -> dict[str, Any]:
        """Return the issue's targets as measured: the figures and whether each is met."""
        medob = [r for r in self.records if r.method == "medob"]
        ok_medob = [r.error_identified <= 1.5 * r.error_reference
                    or (r.error_reference < 0.6 and r.error_identified <= r.error_reference + 0.3)
                    for r in medob]
        med = self.ratio_distribution("medob")
        pairs = {(r.member, r.spindle_speed): r for r in medob}
        kalman = [r for r in self.records if r.method == "kalman"]
        excess = np.array([k.error_identified - pairs[(k.member, k.spindle_speed)]
                           .error_identified for k in kalman])
        cov = self.coverage()
        return {
            "medob_ratio_median": med["median"],
            "medob_ratio_max": med["max"],
            "medob_cases_within": float(np.mean(ok_medob)),
            "medob_median_met": med["median"] <= 1.2,
            "medob_worst_met": bool(all(ok_medob)) and not self.failures,
            "kalman_minus_medob_max": float(excess.max()),
            "kalman_minus_medob_median": float(np.median(excess)),
            "kalman_never_worse_met": bool(excess.max() <= 0.2),
            "kalman_better_median_met": bool(np.median(self.errors("kalman"))
                                             < np.median(self.errors("medob"))),
            "coverage_2sigma": cov["all"],
            "coverage_met": cov["all"] >= 0.9,
            "failed_members": len(self.failures),
        }

    def to_records(self) -> list[dict[str, Any]]:
        """Return one JSON-serialisable dictionary per case (study facts included)."""
        common = {"study": "robustness", "seed": self.seed, "cut_duration": self.cut_duration,
                  "fractional_delay": self.fractional_delay, "calibrate": self.calibrate}
        return [{**common, **r.to_dict()} for r in self.records]


@dataclass(frozen=True)
class _Job:
    member: str
    seed: int
    cut_duration: float
    methods: tuple[str, ...]
    design: EstimatorDesign
    fractional_delay: bool
    calibrate: bool
    kalman_fallback: str


#: Design bandwidths [Hz] the Kalman observer tries in turn: above the mode of a structure
#: beyond the table the force is invisible to the encoders and the default is out of reach.
KALMAN_BANDWIDTHS = (2000.0, 1400.0, 1000.0, 700.0)


def _settings(method: str, machine: Machine, job: _Job) -> EstimatorSettings:
    """Return the settings of one estimator in the study: lag compensation, catalog encoders."""
    return EstimatorSettings.for_machine(machine, method, True, job.design)


def _kalman_cutoff(stage: StageParameters, machine: Machine, job: _Job) -> float:
    """Return the highest of :data:`KALMAN_BANDWIDTHS` the Kalman design reaches."""
    from cutforce.observers.kalman import KalmanObserver

    options = {**_settings("kalman", machine, job).observer_options(),
               "fractional_delay": job.fractional_delay}
    for cutoff in KALMAN_BANDWIDTHS:
        options["cutoff"] = cutoff
        try:
            KalmanObserver(stage, chain=stage.chain,
                           sample_period=machine.signals.sample_period or 50e-6, **options)
        except ValueError:
            continue
        return cutoff
    raise ValueError(f"no Kalman design bandwidth in {KALMAN_BANDWIDTHS} Hz is reachable")


def _extra(method: str, stage: StageParameters, machine: Machine, job: _Job) -> dict[str, Any]:
    """Observer options on top of the settings' (fractional delay; Kalman's chain, band)."""
    options: dict[str, Any] = {"fractional_delay": job.fractional_delay}
    if method == "kalman":
        options["chain"] = stage.chain
        options["cutoff"] = _kalman_cutoff(stage, machine, job)
    return options


def _options(method: str, stage: StageParameters, machine: Machine, job: _Job) -> dict[str, Any]:
    """Observer options of one estimator in the study (without friction map and period)."""
    return {**_settings(method, machine, job).observer_options(),
            **_extra(method, stage, machine, job)}


def _estimate(method: str, stage: StageParameters, idle: list, cut, machine: Machine,
              job: _Job) -> ForceEstimate:
    """One estimator of the study on ``cut``: its friction map from ``idle``, no truth."""
    settings, extra = _settings(method, machine, job), _extra(method, stage, machine, job)
    fmap = build_friction_map(idle, stage, settings, discard=DISCARD_RUNS, **extra)
    observed = cut.without_truth()
    observer = make_observer(method, stage, friction=fmap, sample_period=observed.sample_period,
                             **{**settings.observer_options(), **extra})
    return observer.estimate(observed)


def _score(method: str, stage: StageParameters, idle: list, cut, machine: Machine, job: _Job,
           cutoff: float) -> float:
    return error_std(_estimate(method, stage, idle, cut, machine, job),
                     tuple(cut.meta.extra["cut_window"]), cutoff=cutoff)


def _kalman_choice(
    job: _Job, sweep, stages: dict[str, StageParameters], machine, band: tuple[float, float],
    chain_complete: bool, model_known: bool,
) -> tuple[str, dict[str, float]]:  # fmt: skip
    """Which estimator the Kalman case runs (itself, or MEDOB as its fall-back), and why.

    Either fall-back also takes MEDOB where the sweep left the inertia split or the extra
    lag undetermined (:meth:`~cutforce.identification.select.Identification.undetermined`,
    :meth:`~cutforce.identification.select.Identification.undetermined_lag`). The second
    item holds the force-free outputs compared (empty if none were).
    """
    if job.kalman_fallback == "none":
        return "kalman", {}
    if not model_known:
        return "medob", {}
    if job.kalman_fallback == "chain":
        return ("kalman" if chain_complete else "medob"), {}
    observers = {m: make_observer(m, stages[m], sample_period=sweep.sample_period,
                                  **_options(m, stages[m], machine, job))
                 for m in ("kalman", "medob")}
    return choose_observer(observers, sweep, band)


def _seed(seed: int, index: int, spindle_speed: float, run: int) -> int:
    """Seed of one simulated run of one member (0, 0.0 for its sweep): distinct and stable."""
    entropy = [int(seed), int(index), round(spindle_speed), int(run)]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def _band(config: StageConfig) -> tuple[float, float]:
    """Calibration band of a member: its tooth-pass range and the comparison band."""
    return calibration_band([s / 60.0 * config.cutting.flutes
                             for s in config.cutting.spindle_speeds])


def _run_member(job: _Job) -> tuple[MemberRecord, list[RobustnessRecord]]:
    """Run the whole chain on one member (module docstring)."""
    t_start = time.perf_counter()
    config = load_preset(job.member)
    machine = catalog_machine(config)
    index = int(job.member.rsplit("-", 1)[1])
    sweep = simulate(config, "sweep", seed=_seed(job.seed, index, 0.0, 0)).without_truth()
    ident = identify_stage(sweep, machine)
    stage = ident.to_stage()
    medob_stage = stage
    calibration: dict[str, float] = {}
    if job.calibrate:
        cal = calibrate_observer(sweep, ident, _band(config))
        medob_stage = cal.stage
        calibration = {
            "chosen": ident.candidates[cal.chosen].label,
            "force_free_error": cal.errors[cal.chosen],
            "identified_force_free_error": cal.identified_error,
            "motor_inertia": cal.stage.motor_inertia, "table_mass": cal.stage.table_mass,
            "motor_dead_time": cal.stage.motor_dead_time,
            "table_dead_time": cal.stage.table_dead_time,
        }
    chain_complete = ident.fit.spec is None or ident.fit.spec.n_extra == 0
    model_known = not ident.undetermined() and not ident.undetermined_lag()
    stages = {"medob": medob_stage, "kalman": stage}
    reference = reference_stage(config)
    f1 = float(config.plant.chain().resonance_frequencies()[0])
    records = []
    for label, speed in zip(SPEED_LABELS, config.cutting.spindle_speeds, strict=True):
        idle = [simulate(config, "idle", spindle_speed=speed, run=k, duration=job.cut_duration,
                         seed=_seed(job.seed, index, speed, k)).without_truth()
                for k in range(1, IDLE_RUNS + 1)]
        cut = simulate(config, "cut", spindle_speed=speed, run=IDLE_RUNS + 1,
                       duration=job.cut_duration, seed=_seed(job.seed, index, speed, IDLE_RUNS + 1))
        tooth = speed / 60.0 * config.cutting.flutes
        cutoff = comparison_cutoff(tooth)
        errors: dict[str, float] = {}
        for method in job.methods:
            errors[method] = _score(method, stages[method], idle, cut, machine, job, cutoff)
            ref = _score(method, reference, idle, cut, machine, job, cutoff)
            used, unguarded, compared = method, math.nan, {}
            if method == "kalman":
                unguarded = errors[method]
                used, compared = _kalman_choice(job, sweep, stages, machine,
                                                calibration_band([tooth]), chain_complete,
                                                model_known)  # fmt: skip
                if used == "medob":
                    errors[method] = (errors["medob"] if "medob" in errors else _score(
                        "medob", medob_stage, idle, cut, machine, job, cutoff))
            records.append(RobustnessRecord(
                job.member, f1, float(speed), label, tooth, cutoff, method, used,
                errors[method], ref, unguarded, compared,
            ))
    truth = true_lumped(config, machine)
    member = MemberRecord(
        member=job.member,
        description=config.description,
        modes=tuple(float(f) for f in config.plant.chain().resonance_frequencies()),
        model=ident.fit.spec.label() if ident.fit.spec is not None else ident.fit.model,
        reason=ident.reason,
        lumped=dict(ident.lumped),
        uncertainties=dict(ident.uncertainties),
        truth=truth,
        correlation={
            "tau_motor": ident.correlation("lag_time_constant", "motor_dead_time"),
            "tau_table": ident.correlation("lag_time_constant", "table_dead_time"),
        },
        calibration=calibration,
        chain_complete=chain_complete,
        seconds=time.perf_counter() - t_start,
    )
    return member, records


@contextlib.contextmanager
def _one_blas_thread_per_worker() -> Iterator[None]:
    """Start worker processes with single-threaded BLAS (one task per core already).

    The fits' SVDs would otherwise start a BLAS thread per core in every worker; on a
    shared 2-core machine that oversubscription made identification eight times slower.
    Only the environment the workers inherit is touched, and restored afterwards.
    """
    names = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    saved = {k: os.environ.get(k) for k in names}
    for k in names:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def robustness_study(
    n_stages: int = 30,
    seed: int = 0,
    *,
    cut_duration: float = DEFAULT_CUT_DURATION,
    methods: Sequence[str] = ROBUSTNESS_METHODS,
    design: EstimatorDesign = DEFAULT_DESIGN,
    fractional_delay: bool = False,
    calibrate: bool = True,
    kalman_fallback: str = "output",
    first_member: int = 0,
    serial: bool = False,
    scheduler: str | None = None,
    progress: Callable[[float], None] | None = None,
) -> RobustnessResult:
    """Rate identified against reference estimators on ``n_stages`` family members.

    Parameters
    ----------
    n_stages : int
        Members ``family-<seed>-<first_member>`` … of the family.
    seed : int
        Family seed, and base seed of every simulated run.
    cut_duration : float
        Full-engagement time per idling run and cut [s].
    methods : sequence of str
        Among ``medob`` and ``kalman``.
    design : EstimatorDesign
        Observer LPF and friction-map choices.
    fractional_delay : bool
        Fractional dead times in every estimator (identified and reference alike).
    calibrate : bool
        Calibrate MEDOB on the force-free sweep in the member's tooth-pass band.
    kalman_fallback : {"output", "chain", "none"}
        When the Kalman case runs MEDOB instead: per speed, where MEDOB's force-free output
        on the sweep around the tooth pass is smaller
        (:func:`~cutforce.estimation.calibration.choose_observer`); where the identified
        chain misses modes of the band; never. The first two also fall back where the
        sweep left J_r or M_t undetermined (σ above half the value), or the extra lag τ
        (σ above half of τ and above a sample period).
    first_member : int
        Index of the first member.
    serial, scheduler
        How the member tasks run (:func:`cutforce.batch.map_tasks`).
    progress : callable, optional
        Called with the fraction of members done.

    Returns
    -------
    RobustnessResult
    """
    from cutforce.batch import map_tasks  # deferred: dask only for the batch

    if n_stages < 1:
        raise ValueError(f"n_stages must be >= 1, got {n_stages}")
    if not cut_duration > 0:
        raise ValueError(f"cut_duration must be positive, got {cut_duration}")
    if kalman_fallback not in ("output", "chain", "none"):
        raise ValueError(f"kalman_fallback must be 'output', 'chain' or 'none', got"
                         f" {kalman_fallback!r}")
    unknown = sorted(set(methods) - set(ROBUSTNESS_METHODS))
    if unknown:
        raise ValueError(f"unknown methods {unknown}; choose from {list(ROBUSTNESS_METHODS)}")
    t_start = time.perf_counter()
    jobs = [
        _Job(family_name(seed, k), seed, float(cut_duration), tuple(methods), design,
             bool(fractional_delay), bool(calibrate), kalman_fallback)
        for k in range(first_member, first_member + n_stages)
    ]
    with _one_blas_thread_per_worker():
        outcomes = map_tasks(_run_member, jobs, scheduler, serial=serial, progress=progress,
                             return_exceptions=True)
    done = [o for o in outcomes if not isinstance(o, BaseException)]
    failures = tuple(f"{job.member}: {type(o).__name__}: {o}" for job, o in
                     zip(jobs, outcomes, strict=True) if isinstance(o, BaseException))
    members = tuple(m for m, _ in done)
    records = tuple(r for _, recs in done for r in recs)
    return RobustnessResult(records, members, seed, float(cut_duration),
                            bool(fractional_delay), bool(calibrate), failures,
                            elapsed=time.perf_counter() - t_start)
