"""Calibration of the force observer on force-free data, in the band it will be used in.

An FRF fit minimises the misfit of a mechanical model, weighted over the whole sweep band;
the observer needs something else: that its own output on data *without* a cutting force
is as small as possible where the tooth-pass frequencies will be. The sweep is force-free,
so MEDOB's output on it (Eq. 7 without the LPF) is friction plus what the observer gets
wrong. Per frequency bin f of the whole-record spectra (W the current command, A_m and A_t
the second differences of motor angle and table position, as the observer forms them)::

    E(f) = (K_t/R) Ĥ(f) W(f) − (J_r/R²)·R A_m(f) e^{jωT_a} − M_t A_t(f) e^{jωT_b}
           − Σ friction regressors

with Ĥ the observer's own discrete current model (:func:`~cutforce.observers.lag.
current_response_model`, triangle-averaged like the differences) and the dead times as
advances onto the current's time base. Friction regressors: smoothed Coulomb sign and
velocity of the table (advanced by T_b) and of the motor side (by T_a); their coefficients
are nuisance parameters, so Coulomb friction — which flips with the zero-mean sweep and
distorts its FRFs — does not bias the rest.

:func:`calibrate_observer` minimises ``Σ |E(f)|² / |(K_t/R) Ĥ W|²`` over the band (each
frequency counts alike: a tooth-pass spectrum is not the sweep's): J_r, M_t and the friction
coefficients by linear least squares, the timing by a two-parameter search around the
identified values. Only the *relative* timing is calibrated — motor against table position
and current against positions: a common shift of both dead times with the opposite change
of the current lag (``(−1, +1, +1)`` in (τ, T_a, T_b)) leaves a force-free balance almost
unchanged, it only moves the estimate in time, so it stays what the FRF fit found from the
magnitude roll-off (its uncertainty is the identification's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from cutforce.observers.lag import current_response_model
from cutforce.stage import StageParameters
from cutforce.trace import Trace

__all__ = ["Calibration", "calibrate_observer", "force_free_residual"]

#: Smoothing velocity of the Coulomb sign regressors [m/s].
SIGN_SMOOTHING = 1e-4
#: Timing directions orthogonal to the common shift (−1, 1, 1) of (τ, T_a, T_b).
_DIRECTIONS = np.array([[0.0, 1.0, -1.0], [2.0, 1.0, 1.0]]) / np.array([[math.sqrt(2.0)],
                                                                         [math.sqrt(6.0)]])
_TIME_SCALE = 1e-4


@dataclass(frozen=True)
class Calibration:
    """Observer parameters calibrated on a force-free sweep.

    Parameters
    ----------
    stage : StageParameters
        The identified stage with J_r, M_t, ω_comp and the dead times calibrated.
    band : (float, float)
        Band of the calibration [Hz].
    residual_before, residual_after : float
        RMS of E/((K_t/R) Ĥ W) over the band with the identified and the calibrated values
        (the observer's relative force-free error).
    friction : dict of str to float
        Nuisance coefficients: ``table_coulomb`` [N], ``table_viscous`` [N·s/m],
        ``motor_coulomb`` [N at the table], ``motor_viscous`` [N·s/m].
    timing_shift : (float, float)
        The calibrated moves along the two relative-timing directions [s].
    """

    stage: StageParameters
    band: tuple[float, float]
    residual_before: float
    residual_after: float
    friction: dict[str, float]
    timing_shift: tuple[float, float]


@dataclass(frozen=True)
class _Spectra:
    frequency: np.ndarray
    current: np.ndarray
    motor: np.ndarray  # R·α_m
    table: np.ndarray  # a_t
    regressors: np.ndarray  # (n_bins, 4): table sign, table velocity, motor sign, motor vel.


def _spectra(trace: Trace, screw_lead: float, band: tuple[float, float]) -> _Spectra:
    dt = trace.sample_period
    r = screw_lead / (2.0 * math.pi)
    n = len(trace)
    motor = np.zeros(n)
    table = np.zeros(n)
    motor[2:] = r * np.diff(trace.motor_angle, 2) / dt**2  # R α_m, centred on k−1
    table[2:] = np.diff(trace.table_position, 2) / dt**2  # a_t
    v_t = np.zeros(n)
    v_m = np.zeros(n)
    v_t[2:] = (trace.table_position[2:] - trace.table_position[:-2]) / (2.0 * dt)
    v_m[2:] = r * (trace.motor_angle[2:] - trace.motor_angle[:-2]) / (2.0 * dt)
    regs = [v_t / np.hypot(v_t, SIGN_SMOOTHING), v_t, v_m / np.hypot(v_m, SIGN_SMOOTHING), v_m]
    f = np.fft.rfftfreq(n, dt)
    sel = (f >= band[0]) & (f <= band[1])
    return _Spectra(
        f[sel], np.fft.rfft(trace.current)[sel], np.fft.rfft(motor)[sel],
        np.fft.rfft(table)[sel], np.column_stack([np.fft.rfft(x)[sel] for x in regs]),
    )


def current_model_response(stage: StageParameters, frequency: np.ndarray,
                           sample_period: float) -> np.ndarray:
    """Ī/W of the observer's discrete current model at ``frequency`` [Hz], centred like Eq. 7.

    ``Ī[j] = r ξ[j−2] + g2 w[j−2] + g1 w[j−1]`` with ``ξ[k+1] = Φ ξ[k] + Γ w[k]``
    (:class:`~cutforce.observers.lag.CurrentModel`), referred to the second difference's
    centre j − 1.
    """
    model = current_response_model(stage.omega_cc, stage.omega_comp, sample_period,
                                   stage.comp_order, stage.comp_damping)
    z = np.exp(2j * math.pi * np.asarray(frequency, dtype=float) * sample_period)
    k = model.n_states
    state = np.zeros(z.size, dtype=complex)
    if k:
        eye = np.eye(k)
        x = np.linalg.solve(z[:, None, None] * eye - model.phi[:k, :k],
                            np.broadcast_to(model.gamma[:k, None], (z.size, k, 1)))[:, :, 0]
        state = x @ model.r[:k]
    # z^{-2} (r ξ + g2) + g1 z^{-1}, times z (the centre j − 1)
    return (state + model.g2) / z + model.g1


def _solve(spectra: _Spectra, stage: StageParameters, sample_period: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted residual (stacked real/imag) and LS coefficients [J/R², M, friction ×4]."""
    r = stage.R
    om = 2.0 * math.pi * spectra.frequency
    adv_m = np.exp(1j * om * stage.motor_dead_time)
    adv_t = np.exp(1j * om * stage.table_dead_time)
    thrust = stage.torque_constant / r * current_model_response(
        stage, spectra.frequency, sample_period) * spectra.current
    scale = 1.0 / np.maximum(np.abs(thrust), 1e-12 * np.max(np.abs(thrust)))
    cols = np.column_stack([
        spectra.motor * adv_m, spectra.table * adv_t,
        spectra.regressors[:, 0] * adv_t, spectra.regressors[:, 1] * adv_t,
        spectra.regressors[:, 2] * adv_m, spectra.regressors[:, 3] * adv_m,
    ]) * scale[:, None]
    y = thrust * scale
    a = np.vstack([cols.real, cols.imag])
    b = np.r_[y.real, y.imag]
    norm = np.linalg.norm(a, axis=0)
    norm[norm == 0] = 1.0
    coef, *_ = np.linalg.lstsq(a / norm, b, rcond=None)
    coef = coef / norm
    return b - a @ coef, coef


def _timed(stage: StageParameters, shift: np.ndarray) -> StageParameters:
    """Stage with (τ, T_a, T_b) moved along the relative-timing directions by ``shift`` [s]."""
    tau = 1.0 / stage.omega_comp if math.isfinite(stage.omega_comp) else 0.0
    d_tau, d_a, d_b = shift @ _DIRECTIONS
    new_tau = max(tau + d_tau, 0.0)
    return stage.replace(
        omega_comp=1.0 / new_tau if new_tau > 0 else math.inf,
        motor_dead_time=max(stage.motor_dead_time + d_a, 0.0),
        table_dead_time=max(stage.table_dead_time + d_b, 0.0),
    )


def force_free_residual(
    trace: Trace, stage: StageParameters, band: tuple[float, float]
) -> float:
    """RMS relative force-free error of MEDOB with ``stage`` over ``band`` (friction fitted).

    Parameters
    ----------
    trace : Trace
        A force-free record (the sweep).
    stage : StageParameters
        The observer's parameters (J_r and M_t are refitted away only for the friction
        terms: they are held at the stage's values here).
    band : (float, float)
        [Hz].

    Returns
    -------
    float
    """
    spectra = _spectra(trace, stage.screw_lead, band)
    res, _ = _solve_fixed(spectra, stage, trace.sample_period)
    return float(np.sqrt(np.mean(res**2) * 2.0))


def _solve_fixed(spectra: _Spectra, stage: StageParameters, sample_period: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Residual with J_r and M_t held at the stage's values (friction still fitted)."""
    r = stage.R
    om = 2.0 * math.pi * spectra.frequency
    adv_m = np.exp(1j * om * stage.motor_dead_time)
    adv_t = np.exp(1j * om * stage.table_dead_time)
    thrust = stage.torque_constant / r * current_model_response(
        stage, spectra.frequency, sample_period) * spectra.current
    scale = 1.0 / np.maximum(np.abs(thrust), 1e-12 * np.max(np.abs(thrust)))
    known = (stage.motor_inertia / r**2) * spectra.motor * adv_m + stage.table_mass * (
        spectra.table * adv_t)
    y = (thrust - known) * scale
    cols = np.column_stack([
        spectra.regressors[:, 0] * adv_t, spectra.regressors[:, 1] * adv_t,
        spectra.regressors[:, 2] * adv_m, spectra.regressors[:, 3] * adv_m,
    ]) * scale[:, None]
    a = np.vstack([cols.real, cols.imag])
    b = np.r_[y.real, y.imag]
    norm = np.linalg.norm(a, axis=0)
    norm[norm == 0] = 1.0
    coef, *_ = np.linalg.lstsq(a / norm, b, rcond=None)
    return b - a @ (coef / norm), coef / norm


def calibrate_observer(
    sweep: Trace,
    stage: StageParameters,
    band: tuple[float, float],
    *,
    timing: bool = True,
) -> Calibration:
    """Calibrate J_r, M_t and the relative timing of MEDOB on a force-free sweep.

    Parameters
    ----------
    sweep : Trace
        The identification sweep (force-free; ``force_true`` is never read).
    stage : StageParameters
        Identified stage (start values; catalog K_t, lead and ω_cc are kept).
    band : (float, float)
        Where the observer will be used [Hz]: the expected tooth-pass frequencies and the
        harmonics the evaluation keeps.
    timing : bool
        Also calibrate the relative timing (module docstring); else only J_r and M_t.

    Returns
    -------
    Calibration

    Raises
    ------
    ValueError
        If the band holds fewer than 50 bins of the record's spectrum.
    """
    spectra = _spectra(sweep, stage.screw_lead, band)
    if spectra.frequency.size < 50:
        raise ValueError(f"calibration band {band[0]:g}–{band[1]:g} Hz holds"
                         f" {spectra.frequency.size} bins; widen it")
    dt = sweep.sample_period
    before, _ = _solve_fixed(spectra, stage, dt)
    shift = np.zeros(2)
    if timing:
        fit = scipy.optimize.least_squares(
            lambda u: _solve(spectra, _timed(stage, u * _TIME_SCALE), dt)[0],
            np.zeros(2), x_scale=1.0, diff_step=1e-3, max_nfev=60,
        )
        shift = fit.x * _TIME_SCALE
    timed = _timed(stage, shift)
    res, coef = _solve(spectra, timed, dt)
    r = stage.R
    motor_inertia, table_mass = float(coef[0]) * r * r, float(coef[1])
    if not (motor_inertia > 0 and table_mass > 0):
        raise ValueError(
            f"calibration gave J_r = {motor_inertia:.3g} kg·m², M_t = {table_mass:.3g} kg in"
            f" {band[0]:g}–{band[1]:g} Hz: the band does not separate the two inertias"
        )
    calibrated = timed.replace(
        motor_inertia=motor_inertia, table_mass=table_mass,
        source=f"{stage.source}; calibrated on a force-free sweep, {band[0]:.4g}–"
        f"{band[1]:.4g} Hz",
    )
    return Calibration(
        stage=calibrated,
        band=(float(band[0]), float(band[1])),
        residual_before=float(np.sqrt(2.0 * np.mean(before**2))),
        residual_after=float(np.sqrt(2.0 * np.mean(res**2))),
        friction={
            "table_coulomb": float(coef[2]), "table_viscous": float(coef[3]),
            "motor_coulomb": float(coef[4]), "motor_viscous": float(coef[5]),
        },
        timing_shift=(float(shift[0]), float(shift[1])),
    )
