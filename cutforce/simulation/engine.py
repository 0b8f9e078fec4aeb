"""The numba loop of the virtual full-closed stage.

One call advances the machine by a number of fine plant steps from a carried state, so the
simulator can run in chunks (progress bar) with results identical to one call. Per plant step:

1. quantize the true positions, push them into dead-time shift registers, read the delayed
   values — what the controller and the logger see;
2. every control period: position P on the delayed linear encoder, velocity PI on the delayed
   motor encoder, DOB, band-stop filter, saturation → current command (held);
3. nonlinear forces at the present state, held over the step: friction on motor and table,
   milling or sine load force on the load element;
4. log every sample period: current command, delayed positions, true load force;
5. advance the linear part exactly: ``x ← A_d x + B_d u`` (ZOH), where the state holds the
   chain *and* the current-loop lags and ``u = [i_cmd, generalized forces per element]``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from cutforce.simulation.milling import feed_force
from cutforce.simulation.process_force import process_force

# indices into the scalar state vector
S_INTEG, S_DOB, S_THETA_PREV, S_ICMD, S_INOISE, S_FRANDOM, S_RIPPLE, S_STEP, S_FLOAD = range(9)
N_SCALARS = 9

# indices into the friction parameter vector
(
    F_TABLE_COULOMB,
    F_TABLE_VISCOUS,
    F_MOTOR_COULOMB,
    F_MOTOR_VISCOUS,
    F_SMOOTH,
    F_TREND,
    F_TREND_X0,
    F_WARM,
) = range(8)
N_FRICTION = 8


@numba.njit(cache=True)
def _smooth_sign(v: float, eps: float) -> float:
    # Coulomb friction smoothed over |v| < eps; cheaper than tanh and just as smooth
    return v / math.sqrt(v * v + eps * eps)


@numba.njit(cache=True)
def ripple_force(theta_m: float, amplitudes: np.ndarray, phases: np.ndarray) -> float:
    """Return the friction ripple [N] over one screw revolution: Σ A_h sin(h θ_m + φ_h).

    ``phases`` holds (cos φ_h, sin φ_h) per harmonic h = 1, 2, ...
    """
    ripple = 0.0
    if amplitudes.shape[0] > 0:
        s1, c1 = math.sin(theta_m), math.cos(theta_m)
        sh, ch = s1, c1
        for h in range(amplitudes.shape[0]):
            # sin(hθ + φ_h) from sin(hθ), cos(hθ); next harmonic by the angle-addition rule
            ripple += amplitudes[h] * (sh * phases[h, 0] + ch * phases[h, 1])
            sh, ch = sh * c1 + ch * s1, ch * c1 - sh * s1
    return ripple


@numba.njit(cache=True, _nrt=False)  # called every step: no reference counting
def friction_forces(
    omega_m: float,
    v_t: float,
    x_t: float,
    R: float,
    fr: np.ndarray,
    ripple: float,
    random_force: float,
) -> tuple[float, float]:
    """Return the true friction torque on the motor [N·m] and force on the table [N].

    Both oppose motion. The motor side carries the screw-nut friction with its ripple
    (``ripple`` [N] at the table); the table side carries the guides with a slow position
    trend and the random part ``random_force`` [N].
    """
    eps = fr[F_SMOOTH]
    warm = fr[F_WARM]
    sgn_m = _smooth_sign(omega_m * R, eps)
    torque = (warm * fr[F_MOTOR_COULOMB] + ripple * R) * sgn_m + fr[F_MOTOR_VISCOUS] * omega_m
    sgn_t = _smooth_sign(v_t, eps)
    coulomb_t = warm * fr[F_TABLE_COULOMB] + fr[F_TREND] * (x_t - fr[F_TREND_X0])
    force = (coulomb_t + random_force) * sgn_t + fr[F_TABLE_VISCOUS] * v_t
    return torque, force


@numba.njit(cache=True, _nrt=False)  # no reference counting: no allocation inside
def load_force(
    t: float,
    x_load: float,
    cut_on: bool,
    cut_geometry: np.ndarray,
    cut_params: np.ndarray,
    cut_table: np.ndarray,
    sine_on: bool,
    sine: np.ndarray,
) -> float:
    """Return the load force F_l [N] at time ``t`` with the load element at ``x_load``.

    ``cut_geometry[0]``: 0 no cut, 1 the tabulated milling force of the ``cut`` scenario
    (``cut_params``, ``cut_table`` from :mod:`cutforce.simulation.milling`), 2 a process run
    (``cut_params`` and ``cut_table`` are the parameters and the state of
    :func:`~cutforce.simulation.process_force.process_force`, called once per step).
    """
    f = 0.0
    if cut_on and cut_geometry[0] > 1.5:
        # process run (cutforce.simulation.process_run): cut_params are the packed plan and
        # cut_table the process kernel's state
        f = process_force(t, x_load, cut_params, cut_table)
    elif cut_on:
        direction = cut_geometry[6]
        center = direction * (x_load - cut_geometry[3]) - cut_geometry[5]
        phi = cut_geometry[2] + cut_geometry[1] * t
        # force on the workpiece along the tool's relative feed opposes the table motion
        f = direction * feed_force(phi, center, cut_geometry[4], cut_params, cut_table)
    if sine_on and sine[2] <= t < sine[3]:
        f += sine[0] * math.sin(sine[1] * (t - sine[2]))
    return f


@numba.njit(cache=True)
def run_steps(
    n_steps: int,
    ad: np.ndarray,
    bd: np.ndarray,
    n_el: int,
    i_table: int,
    i_load: int,
    R: float,
    kt: float,
    q_m: float,
    q_t: float,
    ring_m: np.ndarray,
    ring_t: np.ndarray,
    ctrl_div: int,
    log_div: int,
    control_period: float,
    gains: np.ndarray,
    sos: np.ndarray,
    sos_z: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    position_loop: bool,
    fr: np.ndarray,
    ripple_amp: np.ndarray,
    ripple_phase: np.ndarray,
    noise: np.ndarray,
    cut_params: np.ndarray,
    cut_table: np.ndarray,
    cut_geometry: np.ndarray,
    sine: np.ndarray,
    plant_step: float,
    x: np.ndarray,
    s: np.ndarray,
    out_current: np.ndarray,
    out_motor: np.ndarray,
    out_table: np.ndarray,
    out_force: np.ndarray,
) -> None:
    """Advance the machine ``n_steps`` plant steps, updating ``x``, ``s``, rings and outputs.

    ``gains`` = [Kp, Kv, Ki, dob_a, dob_g, dob_J, i_limit]; ``cut_geometry`` = [enabled,
    spindle angular speed, initial angle, table position at first contact, workpiece length,
    half diameter, direction]; ``sine`` = [amplitude, angular frequency, start, end time].
    """
    ns = x.shape[0]
    n_mech = 2 * n_el
    adt = np.ascontiguousarray(ad.T)
    bdt = np.ascontiguousarray(bd.T)
    xn = np.empty(ns)
    u = np.zeros(n_el + 1)
    len_m = ring_m.shape[0]
    len_t = ring_t.shape[0]
    kp, kv, ki = gains[0], gains[1], gains[2]
    dob_a, dob_g, dob_j, i_lim = gains[3], gains[4], gains[5], gains[6]
    cut_on = cut_geometry[0] > 0.5
    sine_on = sine[0] != 0.0
    k = int(s[S_STEP])
    w_m, w_t = k % len_m, k % len_t
    c_ctrl, c_log = k % ctrl_div, k % log_div
    for _ in range(n_steps):
        # 1. encoders: quantize, shift register, read the delayed value
        theta = x[0]
        xt = x[i_table]
        if q_m > 0.0:
            theta = q_m * math.floor(theta / q_m)
        if q_t > 0.0:
            xt = q_t * math.floor(xt / q_t)
        # shift registers: slot k mod len holds the newest value, slot k+1 mod len the one
        # written len-1 (= dead-time steps) ago; counters instead of integer division
        ring_m[w_m] = theta
        ring_t[w_t] = xt
        w_m = w_m + 1 if w_m + 1 < len_m else 0
        w_t = w_t + 1 if w_t + 1 < len_t else 0
        theta_meas = ring_m[w_m]
        x_meas = ring_t[w_t]

        # 2. controller, every control period
        if c_ctrl == 0:
            j = k // ctrl_div
            if j >= ref_pos.shape[0]:
                j = ref_pos.shape[0] - 1
            omega_meas = (theta_meas - s[S_THETA_PREV]) / control_period
            s[S_THETA_PREV] = theta_meas
            v_cmd = ref_vel[j]
            if position_loop:
                v_cmd += kp * (ref_pos[j] - x_meas)
            err = v_cmd / R - omega_meas
            s[S_INTEG] += ki * err * control_period
            i_ref = kv * err + s[S_INTEG]
            if dob_g > 0.0:
                # DOB: LPF{Kt i + J g ω} − J g ω estimates the disturbance torque
                s[S_DOB] = dob_a * s[S_DOB] + (1.0 - dob_a) * (
                    kt * s[S_ICMD] + dob_j * dob_g * omega_meas
                )
                i_ref += (s[S_DOB] - dob_j * dob_g * omega_meas) / kt
            y = i_ref
            for sec in range(sos.shape[0]):  # band-stop filter, direct form II transposed
                xin = y
                y = sos[sec, 0] * xin + sos_z[sec, 0]
                sos_z[sec, 0] = sos[sec, 1] * xin - sos[sec, 4] * y + sos_z[sec, 1]
                sos_z[sec, 1] = sos[sec, 2] * xin - sos[sec, 5] * y
            s[S_ICMD] = min(max(y, -i_lim), i_lim)
            # held over the control period: torque ripple, random friction (its bandwidth is
            # far below the control rate) and the screw-angle friction ripple
            s[S_INOISE] = noise[j, 0]
            s[S_FRANDOM] = noise[j, 1]
            s[S_RIPPLE] = ripple_force(x[0], ripple_amp, ripple_phase)

        # 3. nonlinear forces, held over the step
        torque_f, force_f = friction_forces(
            x[n_el], x[n_el + i_table], x[i_table], R, fr, s[S_RIPPLE], s[S_FRANDOM]
        )
        # load force: F(t_k) is logged; the plant holds the trapezoid mean of F(t_k) and
        # F(t_k+1) (position extrapolated), so the force is not half a step late
        t = k * plant_step
        f_now = s[S_FLOAD]
        f_next = load_force(
            t + plant_step,
            x[i_load] + plant_step * x[n_el + i_load],
            cut_on,
            cut_geometry,
            cut_params,
            cut_table,
            sine_on,
            sine,
        )
        f_load = 0.5 * (f_now + f_next)
        s[S_FLOAD] = f_next

        # 4. log
        if c_log == 0:
            i = k // log_div
            if i < out_current.shape[0]:
                out_current[i] = s[S_ICMD]
                out_motor[i] = theta_meas
                out_table[i] = x_meas
                out_force[i] = f_now

        # 5. exact linear step; inputs: current command, then one generalized force each
        u[0] = s[S_ICMD] + s[S_INOISE]
        u[1] = -torque_f
        u[1 + i_table] = -force_f
        u[1 + i_load] -= f_load  # F_l pushes towards −x
        # column-wise (adt = A_dᵀ, bdt = B_dᵀ) so the inner loops run over contiguous rows
        u_t = u[1 + i_table]
        u_l = u[1 + i_load] if i_load != i_table else 0.0
        for r in range(ns):
            xn[r] = bdt[0, r] * u[0] + bdt[1, r] * u[1] + bdt[1 + i_table, r] * u_t
        if i_load != i_table:
            for r in range(ns):
                xn[r] += bdt[1 + i_load, r] * u_l
        # the current-lag states (after the 2·N chain states) are driven by the command
        # only, so the chain columns of A_d are zero in their rows: skip those products
        for c in range(n_mech):
            xc = x[c]
            for r in range(n_mech):
                xn[r] += adt[c, r] * xc
        for c in range(n_mech, ns):
            xc = x[c]
            for r in range(ns):
                xn[r] += adt[c, r] * xc
        for r in range(ns):
            x[r] = xn[r]
        u[1 + i_table] = 0.0
        u[1 + i_load] = 0.0
        k += 1
        c_ctrl = c_ctrl + 1 if c_ctrl + 1 < ctrl_div else 0
        c_log = c_log + 1 if c_log + 1 < log_div else 0
    s[S_STEP] = k
