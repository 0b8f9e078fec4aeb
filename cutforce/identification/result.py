"""The fit's result: parameters with uncertainties, modes, residuals, conversions.

:class:`FitResult` reports parameters in physical SI units (the fit itself works in
table-equivalent coordinates, :mod:`.model`)::

    motor_inertia [kg·m²]   table_mass [kg]        stiffness [N/m]
    spring_damping [N·s/m]  motor_damping [N·m·s/rad]  table_damping [N·s/m]
    omega_comp [rad/s]      motor_dead_time [s]    table_dead_time [s]

(chains: ``mass_i``, ``stiffness_i``, ``spring_damping_i`` for i = 1 … N−1 instead of
``table_mass``, ``stiffness``, ``spring_damping``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from cutforce.identification.features import Features
from cutforce.identification.frf import FRF
from cutforce.identification.model import ModelSpec
from cutforce.identification.problem import FitProblem
from cutforce.machine import Machine
from cutforce.models.chain import Element, MultiMassChain, Spring
from cutforce.stage import StageParameters

__all__ = ["UNITS", "FitResult", "ResidualBand", "build_result", "unit_of"]

_NP_TO_DB = 20.0 / math.log(10.0)

UNITS: dict[str, str] = {
    "motor_inertia": "kg·m²",
    "table_mass": "kg",
    "stiffness": "N/m",
    "spring_damping": "N·s/m",
    "motor_damping": "N·m·s/rad",
    "table_damping": "N·s/m",
    "omega_comp": "rad/s",
    "omega_cc": "rad/s",
    "comp_damping": "",
    "motor_dead_time": "s",
    "table_dead_time": "s",
    "mass": "kg",
    "rigid_mass": "kg",
    "resonance": "Hz",
    "antiresonance": "Hz",
}


def unit_of(name: str) -> str:
    """Return the unit of a parameter or derived quantity name (``mass_2`` → kg)."""
    if name.startswith("mode_"):
        return "" if name.endswith("damping") else "Hz"
    base = name.rstrip("0123456789").rstrip("_")
    return UNITS.get(name, UNITS.get(base, ""))


@dataclass(frozen=True)
class ResidualBand:
    """RMS misfit of the model in one frequency band (unweighted).

    Parameters
    ----------
    f_low, f_high : float
        Band edges [Hz].
    n_bins : int
        Welch bins in the band.
    table_db, table_deg, motor_db, motor_deg : float
        RMS log-magnitude [dB] and phase [deg] error of a_t/F_m and R·α_m/F_m.
    """

    f_low: float
    f_high: float
    n_bins: int
    table_db: float
    table_deg: float
    motor_db: float
    motor_deg: float


@dataclass(frozen=True)
class FitResult:
    """Identified stage model.

    Parameters
    ----------
    model : {"dual", "chain"}
        Model family.
    n_masses, table_index : int
        Chain size and the element the linear encoder reads.
    parameters : dict of str to float
        Identified values, SI (module docstring).
    uncertainties : dict of str to float
        One standard deviation of each parameter; NaN when it ended on a bound.
    derived : dict of str to float
        ``rigid_mass`` (M_t + J_r/R²) [kg], ``resonance_i``, ``antiresonance_i`` [Hz].
    derived_uncertainties : dict of str to float
        One standard deviation of each derived value.
    resonances, antiresonances : ndarray
        Undamped modes of the fitted mechanics [Hz] (antiresonances of R·α_m/F_m), then
        those of the higher-mode factors.
    measured_resonances, measured_antiresonances : ndarray
        Peaks and dips located in the FRF that started the fit [Hz].
    residual_rms : float
        RMS of the weighted residual at the solution (dimensionless).
    bands : tuple of ResidualBand
        Misfit per octave of the usable band, then over the whole band (last entry).
    frf : FRF
        The measured responses.
    machine : Machine
        Catalog values used.
    success : bool
        Whether the optimizer reported convergence.
    message : str
        The optimizer's message.
    nfev : int
        Model evaluations of the final fit.
    vector : ndarray
        Fitted parameters in table-equivalent units, in the order of ``spec.names``.
    spec : ModelSpec
        Parameter layout.
    covariance : ndarray or None
        Covariance of ``vector`` (statistical, from the Jacobian; NaN rows and columns for
        parameters on a bound), shape (n, n).
    selection : str
        How the model was chosen: ``""`` (given by the caller) or ``"validation"``
        (:func:`~cutforce.identification.select.identify_stage`: refitting the sweep means
        selecting again).
    """

    model: str
    n_masses: int
    table_index: int
    parameters: dict[str, float]
    uncertainties: dict[str, float]
    derived: dict[str, float]
    derived_uncertainties: dict[str, float]
    resonances: np.ndarray
    antiresonances: np.ndarray
    measured_resonances: np.ndarray
    measured_antiresonances: np.ndarray
    residual_rms: float
    bands: tuple[ResidualBand, ...]
    frf: FRF = field(repr=False)
    machine: Machine = field(repr=False)
    success: bool = True
    message: str = ""
    nfev: int = 0
    vector: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    spec: ModelSpec | None = field(default=None, repr=False)
    covariance: np.ndarray | None = field(default=None, repr=False)
    selection: str = ""

    @property
    def rigid_mass(self) -> float:
        """Total mass at the table, M_t + J_r/R² [kg]."""
        return self.derived["rigid_mass"]

    @property
    def omega_comp(self) -> float:
        """Identified extra current lag [rad/s] (``inf``: none)."""
        return self.parameters["omega_comp"]

    def response(self, frequency: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fitted measured FRFs (a_t/F_m, R·α_m/F_m) at ``frequency`` [Hz], all lags included."""
        assert self.spec is not None
        f = np.asarray(frequency, dtype=float)
        return self.spec.measured_response(
            self.vector, f, self.frf.sample_period, self.machine.omega_cc
        )

    def to_chain(self) -> MultiMassChain:
        """Return the fitted mechanics as a :class:`~cutforce.models.MultiMassChain`."""
        assert self.spec is not None
        mech = self.spec.mechanics(self.vector)
        r2 = self.machine.R**2
        masses = mech["masses"]
        elements = [Element("rotary", masses[0] * r2, mech["motor_damping"] * r2, "motor")]
        for i, m in enumerate(masses[1:], start=1):
            damping = mech["table_damping"] if i == self.table_index else 0.0
            name = "table" if i == self.table_index else f"mass {i}"
            elements.append(Element("translational", float(m), float(damping), name))
        springs = [
            Spring(float(k), float(c))
            for k, c in zip(mech["stiffnesses"], mech["spring_damping"], strict=True)
        ]
        return MultiMassChain(tuple(elements), tuple(springs), self.machine.screw_lead,
                              table_index=self.table_index)

    def to_stage(self, source: str = "") -> StageParameters:
        """Stage parameters for the observers.

        A chain is lumped into the two inertias of Eq. (7) at its softest spring between
        motor and table (:meth:`~cutforce.models.MultiMassChain.dual_inertia_split`): the
        masses before it into ``motor_inertia``, the rest into ``table_mass`` (so the rigid
        mass stays right); that spring is ``stiffness``; the chain itself rides along as
        ``chain``.
        """
        par = self.parameters
        motor_inertia = par["motor_inertia"]
        if self.model == "dual":
            table_mass, stiffness = par["table_mass"], par["stiffness"]
        else:
            chain = self.to_chain()
            motor_inertia, table_mass, cut = chain.dual_inertia_split()
            stiffness = par[f"stiffness_{cut + 1}"]
        return StageParameters(
            torque_constant=self.machine.torque_constant,
            screw_lead=self.machine.screw_lead,
            motor_inertia=motor_inertia,
            table_mass=table_mass,
            stiffness=stiffness,
            motor_damping=par["motor_damping"],
            table_damping=par["table_damping"],
            omega_cc=par.get("omega_cc", self.machine.omega_cc),
            omega_comp=par["omega_comp"],
            comp_order=self.spec.lag_order if self.spec is not None else 1,
            comp_damping=par.get("comp_damping", 1.0),
            current_dead_time=0.0,
            motor_dead_time=par["motor_dead_time"],
            table_dead_time=par["table_dead_time"],
            source=source or f"identified from a sweep ({self.model} model)",
            chain=self.to_chain() if self.model == "chain" else None,
        )


