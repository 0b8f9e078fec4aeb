"""Exact synthetic traces from the linear chain models, for verifying the estimators.

This is a verification bench, not the project simulator (:mod:`cutforce.simulation`): it
knows the true plant and exists so that tests can state closed-form expectations. The
plant is a :class:`~cutforce.models.MultiMassChain` discretized exactly (ZOH) at a fine step
``h = sample_period / fine_steps``, together with the current response
H(s) = ωcc/(s+ωcc)·ωcomp/(s+ωcomp) of Eq. (8). The current command is a staircase at the
sample period; load and friction are staircases at the fine step. Logged signals get
integer dead times (multiples of ``h``) and optional quantization. A position-P /
velocity-PI loop (motor-encoder velocity, linear-encoder position, both as logged) moves the
table along a reference.

Because the backward second difference of a position is exactly the triangle-weighted mean
of the acceleration, Eq. (6) gives, with the right parameters and no noise,
``estimate = LPF{triangle_average(total load)}`` to rounding error; see
:func:`triangle_average`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from cutforce.models.chain import MultiMassChain
from cutforce.models.statespace import StateSpace
from cutforce.trace import Trace, TraceMeta


@dataclass(frozen=True)
class BenchPlant:
    """True plant of the bench.

    Parameters
    ----------
    chain : MultiMassChain
        Mechanics (element 0 the motor).
    torque_constant : float
        K_t [N·m/A].
    omega_cc, omega_comp : float
        Current-response lags [rad/s] (``inf``: none).
    current_dead_time, motor_dead_time, table_dead_time : float
        Dead times of the logged signals [s], multiples of the fine step.
    motor_resolution, table_resolution : float
        Encoder quantization [rad], [m] (0: none).
    friction_motor_share : float
        Part of the friction acting as motor torque T_fric (the rest acts on the table).
    """

    chain: MultiMassChain
    torque_constant: float
    omega_cc: float = math.inf
    omega_comp: float = math.inf
    current_dead_time: float = 0.0
    motor_dead_time: float = 0.0
    table_dead_time: float = 0.0
    motor_resolution: float = 0.0
    table_resolution: float = 0.0
    friction_motor_share: float = 0.0


@dataclass(frozen=True)
class FrictionCurve:
    """Total friction [N] (sign of F_l) by position and direction, linear on a grid.

    ``F = tanh(v/smoothing_speed) · positive(x)`` for v >= 0 and
    ``−tanh(v/smoothing_speed) · negative(x)`` for v < 0 (``negative`` < 0).
    """

    position_start: float
    spacing: float
    positive: np.ndarray
    negative: np.ndarray
    smoothing_speed: float = 1e-4


@dataclass(frozen=True)
class Reference:
    """Position reference at the sample period: position [m], velocity [m/s], acc. [m/s²]."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass(frozen=True)
class BenchRun:
    """A synthetic run: the logged trace and the fine-step truth.

    ``total_load_fine`` is F_l + T_fric/R + F_fric per fine step; ``load_fine`` is F_l.
    """

    trace: Trace
    load_fine: np.ndarray
    total_load_fine: np.ndarray
    fine_steps: int


def back_and_forth(
    sample_period: float, start: float, stop: float, feed: float, acceleration: float,
    dwell: float = 0.05, lead_in: float = 0.02,
) -> Reference:
    """Trapezoidal move start → stop at ``feed`` [m/s], dwell, and back.

    Returns
    -------
    Reference
    """
    def leg(x_a: float, x_b: float) -> np.ndarray:
        dist = abs(x_b - x_a)
        t_acc = feed / acceleration
        t_flat = max(dist / feed - t_acc, 0.0)
        total = 2 * t_acc + t_flat
        t = np.arange(math.ceil(total / sample_period) + 1) * sample_period
        v = np.minimum.reduce([acceleration * t, np.full_like(t, feed),
                               np.clip(acceleration * (total - t), 0.0, None)])
        x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1])) * sample_period])
        x *= dist / x[-1]
        return x_a + np.sign(x_b - x_a) * x

    hold = lambda x, d: np.full(round(d / sample_period), x)  # noqa: E731
    pos = np.concatenate([hold(start, lead_in), leg(start, stop), hold(stop, dwell),
                          leg(stop, start), hold(start, lead_in)])
    vel = np.gradient(pos, sample_period)
    acc = np.gradient(vel, sample_period)
    return Reference(pos, vel, acc)


def triangle_average(fine: np.ndarray, fine_steps: int) -> np.ndarray:
    """Triangle-weighted mean of a fine-step staircase around each sample instant.

    ``out[k]`` averages ``fine`` over [t_{k-1}, t_{k+1}] with the weight of the backward
    second difference centred on t_k; NaN where that window is incomplete.

    Parameters
    ----------
    fine : ndarray, shape (n * fine_steps,)
        Staircase values, entry i held over [i·h, (i+1)·h).
    fine_steps : int
        Fine steps per sample.

    Returns
    -------
    ndarray, shape (n,)
    """
    m = int(fine_steps)
    s = np.arange(2 * m)
    w = np.where(s < m, 2 * s + 1, 2 * (2 * m - s) - 1) / (2.0 * m * m)
    n = fine.shape[0] // m
    out = np.full(n, np.nan)
    for k in range(1, n - 1):
        seg = fine[(k - 1) * m : (k + 1) * m]
        out[k] = float(np.dot(w, seg))
    return out


