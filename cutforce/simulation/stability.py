r"""Analytic regenerative stability of a milling cut with one tool mode along the feed.

With the mode's compliance ``G(s) = 1/(m s² + c s + k)`` and the dynamic chip of
:mod:`cutforce.simulation.process_force`, the dynamic feed force is
``F = −K_s(t)·a·(w(t) − w(t − τ))`` with the directional factor

.. math::

    K_s(t) = \sum_{j\ \mathrm{in\ cut}} \sin\varphi_j\,
             (K_{tc}\cos\varphi_j + K_{rc}\sin\varphi_j).

The zero-order approximation (Altintas & Budak 1995) replaces ``K_s(t)`` by its mean over a
tooth period, ``K_s = z/(2π)·∫ sin φ (K_tc cos φ + K_rc sin φ) dφ`` over the engagement, and
the characteristic equation ``1 + K_s·a·(1 − e^{−sτ})·G(s) = 0`` gives on the stability
boundary

.. math::  a_{lim} = -\frac{1}{2 K_s \operatorname{Re} G(i\omega_c)},\qquad
           \omega_c\tau = \varepsilon + 2\pi k,\quad \varepsilon = 2\pi + 2\arctan(-G_R/G_I)

(ε ∈ (π, 2π) the phase between the inner and the outer wave, k = 0, 1, … the lobe). For a slot
with an even number of flutes z ≥ 4 the directional factor is constant (``K_s(t) = K_rc·z/4``:
the sin 2φ terms of the flutes in the cut cancel), so the limit is exact, not an approximation;
for two flutes it is the zero-order estimate of a strongly time-varying system.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from cutforce.simulation.process import ToolMode

__all__ = [
    "StabilityLimit",
    "absolute_limit",
    "compliance",
    "directional_factor",
    "stability_limit",
]


@dataclass(frozen=True)
class StabilityLimit:
    """Critical axial depth at one spindle speed.

    Parameters
    ----------
    depth : float
        Critical axial depth a_lim [m].
    chatter_frequency : float
        Frequency of the vibration that starts at a_lim [Hz].
    lobe : int
        Lobe number k (whole waves between successive teeth).
    spindle_speed : float
        [min⁻¹].
    """

    depth: float
    chatter_frequency: float
    lobe: int
    spindle_speed: float


def compliance(mode: ToolMode, frequency: np.ndarray | float) -> np.ndarray:
    """Tool-tip FRF G(iω) = 1/(k (1 − r² + 2iζr)) [m/N], r = f/f_n.

    Parameters
    ----------
    mode : ToolMode
    frequency : array_like
        [Hz].

    Returns
    -------
    ndarray of complex
    """
    r = np.asarray(frequency, dtype=float) / mode.frequency
    return 1.0 / (mode.stiffness * (1.0 - r * r + 2j * mode.damping * r))


def directional_factor(
    flutes: int, start_angle: float, exit_angle: float, Ktc: float, Krc: float
) -> float:
    """Mean directional factor K_s [N/m²] (zero-order approximation, see the module doc).

    Parameters
    ----------
    flutes : int
        z.
    start_angle, exit_angle : float
        Engagement φ_st, φ_ex [rad].
    Ktc, Krc : float
        Cutting coefficients [N/m²].

    Returns
    -------
    float
        ``z/(2π)·[K_tc (sin²φ)/2 + K_rc (φ/2 − sin 2φ/4)]`` from φ_st to φ_ex.
    """

    def primitive(p: float) -> float:
        return Ktc * 0.5 * math.sin(p) ** 2 + Krc * (0.5 * p - 0.25 * math.sin(2.0 * p))

    return flutes / (2.0 * math.pi) * (primitive(exit_angle) - primitive(start_angle))


def absolute_limit(mode: ToolMode, directional: float) -> float:
    """Smallest critical depth over all speeds, ``−1/(2 K_s min Re G) = 2kζ(1+ζ)/K_s`` [m].

    Parameters
    ----------
    mode : ToolMode
    directional : float
        K_s [N/m²], > 0.

    Returns
    -------
    float
    """
    if not directional > 0:
        raise ValueError(f"directional factor must be positive, got {directional!r}")
    zeta = mode.damping
    return 2.0 * mode.stiffness * zeta * (1.0 + zeta) / directional


def _phase(mode: ToolMode, frequency: float) -> float:
    g = complex(compliance(mode, frequency))
    return 2.0 * math.pi + 2.0 * math.atan(-g.real / g.imag)


def stability_limit(
    mode: ToolMode, directional: float, spindle_speed: float, flutes: int
) -> StabilityLimit:
    """Critical depth at a spindle speed: the lowest lobe through that speed.

    Parameters
    ----------
    mode : ToolMode
    directional : float
        K_s [N/m²] (:func:`directional_factor`).
    spindle_speed : float
        [min⁻¹].
    flutes : int
        z (the tooth period is 60/(z·n)).

    Returns
    -------
    StabilityLimit
    """
    if not spindle_speed > 0:
        raise ValueError(f"spindle_speed must be positive [min^-1], got {spindle_speed!r}")
    tau = 60.0 / (flutes * spindle_speed)
    f_lo = mode.frequency * (1.0 + 1e-9)  # Re G < 0 above the natural frequency
    f_hi = mode.frequency * 50.0

    def residual(f: float, k: int) -> float:
        return 2.0 * math.pi * f * tau - _phase(mode, f) - 2.0 * math.pi * k

    best: StabilityLimit | None = None
    k0 = max(0, math.floor(residual(f_lo, 0) / (2.0 * math.pi)) + 1)
    for k in range(k0, k0 + 40):
        if residual(f_hi, k) <= 0:
            break
        f = scipy.optimize.brentq(residual, f_lo, f_hi, args=(k,), xtol=1e-10)
        depth = -1.0 / (2.0 * directional * float(compliance(mode, f).real))
        if best is None or depth < best.depth:
            best = StabilityLimit(depth, f, k, float(spindle_speed))
    if best is None:
        raise ValueError("no stability lobe found below 50 times the mode frequency")
    return best
