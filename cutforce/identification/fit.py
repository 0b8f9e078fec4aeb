"""Automatic fit of the stage model to the measured FRFs (bounded nonlinear least squares).

The paper fitted by trial and error in three steps (mechanics, then ω_comp, then dead
times; Section 5.2). Here the same steps give the starting point and one joint fit ends::

    1. mechanics from the FRF features (:mod:`.features`): mass line → M_tot; for a dual
       inertia the first dip f_a and peak f_r of R·α_m/F_m give J = M_tot (f_a/f_r)²,
       M_t = M_tot − J, K_r = M_t (2π f_a)²; for a chain the first N−1 pairs go through
       :func:`~cutforce.models.chain.chain_from_frequencies`; further pairs start
       higher-mode factors (:mod:`.model`)
    2. damping: the best of a few damping ratios on the log-magnitude alone
    3. dead times from the phase slope away from the modes; then τ = 1/ω_comp, T_a, T_b
       and the ground dampers with the mechanics held
    4. all parameters together

Residuals (per bin of the usable band, for both responses) are the complex log-ratio of
model and measurement — log-magnitude [Np] and wrapped phase [rad] — weighted by
``sqrt(γ²/(1−γ²))``, the inverse standard deviation of a log-FRF bin with coherence γ²
(up to the number of averages), with γ² capped at :data:`COHERENCE_CAP`: where noise
vanishes the bins count alike and model error, not noise, sets the scale. Uncertainties are
one standard deviation from the Jacobian at the solution, ``cov = s² (JᵀJ)⁻¹`` with ``s²``
the residual variance per degree of freedom; parameters that end on a bound get none
(NaN). They describe the scatter of the data around the model, not structural model
error (friction, which a linear model only mimics as damping).

Frequency weighting: ``"log"`` (default) weights each bin by its share of a log-frequency
axis, so that each decade counts alike, as on a Bode plot — the mass line below the modes
weighs as much as the modes; ``"uniform"`` counts every Welch bin alike (the dense bins
above the modes dominate).
"""

from __future__ import annotations

import math

import numpy as np

from cutforce.identification.features import Features, find_features, phase_slope
from cutforce.identification.frf import FRF
from cutforce.identification.model import (
    MAX_DEAD_TIME,
    MAX_LAG_TIME_CONSTANT,
    ModelSpec,
    chain_spec,
    dual_spec,
)
from cutforce.identification.problem import FitProblem
from cutforce.identification.result import FitResult, build_result
from cutforce.machine import Machine
from cutforce.models.chain import chain_from_frequencies

__all__ = ["COHERENCE_CAP", "fit_frf"]

#: Coherence above which bins are weighted alike.
COHERENCE_CAP = 0.999
#: Damping ratios tried for the starting point.
_ZETA_GRID = (0.003, 0.01, 0.02, 0.04, 0.08, 0.15)
#: Range of masses and stiffnesses around their starting values (factor).
_MASS_RANGE = 100.0
#: Range of higher-mode frequencies around their starting values (factor).
_MODE_RANGE = 1.5
_TIME_SCALE = 1e-3
_ZETA_SCALE = 0.01
_STEP3 = ("motor_damping", "table_damping", "lag_time_constant",
              "motor_dead_time", "table_dead_time")
#: Range and start of ζ of a second-order extra current lag.
_LAG_DAMPING_RANGE = (0.3, 3.0)
_LAG_DAMPING_START = 0.8
#: Range of a fitted current-loop time constant around the catalog's (factor).
_CURRENT_LOOP_RANGE = 3.0


def _weights(coherence: np.ndarray, frequency: np.ndarray, weighting: str) -> np.ndarray:
    g = np.clip(coherence, 1e-6, COHERENCE_CAP)
    w = np.sqrt(g / (1.0 - g))
    if weighting == "log":
        share = np.gradient(np.log(frequency))
        w = w * np.sqrt(share / share.mean())
    elif weighting != "uniform":
        raise ValueError(f"frequency_weighting must be 'uniform' or 'log', got {weighting!r}")
    return w


def _spring_indices(spec: ModelSpec) -> list[int]:
    if spec.kind == "dual":
        return [spec.index("spring_damping")]
    return [spec.index(f"spring_damping_{i}") for i in range(1, spec.n_masses)]


