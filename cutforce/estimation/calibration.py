"""Calibration of the force observer by its output on force-free data, in its band.

An FRF fit ranks models by how well they describe the mechanics over the whole sweep; the
observer needs something narrower: that its own output on data *without* a cutting force
is small where the tooth-pass frequencies will be. The sweep is force-free, so MEDOB's
output on it (Eq. 7 before the LPF) is friction plus what the observer gets wrong. Per bin
f of the whole-record spectra (W the current command, A_m and A_t the second differences
of motor angle and table position, as the observer forms them)::

    E(f) = (K_t/R) Ĥ(f) W(f) − (J_r/R²) R A_m(f) e^{jωT_a} − M_t A_t(f) e^{jωT_b}
           − F_t S_t(f) e^{jωT_b} − F_m S_m(f) e^{jωT_a} − c V_t(f) e^{jωT_b}

with Ĥ the observer's own discrete current model (:func:`current_model_response`), the
dead times as advances onto the current's time base, and friction as nuisance terms: the
smoothed Coulomb signs of table and motor-side velocity and a viscous term, with
non-negative coefficients fitted per candidate, so that Coulomb friction — which flips
with the zero-mean sweep — is not counted as the observer's error.
:func:`force_free_error` is the RMS of E over a band relative to the RMS of the thrust
term (a per-bin ratio would let the few bins where a notch or an antiresonance leaves
almost no thrust decide).

What the observer's output can and cannot decide
    The force-free balance pins the *relative* timing of current, motor angle and table
    position, but not a common shift (both dead times later, the lag shorter): that only
    moves the estimate in time. And the *inertia split* it prefers depends on where the
    excitation enters — the sweep drives the motor, a cut the table — as soon as the
    stage has modes the two inertias do not hold. A free minimisation of E over J_r, M_t
    and the timing therefore finds values that cancel the sweep's error and miss the
    cut's (measured on the stage family: it made MEDOB worse). :func:`calibrate_observer`
    instead chooses, among the models the FRF cannot tell apart (the identification's
    equivalent candidates, :attr:`~.select.Identification.equivalent`), the one whose
    observer output on the force-free sweep is smallest in the band: the FRF decides
    what is physically possible, the observer's output what is best for it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.signal

from cutforce.identification.select import Identification, within_skew
from cutforce.observers.base import ForceObserver
from cutforce.observers.lag import current_response_model
from cutforce.stage import StageParameters
from cutforce.trace import Trace

__all__ = [
    "Calibration",
    "band_cutoff",
    "calibrate_observer",
    "calibration_band",
    "choose_observer",
    "current_model_response",
    "force_free_error",
    "force_free_output",
    "skew_agrees",
]

#: Smoothing velocity of the Coulomb sign regressors [m/s].
SIGN_SMOOTHING = 1e-4


def band_cutoff(tooth_pass_frequency: float) -> float:
    """Upper end [Hz] of where an estimate is judged: 1.5 × tooth pass, within [400, 1000] Hz.

    The robustness study scores its estimates below it (its comparison low-pass), and
    :func:`calibration_band` calibrates up to it.
    """
    return float(min(max(400.0, 1.5 * tooth_pass_frequency), 1000.0))


def calibration_band(tooth_pass: Sequence[float]) -> tuple[float, float]:
    """Band [Hz] to calibrate in for the expected tooth-pass frequencies ``tooth_pass``.

    From 0.7 × the lowest to :func:`band_cutoff` of the highest: where the estimate will
    be used (the tooth pass and the harmonics the evaluation keeps).

    Parameters
    ----------
    tooth_pass : sequence of float
        [Hz], spindle speed × flutes / 60.

    Returns
    -------
    (float, float)
    """
    values = [float(f) for f in tooth_pass]
    if not values or min(values) <= 0 or not all(map(math.isfinite, values)):
        raise ValueError(f"tooth-pass frequencies must be positive and finite, got {values}")
    return 0.7 * min(values), band_cutoff(max(values))


@dataclass(frozen=True)
class Calibration:
    """The observer's model chosen by its force-free output in a band.

    Parameters
    ----------
    stage : StageParameters
        Parameters of the chosen candidate (what MEDOB uses).
    band : (float, float)
        Band of the calibration [Hz].
    chosen : int
        Index of the chosen candidate in the identification's candidates.
    errors : dict of int to float
        :func:`force_free_error` of every candidate considered.
    identified_error : float
        The same for the identification's own choice.
    skew_excluded : tuple of int
        Equivalent candidates left out because their ``T_b − T_a`` contradicts the
        measured encoder skew (:func:`skew_agrees`).
    """

    stage: StageParameters
    band: tuple[float, float]
    chosen: int
    errors: dict[int, float]
    identified_error: float
    skew_excluded: tuple[int, ...] = ()


@dataclass(frozen=True)
class _Spectra:
    frequency: np.ndarray
    current: np.ndarray
    motor: np.ndarray  # R·α_m
    table: np.ndarray  # a_t
    regressors: np.ndarray  # (n_bins, 3): table sign, motor sign, table velocity
    sample_period: float


def _spectra(trace: Trace, screw_lead: float, band: tuple[float, float]) -> _Spectra:
    dt = trace.sample_period
    r = screw_lead / (2.0 * math.pi)
    n = len(trace)
    motor, table, v_t, v_m = (np.zeros(n) for _ in range(4))
    motor[2:] = r * np.diff(trace.motor_angle, 2) / dt**2  # R α_m, centred on k−1
    table[2:] = np.diff(trace.table_position, 2) / dt**2  # a_t
    v_t[2:] = (trace.table_position[2:] - trace.table_position[:-2]) / (2.0 * dt)
    v_m[2:] = r * (trace.motor_angle[2:] - trace.motor_angle[:-2]) / (2.0 * dt)
    regs = [v_t / np.hypot(v_t, SIGN_SMOOTHING), v_m / np.hypot(v_m, SIGN_SMOOTHING), v_t]
    f = np.fft.rfftfreq(n, dt)
    sel = (f >= band[0]) & (f <= band[1])
    if np.count_nonzero(sel) < 50:
        raise ValueError(f"calibration band {band[0]:g}–{band[1]:g} Hz holds"
                         f" {np.count_nonzero(sel)} bins of the record; widen it")
    return _Spectra(
        f[sel], np.fft.rfft(trace.current)[sel], np.fft.rfft(motor)[sel],
        np.fft.rfft(table)[sel], np.column_stack([np.fft.rfft(x)[sel] for x in regs]), dt,
    )


def current_model_response(stage: StageParameters, frequency: np.ndarray,
                           sample_period: float) -> np.ndarray:
    """Return Ī/W of the observer's discrete current model, as the kernel forms it.

    ``Ī[j] = r ξ[j−2] + g2 w[j−2] + g1 w[j−1]`` with ``ξ[k+1] = Φ ξ[k] + Γ w[k]``
    (:class:`~cutforce.observers.lag.CurrentModel`): the same index j as the second
    difference ``(x[j] − 2x[j−1] + x[j−2])/T²`` it is balanced against (both centred on
    j − 1).

    Parameters
    ----------
    stage : StageParameters
        ω_cc, ω_comp and the extra lag's order and damping are used.
    frequency : ndarray
        [Hz].
    sample_period : float
        [s].

    Returns
    -------
    ndarray of complex
    """
    model = current_response_model(stage.omega_cc, stage.omega_comp, sample_period,
                                   stage.comp_order, stage.comp_damping)
    z = np.exp(2j * math.pi * np.asarray(frequency, dtype=float) * sample_period)
    k = model.n_states
    state = np.zeros(z.size, dtype=complex)
    if k:
        x = np.linalg.solve(z[:, None, None] * np.eye(k) - model.phi[:k, :k],
                            np.broadcast_to(model.gamma[:k, None], (z.size, k, 1)))[:, :, 0]
        state = x @ model.r[:k]
    return ((state + model.g2) / z + model.g1) / z  # Ī/W = z⁻²(r Ξ/W + g2) + g1 z⁻¹


def _error(spectra: _Spectra, stage: StageParameters) -> float:
    """RMS of E over the band relative to the thrust term's, friction fitted (≥ 0)."""
    r = stage.R
    om = 2.0 * math.pi * spectra.frequency
    adv_m = np.exp(1j * om * stage.motor_dead_time)
    adv_t = np.exp(1j * om * stage.table_dead_time)
    thrust = stage.torque_constant / r * current_model_response(
        stage, spectra.frequency, spectra.sample_period) * spectra.current
    weight = 1.0 / np.sqrt(np.mean(np.abs(thrust) ** 2))  # relative to the band's thrust
    inertial = (stage.motor_inertia / r**2) * spectra.motor * adv_m + stage.table_mass * (
        spectra.table * adv_t)
    y = (thrust - inertial) * weight
    cols = spectra.regressors * np.column_stack([adv_t, adv_m, adv_t]) * weight
    a = np.vstack([cols.real, cols.imag])
    b = np.r_[y.real, y.imag]
    norm = np.linalg.norm(a, axis=0)
    norm[norm == 0] = 1.0
    fit = scipy.optimize.lsq_linear(a / norm, b, bounds=(0.0, np.inf))
    res = b - (a / norm) @ fit.x
    return float(np.sqrt(2.0 * np.mean(res**2)))