@numba.njit(cache=True)
def _interp_grid(x0, dx, values, x):  # pragma: no cover - compiled
    u = (x - x0) / dx
    if u <= 0.0:
        return values[0]
    n = values.shape[0]
    if u >= n - 1:
        return values[n - 1]
    i = math.floor(u)
    return values[i] + (u - i) * (values[i + 1] - values[i])


@numba.njit(cache=True)
def _bench_loop(
    phi, gam, x_state, table_pos_idx, table_vel_idx, m, n, dt, r_lead,
    load_fine, ff_current, x_ref, v_ref, a_ref, gains, fgrid, fpos, fneg, share,
    d_cur, d_mot, d_tab, q_mot, q_tab, cur_log, mot_log, tab_log, total_fine,
):  # pragma: no cover - compiled
    n_state = x_state.shape[0]
    theta_f = np.zeros(n * m + 1)
    x_f = np.zeros(n * m + 1)
    cmd = np.zeros(n)
    integ = 0.0
    prev_theta = 0.0
    use_fric = fgrid[2] > 0.0
    xs = x_state.copy()
    nxt = np.empty(n_state)
    for k in range(n):
        i0 = k * m
        theta_f[i0] = xs[0]
        x_f[i0] = xs[table_pos_idx]
        jm = max(i0 - d_mot, 0)
        jt = max(i0 - d_tab, 0)
        th = theta_f[jm]
        xt = x_f[jt]
        if q_mot > 0.0:
            th = math.floor(th / q_mot + 0.5) * q_mot
        if q_tab > 0.0:
            xt = math.floor(xt / q_tab + 0.5) * q_tab
        mot_log[k] = th
        tab_log[k] = xt
        if k == 0:
            prev_theta = th
        command = ff_current[k]
        if gains[0] > 0.0:
            v_meas = r_lead * (th - prev_theta) / dt
            v_cmd = v_ref[k] + gains[2] * (x_ref[k] - xt)
            e = v_cmd - v_meas
            integ += e * dt
            force = gains[1] * (a_ref[k] + gains[3] * (e + gains[4] * integ))
            command += force * gains[5]
        prev_theta = th
        cmd[k] = command
        for s in range(m):
            i = i0 + s
            fric = 0.0
            if use_fric:
                v = xs[table_vel_idx]
                xp = xs[table_pos_idx]
                w = math.tanh(v / fgrid[2])
                if v >= 0.0:
                    fric = w * _interp_grid(fgrid[0], fgrid[1], fpos, xp)
                else:
                    fric = -w * _interp_grid(fgrid[0], fgrid[1], fneg, xp)
            total_fine[i] = load_fine[i] + fric
            u0 = command
            u1 = -share * fric * r_lead  # −T_fric on the motor
            u2 = -(1.0 - share) * fric  # −F_fric on the table
            u3 = -load_fine[i]  # −F_l
            for a in range(n_state):
                acc = gam[a, 0] * u0 + gam[a, 1] * u1 + gam[a, 2] * u2 + gam[a, 3] * u3
                for b in range(n_state):
                    acc += phi[a, b] * xs[b]
                nxt[a] = acc
            for a in range(n_state):
                xs[a] = nxt[a]
            if s < m - 1:
                theta_f[i + 1] = xs[0]
                x_f[i + 1] = xs[table_pos_idx]
    theta_f[n * m] = xs[0]
    x_f[n * m] = xs[table_pos_idx]
    for k in range(n):
        cur_log[k] = cmd[max(k - d_cur, 0)]


def _fine_samples(value: float, h: float, name: str) -> int:
    steps = value / h
    if abs(steps - round(steps)) > 1e-6:
        raise ValueError(f"{name} {value:g} s must be a multiple of the fine step {h:g} s")
    return round(steps)


