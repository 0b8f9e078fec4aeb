"""The lumped quantities the observers use, and their uncertainty with model-structure error.

:func:`lumped_values` reads J_r, M_t, M_t + J_r/R², the extra lag's low-frequency delay τ
and the dead times off a fitted vector (the lumping is
:meth:`~cutforce.models.MultiMassChain.dual_inertia_split`: cut at the softest spring between
motor and table). Their uncertainty (:mod:`.select` combines the parts):

* :func:`statistical` — the Jacobian covariance of the fit propagated to the lumped values,
  scaled by :func:`correlation_length`: the Jacobian assumes independent bins, a residual
  that stays correlated over many bins (model error, or the Hann window's overlap of
  neighbours) carries that many times fewer independent facts;
* :func:`structural` — the RMS deviation of alternative fits from the chosen one: the
  equivalent candidates (:mod:`.select`) and the chosen model refitted on held-out bands
  (:func:`band_refits`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cutforce.identification.frf import FRF
from cutforce.identification.model import ModelSpec
from cutforce.identification.result import FitResult
from cutforce.machine import Machine

__all__ = [
    "BAND_SPLIT",
    "LUMPED",
    "band_refits",
    "correlation_length",
    "lumped_values",
    "statistical",
    "structural",
]

#: The lumped quantities with uncertainties, in report order.
LUMPED = ("motor_inertia", "table_mass", "rigid_mass", "lag_time_constant",
          "motor_dead_time", "table_dead_time")
LAG = ("lag_time_constant", "motor_dead_time", "table_dead_time")

#: The chosen model is refitted on the band less this share (on a log scale) at its top,
#: and at its bottom.
BAND_SPLIT = 0.25


def lumped_values(
    spec: ModelSpec, vector: np.ndarray, screw_lead: float, omega_cc: float = math.inf
) -> dict[str, float]:
    """Return the lumped quantities of a fitted vector (module docstring), SI.

    Parameters
    ----------
    spec : ModelSpec
        Layout of ``vector``.
    vector : ndarray
        Fitted parameters (table-equivalent units).
    screw_lead : float
        [m/rev].
    omega_cc : float
        The catalog's designed current-loop bandwidth [rad/s]: with a fitted current loop,
        τ is the delay it and the extra lag add over the design, ``1/ω_cc,fit − 1/ω_cc +
        τ_extra``.

    Returns
    -------
    dict of str to float
        The keys of :data:`LUMPED`.
    """
    r2 = (screw_lead / (2.0 * math.pi)) ** 2
    mech = spec.mechanics(vector)
    masses, springs = mech["masses"], mech["stiffnesses"]
    cut = int(np.argmin(springs[: spec.table_index]))  # softest spring before the table
    motor = float(np.sum(masses[: cut + 1])) * r2
    table = float(np.sum(masses[cut + 1 :]))
    tau, t_a, t_b = spec.lags(vector)
    if spec.lag_order == 2 and tau > 0:
        tau = 2.0 * spec.lag_damping(vector) * tau  # 2ζ/ω with τ = 1/ω
    if spec.free_current_loop:
        fitted = spec.current_loop(vector, omega_cc)
        tau += (1.0 / fitted if math.isfinite(fitted) else 0.0) - (
            1.0 / omega_cc if math.isfinite(omega_cc) else 0.0)
    return {
        "motor_inertia": motor,
        "table_mass": table,
        "rigid_mass": motor / r2 + table,
        "lag_time_constant": float(tau),
        "motor_dead_time": float(t_a),
        "table_dead_time": float(t_b),
    }


def correlation_length(fit: FitResult) -> float:
    """Integrated autocorrelation length [bins] of the fit's weighted residual over frequency.

    ``1 + 2 Σ_k ρ_k`` over the lags k up to the first negative autocorrelation, averaged
    over the four residual series (real and imaginary log-ratio of both responses). The
    Jacobian covariance assumes independent bins; a residual that stays correlated over
    many bins (model error, or the Hann window's overlap between neighbours) carries that
    many times fewer independent facts.
    """
    from cutforce.identification.fit import _weights  # the fit's own weighting

    frf = fit.frf
    sel = frf.in_band
    f = frf.frequency[sel]
    mt, mm = fit.response(f)
    series = []
    for model, measured, coherence in ((mt, frf.table, frf.table_coherence),
                                       (mm, frf.motor, frf.motor_coherence)):
        e = _weights(coherence[sel], f, "log") * np.log(model / measured[sel])
        series += [e.real, e.imag]
    lengths = []
    for x in series:
        x = x - x.mean()
        n = x.size
        spec = np.fft.rfft(x, 2 * n)
        acf = np.fft.irfft(spec * np.conj(spec))[:n]
        if acf[0] <= 0:
            continue
        rho = acf / acf[0]
        stop = int(np.argmax(rho < 0)) if np.any(rho < 0) else n
        lengths.append(1.0 + 2.0 * float(np.sum(rho[1:stop])))
    return float(np.mean(lengths)) if lengths else 1.0


def statistical(fit: FitResult, lead: float, omega_cc: float
                 ) -> tuple[dict[str, float], np.ndarray]:
    """σ of the lumped quantities and covariance of (τ, T_a, T_b) from the fit's Jacobian.

    The covariance is scaled by :func:`correlation_length` of the residual.
    """
    assert fit.spec is not None
    cov = np.nan_to_num(fit.covariance if fit.covariance is not None
                        else np.zeros((fit.vector.size,) * 2)) * correlation_length(fit)
    grad = np.zeros((len(LUMPED), fit.vector.size))
    for i in np.flatnonzero(np.diag(cov) > 0):
        h = 1e-6 * max(abs(fit.vector[i]), math.sqrt(cov[i, i]))
        up, down = fit.vector.copy(), fit.vector.copy()
        up[i] += h
        down[i] -= h
        vu = lumped_values(fit.spec, up, lead, omega_cc)
        vd = lumped_values(fit.spec, down, lead, omega_cc)
        grad[:, i] = [(vu[k] - vd[k]) / (2.0 * h) for k in LUMPED]
    full = grad @ cov @ grad.T
    sigma = {k: float(math.sqrt(max(full[i, i], 0.0))) for i, k in enumerate(LUMPED)}
    lag = [LUMPED.index(k) for k in LAG]
    return sigma, full[np.ix_(lag, lag)]


def band_refits(frf: FRF, machine: Machine, fit: FitResult, max_nfev: int
                ) -> list[dict[str, float]]:
    """Lumped values of the chosen model refitted on the band less its top or bottom.

    Each sub-band drops the share :data:`BAND_SPLIT` of the band (on a log-frequency
    scale) at one end. Where the
    model is right the values barely move; where it compensates something it does not
    describe (friction at the bottom, the lag's roll-off or a mode above the band at the
    top) they move by about as much as that compensation is worth.
    """
    from cutforce.identification.fit import _problem  # the fit's own problem setup

    assert fit.spec is not None
    lo, hi = frf.band
    cut = (hi / lo) ** BAND_SPLIT
    out = []
    for band in ((lo, hi / cut), (lo * cut, hi)):
        sub = dataclasses.replace(frf, band=band)
        try:
            problem = _problem(sub, machine, fit.spec, fit.vector, "log")
            p, _ = problem.solve(fit.vector, np.ones(fit.spec.size, dtype=bool), max_nfev)
        except (ValueError, np.linalg.LinAlgError):
            continue  # too few bins left: no evidence either way
        out.append(lumped_values(fit.spec, p, machine.screw_lead, machine.omega_cc))
    return out


def structural(
    chosen: dict[str, float], alternatives: list[dict[str, float]]
) -> tuple[dict[str, float], np.ndarray]:
    """RMS deviation of the equivalent candidates from the chosen values, and its (τ, T) part.

    Returns
    -------
    sigma : dict of str to float
    lag_covariance : ndarray, shape (3, 3)
        Mean outer product of the (τ, T_a, T_b) deviations.
    """
    dev = np.array([[alt[k] - chosen[k] for k in LUMPED] for alt in alternatives])
    sigma = {k: float(np.sqrt(np.mean(dev[:, i] ** 2))) for i, k in enumerate(LUMPED)}
    lag = dev[:, [LUMPED.index(k) for k in LAG]]
    return sigma, lag.T @ lag / lag.shape[0]