def force_free_error(
    trace: Trace, stage: StageParameters, band: tuple[float, float]
) -> float:
    """Relative RMS force-free error of MEDOB with ``stage`` in ``band`` (module docstring).

    Parameters
    ----------
    trace : Trace
        A force-free record (the sweep); ``force_true`` is never read.
    stage : StageParameters
        The observer's parameters.
    band : (float, float)
        [Hz].

    Returns
    -------
    float
        RMS of E over the band's bins divided by that of (K_t/R) Ĥ W (friction removed as
        far as its regressors explain it).
    """
    return _error(_spectra(trace, stage.screw_lead, band), stage)


def calibrate_observer(
    sweep: Trace, identification: Identification, band: tuple[float, float]
) -> Calibration:
    """Choose the observer's model by its force-free output in ``band`` (module docstring).

    Parameters
    ----------
    sweep : Trace
        The identification sweep (force-free).
    identification : Identification
        Its candidates; those in ``identification.equivalent`` are considered.
    band : (float, float)
        Where the observer will be used [Hz]: the expected tooth-pass frequencies and the
        harmonics the evaluation keeps.

    Returns
    -------
    Calibration
    """
    ident = identification
    spectra = _spectra(sweep, ident.fit.machine.screw_lead, band)
    stages = {ident.chosen: ident.to_stage()}
    excluded: list[int] = []
    for i in ident.equivalent:
        fit = ident.candidates[i].fit
        if i == ident.chosen or fit is None:
            continue
        if skew_agrees(ident, i):
            stages[i] = fit.to_stage()
        else:
            excluded.append(i)
    errors = {i: _error(spectra, stage) for i, stage in stages.items()}
    chosen = min(errors, key=errors.__getitem__)
    stage = stages[chosen]
    if chosen != ident.chosen:
        stage = stage.replace(source=f"{stage.source}; chosen by the force-free observer output"
                              f" in {band[0]:.4g}–{band[1]:.4g} Hz")
    return Calibration(stage, (float(band[0]), float(band[1])), chosen, errors,
                       errors[ident.chosen], tuple(excluded))