def _physical(spec: ModelSpec, p: np.ndarray, sigma: np.ndarray, r2: float) -> tuple[
    dict[str, float], dict[str, float]
]:
    values: dict[str, float] = {}
    errors: dict[str, float] = {}
    for name, v, s in zip(spec.names, p, sigma, strict=True):
        v, s = float(v), float(s)
        if name == "motor_mass":
            values["motor_inertia"], errors["motor_inertia"] = v * r2, s * r2
        elif name == "motor_damping":
            values[name], errors[name] = v * r2, s * r2
        elif name == "lag_time_constant":
            values["omega_comp"] = 1.0 / v if v > 0 else math.inf
            errors["omega_comp"] = s / v**2 if v > 0 else math.nan
        elif name == "lag_damping":
            values["comp_damping"], errors["comp_damping"] = v, s
        elif name == "current_loop_time_constant":
            values["omega_cc"] = 1.0 / v if v > 0 else math.inf
            errors["omega_cc"] = s / v**2 if v > 0 else math.nan
        else:
            values[name], errors[name] = v, s
    return values, errors


def _all_modes(spec: ModelSpec, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Resonances and motor-side antiresonances [Hz]: the mechanics', then the factors'."""
    res, anti = spec.modes(p)
    extra = spec.extra_modes(p)
    return np.r_[res, extra[:, 0]], np.r_[anti, extra[:, 1]]


def _derived(spec: ModelSpec, p: np.ndarray) -> dict[str, float]:
    res, anti = _all_modes(spec, p)
    out = {"rigid_mass": spec.rigid_mass(p)}
    for i, (r, a) in enumerate(zip(res, anti, strict=True), start=1):
        out[f"antiresonance_{i}"] = float(a)
        out[f"resonance_{i}"] = float(r)
    return out


def _bands(problem: FitProblem, p: np.ndarray) -> tuple[ResidualBand, ...]:
    """Unweighted RMS misfit per octave of the band and overall (bins the fit used)."""
    et, em = problem.residual_parts(p)
    f = problem.frequency
    used_t, used_m = problem.w_table > 0, problem.w_motor > 0
    mag = np.ones(f.size, dtype=bool)
    edges = [f[0]]
    while edges[-1] * 2.0 < f[-1] * 0.999:
        edges.append(edges[-1] * 2.0)
    edges.append(f[-1])

    def rms(x: np.ndarray, sel: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x[sel] ** 2))) if np.any(sel) else math.nan

    out = []
    spans = list(itertools.pairwise(edges))
    for k, (lo, hi) in enumerate([*spans, (f[0], f[-1])]):
        last = k >= len(spans) - 1
        sel = (f >= lo) & ((f <= hi) if last else (f < hi))
        out.append(
            ResidualBand(
                float(lo), float(hi), int(np.count_nonzero(sel & (used_t | used_m))),
                rms(et.real, sel & used_t & mag) * _NP_TO_DB,
                math.degrees(rms(et.imag, sel & used_t)),
                rms(em.real, sel & used_m & mag) * _NP_TO_DB,
                math.degrees(rms(em.imag, sel & used_m)),
            )
        )
    return tuple(out)


def build_result(
    problem: FitProblem,
    p: np.ndarray,
    res: scipy.optimize.OptimizeResult,
    features: Features,
    frf: FRF,
    machine: Machine,
) -> FitResult:
    """Assemble a :class:`FitResult`: uncertainties from the Jacobian, modes, residuals."""
    spec = problem.spec
    n = spec.size
    free = np.asarray(res.active_mask) == 0
    jac = np.asarray(res.jac)[:, free]
    m = int(np.count_nonzero(problem.weights()))  # residuals that carry data
    dof = max(m - int(free.sum()), 1)
    s2 = 2.0 * float(res.cost) / dof  # residual variance per degree of freedom
    cov = np.full((n, n), np.nan)
    cov_free = s2 * np.linalg.pinv(jac.T @ jac)
    cov[np.ix_(free, free)] = cov_free
    sigma_x = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    # internal → physical: log parameters p·σ, linear ones scale·σ
    sigma_p = np.where(spec.log, p * sigma_x, problem.scale * sigma_x)
    to_p = np.where(spec.log, p, problem.scale)  # d p / d x per parameter
    cov_p = cov * np.outer(to_p, to_p)
    r2 = machine.R**2
    values, errors = _physical(spec, p, sigma_p, r2)

    derived = _derived(spec, p)
    # derived values: first-order propagation with a central-difference gradient
    x = problem.to_internal(p)
    grads = {k: np.zeros(n) for k in derived}
    for i in np.flatnonzero(free):
        h = 1e-6 * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        dp, dm = _derived(spec, problem.to_physical(xp)), _derived(spec, problem.to_physical(xm))
        for k in derived:
            grads[k][i] = (dp.get(k, math.nan) - dm.get(k, math.nan)) / (2.0 * h)
    derived_sigma = {}
    for k, g in grads.items():
        gf = g[free]
        derived_sigma[k] = float(math.sqrt(max(gf @ cov_free @ gf, 0.0)))

    resonances, antiresonances = _all_modes(spec, p)
    return FitResult(
        model=spec.kind,
        n_masses=spec.n_masses,
        table_index=spec.table_index,
        parameters=values,
        uncertainties=errors,
        derived=derived,
        derived_uncertainties=derived_sigma,
        resonances=resonances,
        antiresonances=antiresonances,
        measured_resonances=features.resonances,
        measured_antiresonances=features.antiresonances,
        residual_rms=float(math.sqrt(2.0 * float(res.cost) / m)),
        bands=_bands(problem, p),
        frf=frf,
        machine=machine,
        success=bool(res.success),
        message=str(res.message),
        nfev=int(res.nfev),
        vector=p.copy(),
        spec=spec,
        covariance=cov_p,
    )