def simulate_bench(
    plant: BenchPlant,
    sample_period: float,
    n_samples: int,
    *,
    fine_steps: int = 10,
    load: np.ndarray | None = None,
    current: np.ndarray | None = None,
    reference: Reference | None = None,
    bandwidths: tuple[float, float, float] = (15.0, 60.0, 10.0),
    friction: FrictionCurve | None = None,
    initial_position: float = 0.0,
    run: int | None = None,
) -> BenchRun:
    """Simulate the bench plant.

    Parameters
    ----------
    plant : BenchPlant
        True plant.
    sample_period : float
        Logging (and control) period [s].
    n_samples : int
        Samples to log.
    fine_steps : int
        Fine integration steps per sample.
    load : ndarray, shape (n_samples * fine_steps,), optional
        Load force F_l per fine step [N] (default zero).
    current : ndarray, shape (n_samples,), optional
        Feed-forward current command [A] added to the controller's.
    reference : Reference, optional
        Position reference; enables the P–PI loop (a hold at ``initial_position`` if None
        and no ``current`` is given).
    bandwidths : (float, float, float)
        Position, velocity and integral bandwidths [Hz] of the loop.
    friction : FrictionCurve, optional
        Friction by position and direction.
    initial_position : float
        Table position at rest at t = 0 [m].
    run : int, optional
        Run index written to the trace metadata.

    Returns
    -------
    BenchRun
    """
    chain = plant.chain
    m = int(fine_steps)
    h = sample_period / m
    n_el = chain.n_elements
    r = chain.R
    full = chain.state_space_all_inputs()
    omegas = [w for w in (plant.omega_cc, plant.omega_comp) if math.isfinite(w)]
    nh = len(omegas)
    n_state = 2 * n_el + nh
    a = np.zeros((n_state, n_state))
    b = np.zeros((n_state, 4))
    a[: 2 * n_el, : 2 * n_el] = full.A
    kt = plant.torque_constant
    if nh:
        for i, w in enumerate(omegas):
            a[2 * n_el + i, 2 * n_el + i] = -w
            if i:
                a[2 * n_el + i, 2 * n_el + i - 1] = w
        b[2 * n_el, 0] = omegas[0]
        a[: 2 * n_el, 2 * n_el + nh - 1] = kt * full.B[:, 0]  # T_m = K_t · I_actual
    else:
        b[: 2 * n_el, 0] = kt * full.B[:, 0]
    b[: 2 * n_el, 1] = full.B[:, 0]
    b[: 2 * n_el, 2] = full.B[:, chain.table_index]
    b[: 2 * n_el, 3] = full.B[:, chain.load_index]
    disc = StateSpace(a, b, np.zeros((1, n_state)), np.zeros((1, 4))).discretize(h)

    x_state = np.zeros(n_state)
    trans = chain.transmission()
    x_state[:n_el] = initial_position / trans  # springs undeformed
    load_fine = np.zeros(n_samples * m) if load is None else np.asarray(load, dtype=float)
    if load_fine.shape != (n_samples * m,):
        raise ValueError(f"load must have {n_samples * m} fine samples, got {load_fine.shape}")
    ff = np.zeros(n_samples) if current is None else np.asarray(current, dtype=float)
    if reference is None:
        x_ref = np.full(n_samples, initial_position)
        v_ref = np.zeros(n_samples)
        a_ref = np.zeros(n_samples)
        closed = current is None
    else:
        x_ref = np.asarray(reference.position[:n_samples], dtype=float)
        v_ref = np.asarray(reference.velocity[:n_samples], dtype=float)
        a_ref = np.asarray(reference.acceleration[:n_samples], dtype=float)
        if x_ref.shape[0] < n_samples:
            raise ValueError("reference shorter than n_samples")
        closed = True
    mass = chain.rigid_mass()
    wp, wv, wi = (2 * math.pi * f for f in bandwidths)
    gains = np.array([1.0 if closed else 0.0, mass, wp, wv, wi, r / kt])
    if friction is None:
        fgrid = np.zeros(3)
        fpos = fneg = np.zeros(1)
    else:
        fgrid = np.array([friction.position_start, friction.spacing, friction.smoothing_speed])
        fpos = np.asarray(friction.positive, dtype=float)
        fneg = np.asarray(friction.negative, dtype=float)

    cur_log = np.empty(n_samples)
    mot_log = np.empty(n_samples)
    tab_log = np.empty(n_samples)
    total_fine = np.empty(n_samples * m)
    _bench_loop(
        disc.A, disc.B, x_state, chain.table_index, n_el + chain.table_index, m, n_samples,
        sample_period, r, load_fine, ff, x_ref, v_ref, a_ref, gains, fgrid, fpos, fneg,
        plant.friction_motor_share,
        _fine_samples(plant.current_dead_time, sample_period, "current_dead_time"),
        _fine_samples(plant.motor_dead_time, h, "motor_dead_time"),
        _fine_samples(plant.table_dead_time, h, "table_dead_time"),
        plant.motor_resolution, plant.table_resolution, cur_log, mot_log, tab_log, total_fine,
    )
    time = np.arange(n_samples) * sample_period
    sampled_load = load_fine[::m].copy()
    trace = Trace(
        time=time, current=cur_log, motor_angle=mot_log, table_position=tab_log,
        meta=TraceMeta(sample_period=sample_period, scenario="bench", run=run,
                       feed_rate=None if reference is None
                       else float(np.max(np.abs(reference.velocity)))),
        force_measured=sampled_load, force_true=sampled_load,
    )
    return BenchRun(trace, load_fine, total_fine, m)
