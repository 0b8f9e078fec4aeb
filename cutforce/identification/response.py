"""Model frequency responses as a sweep measures them: mechanics × current lag × logging.

What the FRFs of :mod:`.frf` estimate, factor by factor (s = jω, T the sample period)::

    a_t/F_m  (measured) = P_t(s) · H(s) · Z(ω) · e^{−s T_b}
    R·α_m/F_m (measured) = P_m(s) · H(s) · Z(ω) · e^{−s T_a}

* ``P_t``, ``P_m`` — table and motor-side acceleration per motor thrust F_m = K_t·I/R of
  the mechanics (:func:`dual_inertia_accelerations`, :func:`chain_accelerations`);
* ``H(s) = ωcc/(s+ωcc) · ωcomp/(s+ωcomp)`` — the current response, paper Eq. (8);
* ``Z(ω) = sinc³(fT) · e^{−jω·1.5T}`` — the logging chain (:func:`logging_response`): the
  current command is a staircase (zero-order hold: ``sinc(fT)·e^{−jωT/2}``) and the
  accelerations are backward second differences of sampled positions
  (``(1−z⁻¹)²/T² = (jω)²·sinc²(fT)·e^{−jωT}``);
* ``e^{−sT}`` — the dead time of each logged position relative to the command.

With this split a dead time means exactly what the observers' ``motor_dead_time`` and
``table_dead_time`` mean (:mod:`cutforce.observers.lag`): the logged sample k is the
position at ``t_k − T`` while command k acts over ``[t_k, t_{k+1})``. The half-sample delays
of the hold and of each difference are known and are *not* part of T.

Aliasing of the sampled positions is neglected: for a plant whose position response falls
as 1/ω² it is below 1e-4 of the response up to a tenth of the sample rate.

Mechanics use table-equivalent coordinates: the motor side as a mass ``J = J_r/R²`` [kg]
at ``u = R·θ_m`` [m] with viscous damping ``D = D_r/R²`` [N·s/m]; springs in N/m, spring
dampers in N·s/m.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "chain_accelerations",
    "current_response",
    "dead_time_response",
    "dual_inertia_accelerations",
    "logging_response",
]


def logging_response(frequency: np.ndarray, sample_period: float) -> np.ndarray:
    """Response of the logging chain: staircase command and backward second differences.

    Parameters
    ----------
    frequency : ndarray
        [Hz].
    sample_period : float
        [s].

    Returns
    -------
    ndarray of complex
        ``sinc³(fT)·exp(−j·2πf·1.5T)``: the backward-difference acceleration of positions
        driven by a held command, per true acceleration driven by a smooth one.
    """
    f = np.asarray(frequency, dtype=float)
    t = float(sample_period)
    return np.sinc(f * t) ** 3 * np.exp(-1.5j * 2.0 * math.pi * f * t)


def current_response(
    frequency: np.ndarray,
    omega_cc: float,
    omega_comp: float,
    comp_order: int = 1,
    comp_damping: float = 1.0,
) -> np.ndarray:
    """Return the current response H(jω) = ωcc/(jω+ωcc) · ωcomp/(jω+ωcomp), Eq. (8).

    Parameters
    ----------
    frequency : ndarray
        [Hz].
    omega_cc, omega_comp : float
        [rad/s]; ``inf`` leaves the factor out.
    comp_order, comp_damping
        With ``comp_order`` 2 the extra lag is ωcomp²/(s² + 2ζ ωcomp s + ωcomp²), ζ =
        ``comp_damping``.

    Returns
    -------
    ndarray of complex
    """
    s = 2j * math.pi * np.asarray(frequency, dtype=float)
    out = np.ones_like(s)
    if math.isfinite(omega_cc):
        out = out * (omega_cc / (s + omega_cc))
    if math.isfinite(omega_comp):
        w = omega_comp
        if comp_order == 2:
            out = out * (w * w / (s * s + 2.0 * comp_damping * w * s + w * w))
        else:
            out = out * (w / (s + w))
    return out


def dead_time_response(frequency: np.ndarray, dead_time: float) -> np.ndarray:
    """``exp(−j·2πf·T)`` for a dead time T [s] at ``frequency`` [Hz]."""
    return np.exp(-2j * math.pi * np.asarray(frequency, dtype=float) * dead_time)


def dual_inertia_accelerations(
    frequency: np.ndarray,
    motor_mass: float,
    table_mass: float,
    stiffness: float,
    spring_damping: float = 0.0,
    motor_damping: float = 0.0,
    table_damping: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Dual-inertia accelerations per motor thrust, in closed form (Eqs. 1, 2 and 5).

    ``J s² u = F − D s u − k(s)(u − x)`` and ``M s² x = k(s)(u − x) − C s x`` with
    ``k(s) = K + c s`` (the screw-nut spring and its damper).

    Parameters
    ----------
    frequency : ndarray
        [Hz].
    motor_mass : float
        J = J_r / R² [kg].
    table_mass : float
        M_t [kg].
    stiffness : float
        K_r [N/m].
    spring_damping : float
        c [N·s/m], damper across the spring.
    motor_damping : float
        D = D_r / R² [N·s/m], motor side to ground.
    table_damping : float
        C_t [N·s/m], table to ground.

    Returns
    -------
    table, motor : ndarray of complex
        a_t / F_m and R·α_m / F_m [1/kg] (``frequency`` > 0; at 0 Hz an undamped rigid
        body gives 0/0).
    """
    s = 2j * math.pi * np.asarray(frequency, dtype=float)
    j, m, d, c = motor_mass, table_mass, motor_damping, table_damping
    k = stiffness + spring_damping * s
    # det/s: (Js + D)(Ms + C)s + k((J+M)s + D + C); one factor s of Eq. (5)'s determinant
    # cancels against s² of the accelerations, so the expression holds down to f = 0
    den = (j * s + d) * (m * s + c) * s + k * ((j + m) * s + d + c)
    table = s * k / den
    motor = s * (m * s * s + c * s + k) / den
    return table, motor