def _zeta_indices(spec: ModelSpec) -> list[int]:
    start = spec.n_mechanics
    return [start + 6 * k + q for k in range(spec.n_extra) for q in (3, 4, 5)]


def _critical(spec: ModelSpec, p: np.ndarray) -> np.ndarray:
    """Critical damping 2·sqrt(k μ) of each spring with its two neighbours [N·s/m]."""
    mech = spec.mechanics(p)
    m, k = mech["masses"], mech["stiffnesses"]
    mu = m[:-1] * m[1:] / (m[:-1] + m[1:])
    return 2.0 * np.sqrt(k * mu)


def _problem(frf: FRF, machine: Machine, spec: ModelSpec, p0: np.ndarray,
             weighting: str) -> FitProblem:
    band = frf.in_band
    f = frf.frequency[band]
    if f.size < spec.size + 5:
        raise ValueError(
            f"the usable band {frf.band[0]:.4g}–{frf.band[1]:.4g} Hz holds {f.size} bins;"
            f" at least {spec.size + 5} are needed to fit {spec.size} parameters"
        )
    n = spec.size
    scale = np.ones(n)
    scale[_spring_indices(spec)] = _critical(spec, p0)
    ground = spec.rigid_mass(p0) * 2.0 * math.pi * f[0]  # a damper giving 45° at f[0]
    scale[spec.index("motor_damping")] = ground
    scale[spec.index("table_damping")] = ground
    scale[_zeta_indices(spec)] = _ZETA_SCALE
    for name in _STEP3[2:]:
        scale[spec.index(name)] = _TIME_SCALE
    lower, upper = np.zeros(n), np.full(n, np.inf)
    x0 = np.log(np.where(spec.log, p0, 1.0))
    span = np.full(n, math.log(_MASS_RANGE))
    span[spec.n_mechanics : spec.n_mechanics + 6 * spec.n_extra] = math.log(_MODE_RANGE)
    lower[spec.log] = (x0 - span)[spec.log]
    upper[spec.log] = (x0 + span)[spec.log]
    upper[_zeta_indices(spec)] = 1.0 / _ZETA_SCALE
    upper[spec.index("lag_time_constant")] = MAX_LAG_TIME_CONSTANT / _TIME_SCALE
    upper[spec.index("motor_dead_time")] = MAX_DEAD_TIME / _TIME_SCALE
    upper[spec.index("table_dead_time")] = MAX_DEAD_TIME / _TIME_SCALE
    if spec.lag_order == 2:  # ζ of a second-order extra lag, on its own scale
        lower[spec.index("lag_damping")] = _LAG_DAMPING_RANGE[0]
        upper[spec.index("lag_damping")] = _LAG_DAMPING_RANGE[1]
    if spec.free_current_loop:  # 1/ω_cc within a factor of the catalog's design
        i = spec.index("current_loop_time_constant")
        scale[i] = _TIME_SCALE
        design = 1.0 / machine.omega_cc if math.isfinite(machine.omega_cc) else 0.0
        lower[i] = design / _CURRENT_LOOP_RANGE / _TIME_SCALE
        upper[i] = (design * _CURRENT_LOOP_RANGE if design > 0 else MAX_LAG_TIME_CONSTANT) / (
            _TIME_SCALE)
    return FitProblem(
        spec, f, frf.table[band], frf.motor[band],
        _weights(frf.table_coherence[band], f, weighting),
        _weights(frf.motor_coherence[band], f, weighting),
        frf.sample_period, machine.omega_cc, scale, lower, upper,
        frf.skew.value if frf.skew is not None and frf.skew.held else None,
    )


def _with_zeta(spec: ModelSpec, p: np.ndarray, zeta: float) -> np.ndarray:
    """Set every spring damper and higher-mode damping ratio to ``zeta``."""
    q = p.copy()
    q[_spring_indices(spec)] = zeta * _critical(spec, p)
    q[_zeta_indices(spec)] = zeta
    return q


