"""The per-sample loop of the steady-state Kalman force observer (numba).

One pass per sample: shift registers (dead-time alignment, as :mod:`._kernel`), the
steady-state filter in one-matrix form, the friction lookup for the next step and the
status code. All memory between calls lives in one float64 ``state`` array, so any
chunking gives the same arithmetic in the same order, bit for bit.

With the aligned current command w, positions y = [θ_m, x_t] and friction f, the filter is
(``Ā = (I − L C) A``, ``B̄ = (I − L C) B``, L the steady-state gain)::

    x̂[j] = Ā x̂[j−1] + B̄ [w[j−1], f[j−1]] + L y[j]         (predict + correct)
    F̂[j] = h · x̂[j]                                        (force states summed)

State layout (``HEADER`` entries, then the estimate x̂ of length n, then three ring buffers
of length ``L`` = a power of two): ``[count, v_smooth, settle countdown, last friction row,
w[j−1], f[j−1], x̂, current ring, motor ring, table ring]``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba
import numpy as np

from cutforce.observers._kernel import OK, STARTUP, delayed, friction_step
from cutforce.observers.base import DEFAULT_VELOCITY_CUTOFF

if TYPE_CHECKING:
    from cutforce.friction.map import FrictionMap
    from cutforce.observers.lag import Alignment

HEADER = 6

PAR_DT = 0
PAR_SHIFT_CURRENT = 1
PAR_SHIFT_MOTOR = 2
PAR_SHIFT_TABLE = 3
PAR_STARTUP = 4
PAR_RING = 5  # ring length (power of two)
PAR_USE_FRICTION = 6
PAR_MIN_SPEED = 7  # [m/s]
PAR_BETA = 8  # smoothing factor of the direction velocity
PAR_SETTLE = 9  # settling samples after friction compensation switches
PAR_COVER_SPEED = 10  # [m/s]
PAR_FRACTIONAL = 11  # 1: positions through the fractional-delay interpolator
PAR_MOTOR_TAPS = 12  # four taps
PAR_TABLE_TAPS = 16  # four taps
N_PAR = 20

_NO_FRICTION_GRID = np.array([0.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0])
_NO_FRICTION_VALUES = np.zeros((2, 1))


@numba.njit(cache=True)
def kalman_kernel(
    current, motor_angle, table_position, state, par, a_bar, b_bar, gain, force_row, rest,
    fgrid, fvals, force, status, pos_out, vel_out, report,
):  # pragma: no cover - compiled
    """Process one chunk; see the module docstring for the array layouts.

    ``a_bar`` (n, n), ``b_bar`` (n, 2), ``gain`` (n, 2), ``force_row`` (n,) and ``rest``
    (n, 4): the estimate for constant ``[w, f, θ_m, x_t]`` (start at rest).
    """
    n_in = current.shape[0]
    if n_in == 0:
        return
    n = a_bar.shape[0]
    inv_dt = 1.0 / par[PAR_DT]
    n1 = int(par[PAR_SHIFT_CURRENT])
    n2 = int(par[PAR_SHIFT_MOTOR])
    n3 = int(par[PAR_SHIFT_TABLE])
    startup = int(par[PAR_STARTUP])
    ring = int(par[PAR_RING])
    mask = ring - 1
    use_friction = par[PAR_USE_FRICTION] > 0.0
    min_speed = par[PAR_MIN_SPEED]
    cover_speed = par[PAR_COVER_SPEED]
    beta = par[PAR_BETA]
    settle = int(par[PAR_SETTLE])
    frac = par[PAR_FRACTIONAL] > 0.0
    hm0, hm1 = par[PAR_MOTOR_TAPS], par[PAR_MOTOR_TAPS + 1]
    hm2, hm3 = par[PAR_MOTOR_TAPS + 2], par[PAR_MOTOR_TAPS + 3]
    ht0, ht1 = par[PAR_TABLE_TAPS], par[PAR_TABLE_TAPS + 1]
    ht2, ht3 = par[PAR_TABLE_TAPS + 2], par[PAR_TABLE_TAPS + 3]
    bx = HEADER
    bi = HEADER + n
    bm = bi + ring
    bt = bm + ring
    aux = pos_out.shape[0] > 0

    count = int(state[0])
    if count == 0:
        # start at rest: the signals are taken as constant before the first sample
        for i in range(ring):
            state[bi + i] = current[0]
            state[bm + i] = motor_angle[0]
            state[bt + i] = table_position[0]
        state[1] = 0.0
        state[2] = 0.0
        state[3] = -1.0
        state[4] = 0.0
        state[5] = 0.0
    vs = state[1]
    countdown = int(state[2])
    last_row = int(state[3])  # -1: friction not subtracted at the previous sample
    w_prev = state[4]
    f_prev = state[5]
    x = np.empty(n)
    xn = np.empty(n)
    for r in range(n):
        x[r] = state[bx + r]

    for k in range(n_in):
        j = count + k
        state[bi + (j & mask)] = current[k]
        state[bm + (j & mask)] = motor_angle[k]
        state[bt + (j & mask)] = table_position[k]
        # shift registers T1, T2, T3 (paper Fig. 9): every signal as late as the latest
        w = state[bi + ((j - n1) & mask)]
        if frac:  # fractional dead times: interpolated positions
            m0 = delayed(state, bm, j - n2, mask, hm0, hm1, hm2, hm3)
            t0 = delayed(state, bt, j - n3, mask, ht0, ht1, ht2, ht3)
            t1 = delayed(state, bt, j - n3 - 1, mask, ht0, ht1, ht2, ht3)
        else:
            m0 = state[bm + ((j - n2) & mask)]
            t0 = state[bt + ((j - n3) & mask)]
            t1 = state[bt + ((j - n3 - 1) & mask)]
        vs += beta * ((t0 - t1) * inv_dt - vs)  # smoothed v_t for the friction direction
        if j == 0:
            # x̂ = (I − Ā)⁻¹ (B̄ [w, 0] + L y): the estimator's rest state for these signals
            for r in range(n):
                xn[r] = rest[r, 0] * w + rest[r, 2] * m0 + rest[r, 3] * t0
        else:
            # x̂ = Ā x̂ + B̄ [w, f] + L y   (x̂⁻ = A x̂ + B u;  x̂ = x̂⁻ + L (y − C x̂⁻))
            for r in range(n):
                acc = b_bar[r, 0] * w_prev + b_bar[r, 1] * f_prev
                acc += gain[r, 0] * m0 + gain[r, 1] * t0
                for c in range(n):
                    acc += a_bar[r, c] * x[c]
                xn[r] = acc
        y = 0.0
        for r in range(n):
            x[r] = xn[r]
            y += force_row[r] * xn[r]  # F̂ = h x̂
        force[k] = y

        # friction over the coming step [t_j, t_{j+1}): a known input of the model (Eq. 4)
        fric = 0.0
        code = OK
        if use_friction:
            fric, code, last_row, countdown = friction_step(
                vs, t0, j, last_row, countdown, min_speed, cover_speed, settle, fgrid, fvals,
                report,
            )
        if j < startup:
            code = STARTUP
        status[k] = code
        if aux:
            pos_out[k] = t0
            vel_out[k] = vs
        w_prev = w
        f_prev = fric

    state[0] = count + n_in
    state[1] = vs
    state[2] = countdown
    state[3] = last_row
    state[4] = w_prev
    state[5] = f_prev
    for r in range(n):
        state[bx + r] = x[r]


def state_length(n_states: int, ring: int) -> int:
    """Length of the kernel's ``state`` array for ``n_states`` and ring length ``ring``."""
    return HEADER + n_states + 3 * ring


