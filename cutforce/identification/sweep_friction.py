"""Coulomb friction in a sweep: estimate it and take it out of the current before the FRF.

A velocity-commanded sweep is zero-mean: Coulomb friction flips with every half period and
acts like a damping that grows as the motion shrinks. It is deterministic (the coherence
stays high) but it is not linear: it distorts the FRFs' phase by 10–40° on light tables
with strong seals, and a linear fit turns that into wrong dead times and lags.

Below the first antiresonance the stage moves as one rigid body, so the force balance
(paper Eq. 6 with one mass) is::

    (K_t/R) Ĥ W(f) = M A_t(f) e^{jωT_b} + F_c S(f) e^{jωT_b} + c V(f) e^{jωT_b}

with W, A_t, V the spectra of the current command, the table acceleration and velocity, S
that of the smoothed sign of the table velocity, Ĥ the identified current response and T_b
the identified table dead time (advancing the logged table signals onto the current's time
base). :func:`sweep_friction` solves it for (M, F_c, c) by least squares over the rigid-
body band; :func:`without_friction` subtracts the estimated friction force
F_c·sgn(v_t) + c·v_t, referred to the current command (divided by Ĥ and K_t/R), so that
the FRF of the returned trace is that of the mechanics alone. Both directions' friction
is taken as acting at the motor (exact below the first mode, a small approximation above).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from cutforce.identification.response import current_response
from cutforce.stage import StageParameters
from cutforce.trace import Trace

__all__ = ["SweepFriction", "sweep_friction", "without_friction"]

#: Smoothing velocity of the Coulomb sign [m/s].
SIGN_SMOOTHING = 1e-4


@dataclass(frozen=True)
class SweepFriction:
    """Friction of a sweep, from its rigid-body band.

    Parameters
    ----------
    coulomb : float
        F_c [N] (total, at the table).
    viscous : float
        c [N·s/m].
    rigid_mass : float
        M of the same fit [kg] (a check against the identified rigid mass).
    band : (float, float)
        Rigid-body band of the fit [Hz].
    force : ndarray, shape (n,)
        The estimated friction force per sample [N], on the current command's time base.
    """

    coulomb: float
    viscous: float
    rigid_mass: float
    band: tuple[float, float]
    force: np.ndarray


def _advanced(x: np.ndarray, delay: float, sample_period: float) -> np.ndarray:
    """``x(t + delay)`` by a phase shift of the whole record's spectrum (ends at rest)."""
    f = np.fft.rfftfreq(x.size, sample_period)
    return np.fft.irfft(np.fft.rfft(x) * np.exp(2j * math.pi * f * delay), x.size)


def sweep_friction(
    trace: Trace, stage: StageParameters, band: tuple[float, float]
) -> SweepFriction:
    """Estimate the sweep's Coulomb and viscous friction in its rigid-body band.

    Parameters
    ----------
    trace : Trace
        The sweep.
    stage : StageParameters
        A first identification: K_t, lead, the current response and T_b are used.
    band : (float, float)
        Rigid-body band [Hz]: from the sweep's start to well below the first antiresonance.

    Returns
    -------
    SweepFriction

    Raises
    ------
    ValueError
        If the band holds fewer than 20 bins of the record's spectrum.
    """
    dt = trace.sample_period
    x = _advanced(trace.table_position - trace.table_position[0], stage.table_dead_time, dt)
    v = np.gradient(x, dt)
    acc = np.gradient(v, dt)
    sign = v / np.hypot(v, SIGN_SMOOTHING)
    f = np.fft.rfftfreq(len(trace), dt)
    sel = (f >= band[0]) & (f <= band[1])
    if np.count_nonzero(sel) < 20:
        raise ValueError(f"rigid-body band {band[0]:.3g}–{band[1]:.3g} Hz holds too few bins")
    h = current_response(f[sel], stage.omega_cc, stage.omega_comp, stage.comp_order,
                         stage.comp_damping)
    thrust = stage.torque_constant / stage.R * h * np.fft.rfft(trace.current)[sel]
    cols = np.column_stack([np.fft.rfft(a)[sel] for a in (acc, sign, v)])
    a = np.vstack([cols.real, cols.imag])
    b = np.r_[thrust.real, thrust.imag]
    norm = np.linalg.norm(a, axis=0)
    coef, *_ = np.linalg.lstsq(a / norm, b, rcond=None)
    mass, coulomb, viscous = coef / norm
    coulomb, viscous = max(float(coulomb), 0.0), max(float(viscous), 0.0)
    return SweepFriction(coulomb, viscous, float(mass), (float(band[0]), float(band[1])),
                         coulomb * sign + viscous * v)


def without_friction(
    trace: Trace, stage: StageParameters, friction: SweepFriction, f_max: float
) -> Trace:
    """Return the trace with the friction force taken out of its current command.

    The force is referred to the command through the current response, ``ΔI = R/(K_t Ĥ)·F``,
    up to ``f_max`` [Hz] (above it the FRF is not used, and 1/Ĥ only amplifies the
    friction's sharp edges).

    Returns
    -------
    Trace
        Same metadata; ``current`` replaced.
    """
    dt = trace.sample_period
    f = np.fft.rfftfreq(len(trace), dt)
    h = current_response(f, stage.omega_cc, stage.omega_comp, stage.comp_order,
                         stage.comp_damping)
    spectrum = np.fft.rfft(friction.force) * stage.R / stage.torque_constant
    spectrum = np.where(f <= f_max, spectrum / h, 0.0)
    delta = np.fft.irfft(spectrum, len(trace))
    return dataclasses.replace(trace, current=trace.current - delta)
