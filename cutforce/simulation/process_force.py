r"""Milling force of a process run: tool events, wear, blocks of material and regenerative chatter.

The force law is that of :mod:`cutforce.simulation.milling` (Altintas, *Manufacturing
Automation*, ch. 2 and 3), with the chip thickness taken from the surface the earlier flutes
actually left:

.. math::

    h_j(t) = \max\Bigl(0,\ \min_{m=1..z}\bigl[d\,(\xi(t) - \xi(t - m\tau))
             + r_j(t) - r_{j+m}(t - m\tau)\bigr]\Bigr)\,\sin\varphi_j

with τ = 60/(z·n) the tooth period, ``ξ = x_table − w`` the tool centre in table coordinates
(table position less the tool's deflection w), d = ±1 the direction of travel, and
``r_j(t)`` the radius of flute j at time t (runout, minus the radius lost to chipping). A
broken flute cuts nothing and is skipped in the minimum, so the next flute removes what it
left. With a rigid tool at constant feed the bracket is ``f_z + r_j − r_{j+1}`` and the force
equals :func:`~cutforce.simulation.milling.feed_force_exact` (tests check it).

Regeneration
------------
With a tool mode (``m ẅ + c ẇ + k w = F_l``, the load force acting on the tool along +x) the
deflection enters ξ and so the chip: a cut deeper than the stability limit chatters near the
mode (:mod:`cutforce.simulation.stability` gives the analytic limit). The mode is advanced
exactly over each plant step for a force that continues the ramp of the last two steps
(first-order hold): holding the force instead would delay it by half a step, 4.5° at 1 kHz
and 25 µs, enough to move the stability limit by several per cent.

Kernel interface
----------------
:func:`process_force` is called by the stage loop once per plant step, at increasing times;
it reads the packed parameters ``params`` (:func:`pack`) and carries its state in ``state``
(:func:`new_state`): the mode state, the cut length so far, a ring of past ξ at the plant step
and, after it, the tool deflection at every logged sample (ground truth for scoring).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from cutforce.simulation.process import ProcessPlan, ToolMode

__all__ = ["new_state", "pack", "process_force", "run_force", "tool_deflection"]

TWO_PI = 2.0 * math.pi
INV_TWO_PI = 1.0 / TWO_PI

# -- packed parameters --------------------------------------------------------------------------
(
    _Z, _RADIUS, _N_AXIAL, _DZ, _K_BETA, _PITCH, _COS_STEP, _SIN_STEP,
    _KTC, _KRC, _KTE, _KRE,
    _OMEGA, _PHASE, _TOOTH, _STEP, _SAMPLE,
    _MODE, _A11, _A12, _A21, _A22, _B1, _B2, _C1, _C2,
    _WEAR_RATE, _WEAR_KT, _WEAR_KR, _WEAR_VB0,
    _N_BLOCKS, _N_EVENTS, _N_SWITCH, _RING,
    _OFF_FLUTES, _OFF_BLOCKS, _OFF_EVENTS, _OFF_SWITCH,
) = range(38)  # fmt: skip
_HEADER = 38
_BLOCK_WIDTH = 7  # start, stop, depth, φ_st(+x), φ_ex(+x), φ_st(−x), φ_ex(−x)
_EVENT_WIDTH = 4  # time, flute, kind (1 chipping, 2 breakage), radius loss
_CHIP, _BREAK = 1.0, 2.0

# -- state --------------------------------------------------------------------------------------
_S_W, _S_WDOT, _S_CUTLEN, _S_PTR, _S_CALLS, _S_LAST_X, _S_N_LOG, _S_LAST_F = range(8)
_S_HEADER = 8


def _mode_matrices(mode: ToolMode, step: float) -> tuple[NDArray, NDArray, NDArray]:
    """Exact step of ``m ẅ + c ẇ + k w = F`` for a force ramp, x = (w, ẇ).

    ``x ← A x + B F_n + C (F_n − F_{n−1})`` for ``F(t_n + s) = F_n + (F_n − F_{n−1})·s/h``:
    the top-right blocks of ``expm([[A_c, B_c, 0], [0, 0, 1/h], [0, 0, 0]]·h)``.
    """
    omega = 2.0 * math.pi * mode.frequency
    aug = np.zeros((4, 4))
    aug[:2, :2] = [[0.0, 1.0], [-(omega**2), -2.0 * mode.damping * omega]]
    aug[1, 2] = 1.0 / mode.mass
    aug[2, 3] = 1.0 / step
    e = scipy.linalg.expm(aug * step)
    return e[:2, :2], e[:2, 2], e[:2, 3]


def pack(
    plan: ProcessPlan,
    *,
    flutes: int,
    diameter: float,
    helix_angle: float,
    n_axial: int,
    flute_radii: NDArray,
    Ktc: float,
    Krc: float,
    Kte: float,
    Kre: float,
    spindle_speed: float,
    spindle_phase: float,
    plant_step: float,
    sample_period: float,
    switch_times: NDArray,
    directions: NDArray,
) -> NDArray[np.float64]:
    """Pack a plan, the tool and the run's timing for :func:`process_force`.

    Parameters
    ----------
    plan : ProcessPlan
        Blocks, events, wear and tool mode.
    flutes, diameter, helix_angle, n_axial
        Tool: z, D [m], β [rad], axial slices over the deepest block.
    flute_radii : ndarray, shape (z,)
        Flute radii with runout [m] (:meth:`MillingConditions.flute_radii`).
    Ktc, Krc, Kte, Kre : float
        Cutting [N/m²] and edge [N/m] coefficients of the sharp tool.
    spindle_speed : float
        [min⁻¹].
    spindle_phase : float
        Angle of flute 0 at t = 0 [rad].
    plant_step : float
        Time between calls [s].
    sample_period : float
        Logging period [s] (the tool deflection is recorded per logged sample).
    switch_times, directions : ndarray
        Direction schedule (:class:`~cutforce.simulation.program.PlanTrajectory`).

    Returns
    -------
    ndarray of float64
    """
    z = int(flutes)
    radius = 0.5 * diameter
    depth = max((b.axial_depth for b in plan.blocks), default=1e-3)
    dz = depth / n_axial
    k_beta = 2.0 * math.tan(helix_angle) / diameter
    tooth = 60.0 / (z * spindle_speed)
    ring = math.ceil(z * tooth / plant_step) + 4
    header = np.zeros(_HEADER)
    header[[_Z, _RADIUS, _N_AXIAL, _DZ, _K_BETA, _PITCH]] = [
        z, radius, n_axial, dz, k_beta, TWO_PI / z,
    ]  # fmt: skip
    header[_COS_STEP] = math.cos(k_beta * dz)
    header[_SIN_STEP] = math.sin(k_beta * dz)
    header[[_KTC, _KRC, _KTE, _KRE]] = [Ktc, Krc, Kte, Kre]
    header[[_OMEGA, _PHASE, _TOOTH, _STEP, _SAMPLE]] = [
        TWO_PI * spindle_speed / 60.0, spindle_phase, tooth, plant_step, sample_period,
    ]  # fmt: skip
    if plan.tool_mode is not None:
        a, b, c = _mode_matrices(plan.tool_mode, plant_step)
        header[[_MODE, _A11, _A12, _A21, _A22, _B1, _B2, _C1, _C2]] = [1.0, *a.ravel(), *b, *c]
    if plan.wear is not None:
        w = plan.wear
        header[[_WEAR_RATE, _WEAR_KT, _WEAR_KR, _WEAR_VB0]] = [
            w.rate, w.edge_tangential, w.edge_radial, w.land(0.0),
        ]  # fmt: skip
    for e in plan.events:
        if e.flute >= z:
            raise ValueError(f"event on flute {e.flute} but the tool has {z} flutes")
    pitch = np.arange(z) * (TWO_PI / z)
    flute_part = np.concatenate([np.asarray(flute_radii, float), np.cos(pitch), np.sin(pitch)])
    blocks = []
    for b in plan.blocks:
        blocks.extend([b.start, b.stop, b.axial_depth, *b.engagement(diameter, 1),
                       *b.engagement(diameter, -1)])  # fmt: skip
    events = []
    for e in sorted(plan.events, key=lambda e: e.time):
        events.extend([e.time, e.flute, _CHIP if e.kind == "chipping" else _BREAK, e.radius_loss])
    switch = np.concatenate([np.asarray(switch_times, float), np.asarray(directions, float)])
    header[[_N_BLOCKS, _N_EVENTS, _N_SWITCH, _RING]] = [
        len(plan.blocks), len(plan.events), len(switch_times), ring,
    ]  # fmt: skip
    header[_OFF_FLUTES] = _HEADER
    header[_OFF_BLOCKS] = _HEADER + flute_part.size
    header[_OFF_EVENTS] = header[_OFF_BLOCKS] + len(blocks)
    header[_OFF_SWITCH] = header[_OFF_EVENTS] + len(events)
    return np.concatenate([header, flute_part, blocks, events, switch]).astype(np.float64)


def new_state(params: NDArray, n_log: int) -> NDArray[np.float64]:
    """Fresh kernel state for ``params`` with room for ``n_log`` recorded deflections.

    Parameters
    ----------
    params : ndarray
        :func:`pack` output.
    n_log : int
        Logged samples of the run.

    Returns
    -------
    ndarray of float64
        All zero but the log length; the ring is filled by the first call.
    """
    state = np.zeros(_S_HEADER + int(params[_RING]) + n_log)
    state[_S_N_LOG] = n_log
    state[_S_CALLS] = 0.0
    return state


def tool_deflection(params: NDArray, state: NDArray) -> NDArray[np.float64]:
    """Tool deflection w [m] at each logged sample, recorded by :func:`process_force`."""
    start = _S_HEADER + int(params[_RING])
    return state[start : start + int(state[_S_N_LOG])].copy()


@numba.njit(cache=True, _nrt=False)
def _radius(params: NDArray, flute: int, t: float) -> float:
    """Radius of ``flute`` at time ``t`` [m]; −inf once it is broken."""
    r = params[int(params[_OFF_FLUTES]) + flute]
    off = int(params[_OFF_EVENTS])
    for e in range(int(params[_N_EVENTS])):
        row = off + _EVENT_WIDTH * e
        if params[row] > t:
            break  # events are sorted by time
        if int(params[row + 1]) == flute:
            if params[row + 2] == _BREAK:
                return -math.inf
            r -= params[row + 3]
    return r


@numba.njit(cache=True, _nrt=False)
def _past(state: NDArray, ptr: int, ring: int, delay: float) -> float:
    """ξ ``delay`` plant steps ago, linear interpolation in the ring (ring[ptr] is now)."""
    i0 = int(delay)
    frac = delay - i0
    a = ptr - i0
    b = a - 1
    if a < 0:
        a += ring
    if b < 0:
        b += ring
    return (1.0 - frac) * state[_S_HEADER + a] + frac * state[_S_HEADER + b]


@numba.njit(cache=True, _nrt=False)
def process_force(t: float, x_table: float, params: NDArray, state: NDArray) -> float:
    """Load force F_l [N] at time ``t`` with the table at ``x_table``; advances the state.

    Parameters
    ----------
    t : float
        Time [s]; successive calls one plant step apart.
    x_table : float
        Table (load element) position [m].
    params : ndarray
        :func:`pack`.
    state : ndarray
        :func:`new_state`, carried from call to call.

    Returns
    -------
    float
        F_l: positive pushes the table towards −x (it opposes travel towards +x).
    """
    z = int(params[_Z])
    ring = int(params[_RING])
    step = params[_STEP]
    # direction of travel
    n_switch = int(params[_N_SWITCH])
    off_sw = int(params[_OFF_SWITCH])
    k = 0
    while k < n_switch and params[off_sw + k] <= t:
        k += 1
    d = params[off_sw + n_switch + k]

    # push ξ = x_table − w into the ring (filled with it on the first call)
    xi = x_table - state[_S_W]
    if state[_S_CALLS] == 0.0:
        for i in range(ring):
            state[_S_HEADER + i] = xi
        state[_S_LAST_X] = x_table
        ptr = 0
    else:
        ptr = int(state[_S_PTR]) + 1
        if ptr >= ring:
            ptr = 0
        state[_S_HEADER + ptr] = xi
    state[_S_PTR] = ptr
    state[_S_CALLS] += 1.0

    # chip feed of every flute: the thinnest of the surfaces the last z flutes left
    tooth = params[_TOOTH]
    off_fl = int(params[_OFF_FLUTES])
    vb = params[_WEAR_VB0] + params[_WEAR_RATE] * state[_S_CUTLEN]
    kte = params[_KTE] + params[_WEAR_KT] * vb
    kre = params[_KRE] + params[_WEAR_KR] * vb
    ktc = params[_KTC]
    krc = params[_KRC]
    radius = params[_RADIUS]
    n_axial = int(params[_N_AXIAL])
    dz = params[_DZ]
    helix_step = params[_K_BETA] * dz
    cos_step = params[_COS_STEP]
    sin_step = params[_SIN_STEP]
    pitch = params[_PITCH]
    n_blocks = int(params[_N_BLOCKS])
    off_bl = int(params[_OFF_BLOCKS])
    col = 3 if d > 0 else 5  # engagement angles for this direction
    has_events = int(params[_N_EVENTS]) > 0

    phi = params[_PHASE] + params[_OMEGA] * t
    theta = phi - 0.5 * helix_step
    theta -= TWO_PI * math.floor(theta * INV_TWO_PI)
    cos_t = math.cos(theta)
    sin_t = math.sin(theta)
    total = 0.0
    for j in range(z):
        r_now = _radius(params, j, t) if has_events else params[off_fl + j]
        if r_now == -math.inf:
            continue  # broken: cuts nothing
        chip = math.inf
        for m in range(1, z + 1):
            jm = (j + m) % z
            back = t - m * tooth
            r_past = _radius(params, jm, back) if has_events else params[off_fl + jm]
            if r_past == -math.inf:
                continue  # that flute left no surface
            advance = d * (xi - _past(state, ptr, ring, m * tooth / step))
            chip = min(chip, advance + r_now - r_past)
        if not chip > 0.0:
            continue
        cos_p = params[off_fl + z + j]
        sin_p = params[off_fl + 2 * z + j]
        th = theta
        ct, st = cos_t, sin_t
        for s in range(n_axial):
            if s > 0:  # the next slice lags by k_β·dz
                th -= helix_step
                while th < 0.0:
                    th += TWO_PI
                ct, st = ct * cos_step + st * sin_step, st * cos_step - ct * sin_step
            cos_a = ct * cos_p - st * sin_p  # cos(θ + j·φ_p)
            sin_a = st * cos_p + ct * sin_p
            if sin_a <= 0.0:
                continue
            angle = th + j * pitch
            if angle >= TWO_PI:
                angle -= TWO_PI
            point = xi + d * radius * sin_a
            for b in range(n_blocks):
                row = off_bl + _BLOCK_WIDTH * b
                if point < params[row] or point > params[row + 1]:
                    continue
                fill = (params[row + 2] - s * dz) / dz
                if fill <= 0.0:
                    break
                if fill > 1.0:
                    fill = 1.0
                if angle < params[row + col] or angle > params[row + col + 1]:
                    break
                h = chip * sin_a
                total += fill * ((ktc * h + kte) * cos_a + (krc * h + kre) * sin_a)
                break
    force = d * total * dz

    if force != 0.0:  # cut length: table travel while the tool is in the material
        state[_S_CUTLEN] += abs(x_table - state[_S_LAST_X])
    state[_S_LAST_X] = x_table

    # record the deflection at logged samples, then advance the tool mode by one step
    sample = t / params[_SAMPLE]
    i = int(sample + 0.5)
    if abs(sample - i) < 1e-6 and i < int(state[_S_N_LOG]):
        state[_S_HEADER + ring + i] = state[_S_W]
    if params[_MODE] > 0.0:
        w, wd = state[_S_W], state[_S_WDOT]
        ramp = force - state[_S_LAST_F] if state[_S_CALLS] > 1.0 else 0.0
        state[_S_W] = (
            params[_A11] * w + params[_A12] * wd + params[_B1] * force + params[_C1] * ramp
        )
        state[_S_WDOT] = (
            params[_A21] * w + params[_A22] * wd + params[_B2] * force + params[_C2] * ramp
        )
        state[_S_LAST_F] = force
    return force


@numba.njit(cache=True)
def run_force(
    t0: float, x_table: NDArray, params: NDArray, state: NDArray, out: NDArray
) -> None:
    """Call :func:`process_force` for a given table motion (tests and studies of the force).

    Parameters
    ----------
    t0 : float
        Time of the first call [s]; calls are one plant step apart.
    x_table : ndarray, shape (n,)
        Table position at each call [m].
    params, state : ndarray
        As for :func:`process_force`.
    out : ndarray, shape (n,)
        Filled with F_l [N].
    """
    step = params[_STEP]
    for i in range(x_table.shape[0]):
        out[i] = process_force(t0 + i * step, x_table[i], params, state)