def empty_aux() -> np.ndarray:
    """Zero-length array that tells the kernel not to write auxiliary outputs."""
    return np.empty(0, dtype=np.float64)


def pack_parameters(
    sample_period: float,
    shifts: Alignment,
    startup: int,
    settle: int,
    ring: int,
    friction: FrictionMap | None,
    velocity_cutoff: float | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Return ``(par, fgrid, fvals, velocity_cutoff)`` for :func:`kalman_kernel`.

    ``velocity_cutoff`` None takes the friction map's, else
    :data:`~cutforce.observers.base.DEFAULT_VELOCITY_CUTOFF`.
    """
    par = np.zeros(N_PAR)
    par[PAR_DT] = sample_period
    par[PAR_SHIFT_CURRENT] = shifts.current_shift
    par[PAR_SHIFT_MOTOR] = shifts.motor_shift
    par[PAR_SHIFT_TABLE] = shifts.table_shift
    par[PAR_STARTUP] = startup
    par[PAR_SETTLE] = settle
    par[PAR_RING] = ring
    if shifts.fractional:
        par[PAR_FRACTIONAL] = 1.0
        par[PAR_MOTOR_TAPS : PAR_MOTOR_TAPS + 4] = shifts.motor_taps
        par[PAR_TABLE_TAPS : PAR_TABLE_TAPS + 4] = shifts.table_taps
    if friction is not None:
        fgrid, fvals = friction.kernel_arrays()
        par[PAR_USE_FRICTION] = 1.0
        par[PAR_MIN_SPEED] = friction.min_speed
        par[PAR_COVER_SPEED] = friction.cover_speed
        if velocity_cutoff is None:
            velocity_cutoff = friction.velocity_cutoff
    else:
        fgrid, fvals = _NO_FRICTION_GRID.copy(), _NO_FRICTION_VALUES.copy()
    if velocity_cutoff is None:
        velocity_cutoff = DEFAULT_VELOCITY_CUTOFF
    if not velocity_cutoff > 0:
        raise ValueError(f"velocity_cutoff must be positive, got {velocity_cutoff!r}")
    # first-order low-pass of the direction velocity: v_s += β (v − v_s)
    par[PAR_BETA] = 1.0 - math.exp(-2.0 * math.pi * velocity_cutoff * sample_period)
    return par, fgrid, fvals, float(velocity_cutoff)