def _mechanics_start(spec: ModelSpec, features: Features, machine: Machine) -> np.ndarray:
    """Step 1: masses, stiffnesses and higher-mode frequencies from the features."""
    p = np.zeros(spec.size)
    total = features.rigid_mass
    anti, res = features.modelled
    if spec.kind == "dual":
        motor_mass = total * (anti[0] / res[0]) ** 2  # ω_r²/ω_a² = 1 + M_t/J
        p[0], p[1] = motor_mass, total - motor_mass
        p[2] = p[1] * (2.0 * math.pi * anti[0]) ** 2  # ω_a² = K_r/M_t
    else:
        n, r2 = spec.n_masses, machine.R**2
        lead = machine.screw_lead
        unit, _ = chain_from_frequencies(res, anti, lead, 1.0)
        share = unit[1:].sum() / (unit[0] / r2 + unit[1:].sum())
        inertias, stiffnesses = chain_from_frequencies(res, anti, lead, share * total)
        p[0], p[1:n] = inertias[0] / r2, inertias[1:]
        p[n : 2 * n - 1] = stiffnesses
    if spec.lag_order == 2:
        p[spec.index("lag_damping")] = _LAG_DAMPING_START
    if spec.free_current_loop:
        p[spec.index("current_loop_time_constant")] = (
            1.0 / machine.omega_cc if math.isfinite(machine.omega_cc) else 0.0)
    start = spec.n_mechanics
    k0 = features.n_modelled
    for k, f_t in enumerate(features.extra_table_zeros()):
        p[start + 6 * k : start + 6 * k + 3] = (
            features.resonances[k0 + k], features.antiresonances[k0 + k], f_t
        )
    return p


def _lag_start(problem: FitProblem, p: np.ndarray, features: Features) -> np.ndarray:
    """Step 3a: dead times from the phase slope away from the modes (τ = 0 for now)."""
    spec = problem.spec
    f = problem.frequency
    mt, mm = spec.measured_response(p, f, problem.sample_period, problem.omega_cc)
    away = (f < 0.85 * features.antiresonances[0]) | (f > 1.15 * features.resonances[-1])
    if np.count_nonzero(away) < 5:
        away = np.ones(f.size, dtype=bool)
    q = p.copy()
    q[spec.index("motor_dead_time")] = phase_slope(
        f[away], problem.motor[away] / mm[away], problem.w_motor[away] ** 2
    )
    q[spec.index("table_dead_time")] = phase_slope(
        f[away], problem.table[away] / mt[away], problem.w_table[away] ** 2
    )
    return q


def fit_frf(
    frf: FRF,
    machine: Machine,
    *,
    model: str = "dual",
    n_masses: int | None = None,
    table_index: int = 1,
    frequency_weighting: str = "log",
    lag_order: int = 1,
) -> FitResult:
    """Fit the dual-inertia (or N-mass chain) model with lags to measured FRFs.

    Parameters
    ----------
    frf : FRF
        Measured responses and their usable band (:func:`~.frf.estimate_frf`).
    machine : Machine
        Catalog values: K_t and lead (already in the FRF's F_m), ω_cc (held fixed).
    model : {"dual", "chain", "auto"}
        Model family (see :mod:`.model`); ``auto`` takes a chain with one mass more than
        the antiresonance/resonance pairs found in the usable band (dual for one pair): a
        rule on one FRF, without validation. :func:`~.select.identify` with
        ``model="auto"`` (and ``cutforce identify``) chooses the model by held-out
        validation instead (:func:`~.select.identify_stage`).
    n_masses : int, optional
        Number of masses of the chain (default 3); must be 2 (or None) for ``dual``;
        ignored for ``auto``.
    table_index : int
        Chain element the linear encoder reads (default 1, the element after the motor).
    frequency_weighting : {"uniform", "log"}
        Weight per Welch bin or per log-frequency (module docstring).
    lag_order : {1, 2}
        Order of the extra current lag (:mod:`.model`).

    Returns
    -------
    FitResult

    Raises
    ------
    ValueError
        On an unknown model, a band without the needed antiresonance/resonance pairs, or
        too few bins.
    """
    if model == "auto":
        # as many masses as the usable band shows antiresonance/resonance pairs, plus one:
        # a dual-inertia fit of a stage with more modes distorts the inertia split that
        # the observers rely on (the first two modes pull Mt away from the table mass)
        pairs = find_features(frf, machine.omega_cc, n_pairs=1).antiresonances.size
        model, n_masses = ("dual", 2) if pairs <= 1 else ("chain", pairs + 1)
    if model == "dual":
        if n_masses not in (None, 2):
            raise ValueError(f"the dual-inertia model has 2 masses, got n_masses={n_masses}")
        n_masses = 2
    elif model == "chain":
        n_masses = 3 if n_masses is None else int(n_masses)
        chain_spec(n_masses, table_index)  # validates n_masses and table_index
    else:
        raise ValueError(f"model must be 'dual', 'chain' or 'auto', got {model!r}")

    features = find_features(frf, machine.omega_cc, n_pairs=n_masses - 1)
    if model == "dual":
        spec = dual_spec(features.n_extra, lag_order)
    else:
        spec = chain_spec(n_masses, table_index, features.n_extra, lag_order)
    problem, p = start_fit(frf, machine, spec, features, frequency_weighting)
    # step 4: everything
    p, res = problem.solve(p, np.ones(spec.size, dtype=bool))
    return build_result(problem, p, res, features, frf, machine)


