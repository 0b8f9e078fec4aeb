"""Phase-lag compensation (paper Section 5.2, Fig. 9): current-response model and alignment.

Two pieces, both computed once from :class:`~cutforce.stage.StageParameters`:

* :func:`current_response_model` — the current response H(s) of Eq. (8),
  ``H(s) = ωcc/(s+ωcc) · ωcomp/(s+ωcomp)`` (``ωcomp = inf``: no second lag; optionally a
  second-order extra lag ``ωcomp²/(s² + 2ζωcomp s + ωcomp²)``), discretized
  exactly for a staircase (zero-order-hold) current command, *averaged with the triangular
  kernel of the backward second difference* so that the current term and the acceleration
  terms of Eq. (7) describe the same instant (see :class:`CurrentModel`).
* :func:`alignment` — shift registers that make every logged signal as late as the most
  delayed one (the paper's T1, T2, T3).

By default dead times are rounded to whole samples (``round(dead_time / sample_period)``); a
residual misalignment of at most half a sample per signal remains when they are not
multiples of the sample period (25 µs at 50 µs: 3.6° at 400 Hz). With ``fractional=True``
the positions are delayed by the exact fractional amount: an integer shift followed by a
third-order Lagrange interpolator (:func:`lagrange_taps`, four taps, used with its delay in
[1, 2) samples where its error is smallest: a magnitude error below 3·10⁻⁴ and a delay
error below 0.002 µs up to 1 kHz at 50 µs). The current keeps a whole-sample shift (its
dead time is 0 on every drive we know; the logged command is the reference), and the common
delay grows by one sample so that no signal needs a sample from the future.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from cutforce.models.current import lag_state_space
from cutforce.stage import StageParameters

#: Maximum state dimension of the current model inside the numba kernel.
MAX_CURRENT_STATES = 3
#: Taps of the fractional-delay interpolator (third-order Lagrange).
FRACTIONAL_TAPS = 4


@dataclass(frozen=True)
class CurrentModel:
    """Discrete current-response model as the observer kernel uses it.

    With the state ξ[j] of H sampled at t_j and the (aligned) current command w[j] held
    over [t_j, t_{j+1}), the triangle-weighted mean of the actual current around t_{j-1}
    (the instant a backward second difference at j represents) is exactly::

        Ī[j] = r·ξ[j-2] + g2·w[j-2] + g1·w[j-1]
        ξ[j-1] = Φ ξ[j-2] + Γ w[j-2]                       (ZOH-exact, Eq. 8)

    Without a current model (H = 1) this reduces to ``Ī = (w[j-2] + w[j-1]) / 2``: a
    staircase value describes the middle of its hold interval.

    Parameters
    ----------
    r : ndarray, shape (m,)
        Output row acting on ξ[j-2], zero-padded to m = max(2, n_states) entries.
    g2, g1 : float
        Weights of w[j-2] and w[j-1].
    phi : ndarray, shape (m, m)
        State transition over one sample (zero-padded).
    gamma : ndarray, shape (m,)
        Input vector over one sample (zero-padded).
    steady_state : ndarray, shape (m,)
        State per unit constant current (used to start at rest).
    n_states : int
        0 (no model) to :data:`MAX_CURRENT_STATES`.
    """

    r: np.ndarray
    g2: float
    g1: float
    phi: np.ndarray
    gamma: np.ndarray
    steady_state: np.ndarray
    n_states: int

    def kernel_array(self) -> np.ndarray:
        """Pack as ``[r, g2, g1, Φ (row-major), Γ, steady state]``, padded to 3 states."""
        m = MAX_CURRENT_STATES
        k = self.r.shape[0]
        phi = np.zeros((m, m))
        phi[:k, :k] = self.phi

        def pad(v: np.ndarray) -> np.ndarray:
            return np.concatenate([v, np.zeros(m - k)])

        return np.concatenate(
            [pad(self.r), [self.g2, self.g1], phi.ravel(), pad(self.gamma),
             pad(self.steady_state)]
        ).astype(np.float64)


def current_response_model(
    omega_cc: float,
    omega_comp: float,
    sample_period: float,
    comp_order: int = 1,
    comp_damping: float = 1.0,
) -> CurrentModel:
    """Discretize Eq. (8) for the kernel, averaged like the second difference.

    Parameters
    ----------
    omega_cc : float
        Current-loop bandwidth [rad/s]; ``inf`` for none.
    omega_comp : float
        Extra identified lag [rad/s]; ``inf`` for none.
    sample_period : float
        Sample period [s].
    comp_order, comp_damping
        Order (1 or 2) and ζ of the extra lag
        (:func:`~cutforce.models.current.lag_state_space`).

    Returns
    -------
    CurrentModel
        Exact for a staircase current command (Van Loan integrals of the matrix exponential).
    """
    if not sample_period > 0:
        raise ValueError(f"sample_period must be positive, got {sample_period}")
    for w in (omega_cc, omega_comp):
        if not w > 0:
            raise ValueError(f"current-response bandwidths must be positive, got {w}")
    if comp_order not in (1, 2):
        raise ValueError(f"comp_order must be 1 or 2, got {comp_order!r}")
    a, b, c = lag_state_space(omega_cc, omega_comp, comp_order, comp_damping)
    n = a.shape[0]
    pad = max(2, n)
    if n == 0:
        zero = np.zeros(pad)
        return CurrentModel(zero, 0.5, 0.5, np.zeros((pad, pad)), zero.copy(), zero.copy(), 0)
    dt = sample_period
    # F = [[A, B], [0, 0]]: exp(F τ) = [[e^{Aτ}, Γ(τ)], [0, 1]]
    m = n + 1
    f = np.zeros((m, m))
    f[:n, :n] = a
    f[:n, n:] = b
    # Van Loan: exp([[F, I, 0], [0, 0, I], [0, 0, 0]] dt) holds ∫ e^{Fτ} and ∫ (dt-τ) e^{Fτ}
    big = np.zeros((3 * m, 3 * m))
    big[:m, :m] = f
    big[:m, m : 2 * m] = np.eye(m)
    big[m : 2 * m, 2 * m :] = np.eye(m)
    e = scipy.linalg.expm(big * dt)
    ef = e[:m, :m]
    s0 = e[:m, m : 2 * m]  # ∫_0^dt e^{Fτ} dτ
    s1 = e[:m, 2 * m :]  # ∫_0^dt (dt - τ) e^{Fτ} dτ
    rising = (dt * s0 - s1) / dt**2  # weight τ/dt² over [t_{j-2}, t_{j-1})
    falling = s1 / dt**2  # weight (dt-τ)/dt² over [t_{j-1}, t_j)
    phi, gamma = ef[:n, :n], ef[:n, n]
    p1, q1 = rising[:n, :n], rising[:n, n]
    p2, q2 = falling[:n, :n], falling[:n, n]
    r = c @ (p1 + p2 @ phi)  # Ī = C(P1 ξ[j-2] + Q1 w[j-2] + P2 ξ[j-1] + Q2 w[j-1])
    g2 = float((c @ (q1 + p2 @ gamma))[0])
    g1 = float((c @ q2)[0])
    steady = -np.linalg.solve(a, b[:, 0])
    out_r = np.zeros(pad)
    out_r[:n] = r[0]
    out_phi = np.zeros((pad, pad))
    out_phi[:n, :n] = phi
    out_gamma = np.zeros(pad)
    out_gamma[:n] = gamma
    out_ss = np.zeros(pad)
    out_ss[:n] = steady
    return CurrentModel(out_r, g2, g1, out_phi, out_gamma, out_ss, n)


def lagrange_taps(delay: float) -> tuple[float, float, float, float]:
    """Taps h of ``y[k] = Σ_i h_i x[k − i]`` ≈ x(t_k − delay·T): third-order Lagrange.

    Parameters
    ----------
    delay : float
        [samples], in [0, 3]; most accurate in [1, 2]. A whole number gives one tap 1, the
        others exactly 0.

    Returns
    -------
    tuple of 4 float
    """
    if not 0.0 <= delay <= 3.0:
        raise ValueError(f"delay must lie in [0, 3] samples, got {delay!r}")
    taps = []
    for k in range(FRACTIONAL_TAPS):
        h = 1.0
        for i in range(FRACTIONAL_TAPS):
            if i != k:
                h *= (delay - i) / (k - i)  # h_k = Π_{i≠k} (d − i)/(k − i)
        taps.append(float(h))
    return tuple(taps)  # type: ignore[return-value]


@dataclass(frozen=True)
class Alignment:
    """Alignment of the three logged signals.

    Parameters
    ----------
    current_shift, motor_shift, table_shift : int
        Shift-register lengths T1, T2, T3 in samples (with ``fractional``: the integer part
        in front of each position's interpolator).
    dead_samples : int
        Common dead time of the aligned signals [samples] (the largest rounded dead time;
        with ``fractional`` one more than the largest dead time rounded up).
    motor_taps, table_taps : tuple of float or None
        Interpolator taps after the shift (:func:`lagrange_taps`); None: whole samples.
    """

    current_shift: int
    motor_shift: int
    table_shift: int
    dead_samples: int
    motor_taps: tuple[float, ...] | None = None
    table_taps: tuple[float, ...] | None = None

    @property
    def fractional(self) -> bool:
        """Whether the positions pass a fractional-delay interpolator."""
        return self.motor_taps is not None

    @property
    def max_shift(self) -> int:
        """Oldest sample read [samples] (shift plus the interpolator's span)."""
        span = FRACTIONAL_TAPS - 1 if self.fractional else 0
        return max(self.current_shift, self.motor_shift + span, self.table_shift + span)

    def position_delays(self) -> tuple[float, float]:
        """Delays the alignment gives the motor angle and the table position [samples]."""
        if not self.fractional:
            return float(self.motor_shift), float(self.table_shift)
        assert self.motor_taps is not None
        assert self.table_taps is not None
        k = np.arange(FRACTIONAL_TAPS)
        return (self.motor_shift + float(np.dot(self.motor_taps, k)),
                self.table_shift + float(np.dot(self.table_taps, k)))


def _samples(value: float, sample_period: float) -> int:
    # the 1e-9 guard keeps 0.7 ms / 50 µs = 14.000000000000002 at 14
    return math.floor(value / sample_period + 0.5 + 1e-9)


def alignment(
    stage: StageParameters, sample_period: float, fractional: bool = False
) -> Alignment:
    """Shift registers that delay every signal to the most delayed one.

    Parameters
    ----------
    stage : StageParameters
        Uses ``current_dead_time``, ``motor_dead_time`` and ``table_dead_time``.
    sample_period : float
        Sample period [s].
    fractional : bool
        Delay the positions by their exact fractional amounts (module docstring) instead
        of rounding the dead times to whole samples.

    Returns
    -------
    Alignment
        For the paper's 0 / 0.7 / 0.3 ms at 50 µs: shifts 14 / 0 / 8 samples
        (T1, T2, T3 = 0.7, 0, 0.4 ms), common dead time 14 samples.
    """
    current = _samples(stage.current_dead_time, sample_period)
    if not fractional:
        dead = [
            current,
            _samples(stage.motor_dead_time, sample_period),
            _samples(stage.table_dead_time, sample_period),
        ]
        top = max(dead)
        return Alignment(top - dead[0], top - dead[1], top - dead[2], top)
    motor = stage.motor_dead_time / sample_period
    table = stage.table_dead_time / sample_period
    top = max(current, math.ceil(max(motor, table) - 1e-9) + 1)
    shifts, taps = [], []
    for dead in (motor, table):
        delay = top - dead  # >= 1 sample
        base = max(math.floor(delay + 1e-9) - 1, 0)
        shifts.append(base)
        taps.append(lagrange_taps(min(max(delay - base, 0.0), 3.0)))
    return Alignment(top - current, shifts[0], shifts[1], top, taps[0], taps[1])


NO_ALIGNMENT = Alignment(0, 0, 0, 0)