def chain_accelerations(
    frequency: np.ndarray,
    masses: np.ndarray,
    stiffnesses: np.ndarray,
    spring_damping: np.ndarray | None = None,
    ground_damping: np.ndarray | None = None,
    table_index: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """N-mass chain accelerations per motor thrust (table-equivalent coordinates).

    Element 0 is the motor side (J_r/R² [kg]); spring i joins elements i and i+1. The
    thrust acts on element 0, the linear encoder reads element ``table_index``.

    Parameters
    ----------
    frequency : ndarray, shape (nf,)
        [Hz].
    masses : ndarray, shape (N,)
        [kg].
    stiffnesses : ndarray, shape (N-1,)
        [N/m].
    spring_damping : ndarray, shape (N-1,), optional
        [N·s/m].
    ground_damping : ndarray, shape (N,), optional
        Viscous damping of each element to ground [N·s/m].
    table_index : int
        Element read by the linear encoder.

    Returns
    -------
    table, motor : ndarray of complex, shape (nf,)
        a_t / F_m and R·α_m / F_m [1/kg].
    """
    f = np.atleast_1d(np.asarray(frequency, dtype=float))
    m = np.asarray(masses, dtype=float)
    k = np.asarray(stiffnesses, dtype=float)
    n = m.size
    if k.size != n - 1:
        raise ValueError(f"{n} masses need {n - 1} stiffnesses, got {k.size}")
    c = np.zeros(n - 1) if spring_damping is None else np.asarray(spring_damping, dtype=float)
    g = np.zeros(n) if ground_damping is None else np.asarray(ground_damping, dtype=float)
    s = 2j * math.pi * f
    # dynamic stiffness Z(s) = M s² + C s + K; the rigid-body zero of Z at s = 0 is avoided
    # by solving for the velocity V = s·X: (M s + C + K/s) V = F, acceleration = s·V
    ks = k[None, :] / np.where(s == 0, 1.0, s)[:, None] + c[None, :]
    z = np.zeros((f.size, n, n), dtype=complex)
    idx = np.arange(n)
    z[:, idx, idx] = m[None, :] * s[:, None] + g[None, :]
    z[:, idx[:-1], idx[:-1]] += ks
    z[:, idx[1:], idx[1:]] += ks
    z[:, idx[:-1], idx[1:]] -= ks
    z[:, idx[1:], idx[:-1]] -= ks
    rhs = np.zeros((f.size, n, 1), dtype=complex)
    rhs[:, 0, 0] = 1.0
    at_zero = s == 0
    if np.any(at_zero):
        # the limit s → 0: a rigid body accelerating as 1/Σm, or at rest if damped to ground
        z[at_zero] = np.eye(n)
        rhs[at_zero, :, 0] = 0.0
    vel = np.linalg.solve(z, rhs)[:, :, 0]
    acc = vel * s[:, None]
    if np.any(at_zero):
        acc[at_zero, :] = 0.0 if np.any(g > 0) else 1.0 / m.sum()
    return acc[:, table_index], acc[:, 0]