def _lag_grid(problem: FitProblem, p: np.ndarray) -> np.ndarray:
    """Return the best start of (T_a, T_b) on a grid of 100 µs steps up to 2 ms.

    A phase-slope start fails when the band away from the modes is two short stretches far
    apart (a stage with modes across most of the band); the grid finds the right basin. The
    motor and table residuals depend on one dead time each, so each is searched alone.
    """
    spec = problem.spec
    grid = np.arange(0.0, 2.0e-3 + 1e-9, 100e-6)
    q = p.copy()
    ia, ib = spec.index("motor_dead_time"), spec.index("table_dead_time")
    q[ia] = q[ib] = 0.0
    mt, mm = spec.measured_response(q, problem.frequency, problem.sample_period,
                                    problem.omega_cc)
    shift = np.exp(-2j * math.pi * grid[:, None] * problem.frequency[None, :])
    for index, model, measured, weight in ((ia, mm, problem.motor, problem.w_motor),
                                           (ib, mt, problem.table, problem.w_table)):
        e = np.log(model[None, :] * shift / measured[None, :])  # as the residual forms it
        cost = np.sum(weight[None, :] ** 2 * (e.real**2 + e.imag**2), axis=1)
        q[index] = grid[int(np.argmin(cost))]
    return q


def start_fit(
    frf: FRF,
    machine: Machine,
    spec: ModelSpec,
    features: Features,
    frequency_weighting: str = "log",
    max_nfev: int | None = None,
    lag_grid: bool = False,
) -> tuple[FitProblem, np.ndarray]:
    """Run steps 1–3 of the fit (module docstring): return the problem and the start vector.

    ``max_nfev`` caps the evaluations of step 3 (default: see :meth:`FitProblem.solve`);
    ``lag_grid`` also tries a grid of dead times before step 3 and starts from whichever of
    it and the phase-slope start fits better.
    """
    p0 = _mechanics_start(spec, features, machine)
    problem = _problem(frf, machine, spec, p0, frequency_weighting)
    # step 2: damping ratio on the magnitude (independent of the dead times)
    costs = []
    for zeta in _ZETA_GRID:
        r = problem.residual(_with_zeta(spec, p0, zeta), magnitude_only=True)
        costs.append(float(r @ r))
    p = _with_zeta(spec, p0, _ZETA_GRID[int(np.argmin(costs))])
    # step 3: lags and ground dampers with the mechanics held
    slope = _lag_start(problem, p, features)
    p = slope
    if lag_grid:
        gridded = _lag_grid(problem, slope)
        r_slope, r_grid = problem.residual(slope), problem.residual(gridded)
        p = gridded if r_grid @ r_grid < r_slope @ r_slope else slope
    if problem.skew is not None:  # start on the measured skew, from either dead time
        ia, ib = spec.index("motor_dead_time"), spec.index("table_dead_time")
        starts = [p.copy(), p.copy()]
        starts[0][ib] = max(p[ia] + problem.skew, 0.0)
        starts[1][ia] = max(p[ib] - problem.skew, 0.0)
        p = min(starts, key=lambda q: float(np.sum(problem.residual(q) ** 2)))
    lag_free = np.zeros(spec.size, dtype=bool)
    lag_free[[spec.index(name) for name in _STEP3]] = True
    if spec.lag_order == 2:
        lag_free[spec.index("lag_damping")] = True
    if spec.free_current_loop:
        lag_free[spec.index("current_loop_time_constant")] = True
    p, _ = problem.solve(p, lag_free, max_nfev)
    return problem, p