def skew_agrees(identification: Identification, index: int) -> bool:
    """Whether a candidate's ``T_b − T_a`` agrees with the measured encoder skew.

    The skew is measured without a model below the first antiresonance
    (:func:`~cutforce.identification.frf.encoder_skew`); the identification holds the chosen
    model to it (:func:`~cutforce.identification.select.within_skew`), and a candidate
    beyond that is no model the sweep allows, however small its force-free output: its
    table dead time trades against the mechanics (measured on the stage family:
    ``family-0-20``'s calibration took a candidate 153 µs off the measured skew of
    −850 ± 14 µs, and MEDOB erred by 1.49–17.5 N against 1.01–13.5 N for the chosen
    model). True where nothing was measured.

    Parameters
    ----------
    identification : Identification
    index : int
        Index into its candidates.

    Returns
    -------
    bool
    """
    skew = identification.frf.skew
    if skew is None or not math.isfinite(skew.sigma):
        return True
    return within_skew(skew, identification.candidates[index].lumped)


def force_free_output(
    observer: ForceObserver, trace: Trace, band: tuple[float, float]
) -> float:
    """RMS [N] of an observer's output on a force-free record, band-passed to ``band``.

    The estimate's valid stretch is filtered by a zero-phase 4th-order Butterworth
    band-pass; what remains is friction (common to every observer of the same stage)
    plus the observer's own error in the band.

    Parameters
    ----------
    observer : ForceObserver
        Any observer, without a friction map (the record is not an idling run).
    trace : Trace
        Force-free record (the sweep).
    band : (float, float)
        [Hz].

    Returns
    -------
    float
    """
    est = observer.estimate(trace.without_truth())
    idx = np.flatnonzero(est.valid)
    force = est.force[idx[0] : idx[-1] + 1]
    sos = scipy.signal.butter(4, band, "bandpass", output="sos", fs=1.0 / trace.sample_period)
    return float(np.sqrt(np.mean(scipy.signal.sosfiltfilt(sos, force) ** 2)))


def choose_observer(
    observers: dict[str, ForceObserver], trace: Trace, band: tuple[float, float]
) -> tuple[str, dict[str, float]]:
    """Choose the observer with the smallest force-free output in ``band``.

    The Kalman observer's chain may miss a mode the sweep did not show (above its band,
    or hidden in noise); MEDOB needs no chain. On the force-free sweep both should output
    only friction: the one that outputs less in the band the cut will excite errs less
    there. This is how the Kalman observer falls back to MEDOB's quality where its chain
    is wrong.

    Parameters
    ----------
    observers : dict of str to ForceObserver
        Candidates by name (e.g. ``{"kalman": ..., "medob": ...}``), without friction maps.
    trace : Trace
        Force-free record (the sweep).
    band : (float, float)
        [Hz].

    Returns
    -------
    (str, dict of str to float)
        The chosen name and every candidate's :func:`force_free_output`.
    """
    outputs = {name: force_free_output(obs, trace, band) for name, obs in observers.items()}
    return min(outputs, key=outputs.__getitem__), outputs
