"""The fused per-sample observer kernel (numba), shared by thrust, DOB and MEDOB.

One pass per sample does: shift registers (phase-lag alignment), the current-response
model (Eq. 8), backward differences, the force balance (Eq. 7 or its single-inertia and
thrust special cases), the friction lookup and the low-pass filter. All memory between
calls lives in one float64 ``state`` array, so any chunking gives the same arithmetic in
the same order, bit for bit.

State layout (``HEADER`` entries, then three ring buffers of length ``L`` = a power of two):
``[count, v_smooth, ξ0, ξ1, z00, z01, z10, z11, settle countdown, last friction row, ξ2,
current ring, motor ring, table ring]``.

With fractional dead times (``PAR_FRACTIONAL``) each position read is the four-tap
interpolation :func:`delayed` instead of one ring entry; whole-sample alignment takes the
single entry (the arithmetic of the default path is unchanged).

Parameter vector ``par`` (float64), see :data:`PAR_*` indices below.
Status codes written per sample: see :data:`OK`, :data:`STARTUP`, :data:`SLOW`,
:data:`UNCOVERED`.
"""

from __future__ import annotations

import numba
import numpy as np

from cutforce.friction._lookup import interp_friction

HEADER = 11

PAR_C_CURRENT = 0  # K_t / R                      [N/A]
PAR_C_ALPHA = 1  # coefficient of α_m            [N per rad/s²]
PAR_C_OMEGA = 2  # coefficient of ω_m            [N per rad/s]
PAR_C_ACC = 3  # coefficient of a_t              [N per m/s²]
PAR_C_VEL = 4  # coefficient of v_t              [N per m/s]
PAR_DT = 5
PAR_SHIFT_CURRENT = 6
PAR_SHIFT_MOTOR = 7
PAR_SHIFT_TABLE = 8
PAR_STARTUP = 9
PAR_RING = 10  # ring length L (power of two)
PAR_USE_FRICTION = 11
PAR_MIN_SPEED = 12  # [m/s]
PAR_BETA = 13  # smoothing factor of the direction velocity
PAR_SETTLE = 14  # LPF settling samples after friction compensation switches
PAR_COVER_SPEED = 15  # [m/s] from here an uncovered position is an error, below only invalid
PAR_FRACTIONAL = 16  # 1: positions through the fractional-delay interpolator
PAR_MOTOR_TAPS = 17  # four taps
PAR_TABLE_TAPS = 21  # four taps
N_PAR = 25

OK = 0  #: valid estimate
STARTUP = 1  #: uses samples from before the first input
SLOW = 2  #: friction not compensated: slower than the map's speed range, or the LPF is
#: still settling after compensation switched on or changed direction
UNCOVERED = 3  #: position/direction outside the friction map (edge value used)


@numba.njit(cache=True, inline="always")
def delayed(state, base, j, mask, h0, h1, h2, h3):
    """Four-tap interpolation of ring ``base`` at sample j: Σ_i h_i x[j − i] (Lagrange)."""
    return (h0 * state[base + (j & mask)] + h1 * state[base + ((j - 1) & mask)]
            + h2 * state[base + ((j - 2) & mask)] + h3 * state[base + ((j - 3) & mask)])


@numba.njit(cache=True, _nrt=False)  # per sample: no reference counting (no allocation)
def friction_step(
    vs, position, j, last_row, countdown, min_speed, cover_speed, settle, fgrid, fvals, report
):
    """Friction compensation of one sample, shared by the observer kernels.

    Returns ``(friction, status code, direction row, countdown)``: the map's friction at
    ``position`` for the direction of the smoothed velocity ``vs`` (0 below ``min_speed``),
    the sample's status (OK, SLOW while too slow or while the filter settles for
    ``settle`` samples after the compensation switched or changed direction, UNCOVERED with
    the position recorded in ``report`` when feed motion leaves the map), the row used
    (−1: none) and the updated settling countdown.
    """
    fric = 0.0
    code = OK
    row = -1
    if abs(vs) >= min_speed:
        row = 0 if vs > 0.0 else 1
        fric, covered = interp_friction(fgrid, fvals, row, position)
        if not covered and abs(vs) < cover_speed:
            code = SLOW  # a ramp at the stroke end outside the map: invalid only
        elif not covered:
            code = UNCOVERED
            base = 3 * row
            report[base] += 1.0
            report[base + 1] = min(report[base + 1], position)
            report[base + 2] = max(report[base + 2], position)
    if row != last_row and j > 0:
        countdown = settle + 1  # the filter still holds the uncompensated history
    if countdown > 0:
        countdown -= 1
        if code == OK:
            code = SLOW
    if row < 0:
        code = SLOW
    return fric, code, row, countdown


#: The friction direction is in doubt where the table velocity smoothed at this cutoff [Hz]
#: (first order; it lags 0.8 ms where the 20 Hz direction velocity lags 8 ms) ...
MARGIN_CUTOFF = 200.0
#: ... runs slower than this fraction of the direction velocity, in its direction: the
#: table decelerates into a stop, overshoots and returns, or stalls, before the direction
#: velocity has followed. A cut at a stage resonance or a heavy cut at low feed (the table
#: stops or steps back with every tooth) is in doubt for parts of each tooth too.
MARGIN_RATIO = 0.5
#: Layout of the margin's state: samples seen, last aligned position, fast velocity.
MARGIN_STATE = 3


@numba.njit(cache=True)
def margin_kernel(
    position, velocity, status, fgrid, fvals, mstate, beta, inv_dt, out
):  # pragma: no cover - compiled
    """Friction-direction margin [N] per sample (:attr:`ForceEstimate.friction_margin`).

    ``position`` and ``velocity`` are the aligned table position and the direction velocity
    the observer used (its auxiliary outputs). Where the sample is valid and the fast
    velocity (``beta``: first order at :data:`MARGIN_CUTOFF`) is in doubt
    (:data:`MARGIN_RATIO`), the margin is the difference between the friction subtracted
    and the other direction's at that position (the other's edge value beyond its range;
    minus the subtracted one where the map has no other direction); else 0.
    """
    count, last, vf = mstate[0], mstate[1], mstate[2]
    for k in range(position.shape[0]):
        x = position[k]
        if count == 0.0:
            last = x
        vf += beta * ((x - last) * inv_dt - vf)
        last = x
        count += 1.0
        vs = velocity[k]
        margin = 0.0
        if status[k] == OK and vs != 0.0:
            ahead = vf if vs > 0.0 else -vf
            if ahead < MARGIN_RATIO * abs(vs):
                row = 0 if vs > 0.0 else 1
                used, _ = interp_friction(fgrid, fvals, row, x)
                other = -used
                if fgrid[3 + 2 * (1 - row)] >= fgrid[2 + 2 * (1 - row)]:  # the other is mapped
                    other, _ = interp_friction(fgrid, fvals, 1 - row, x)
                margin = abs(used - other)
        out[k] = margin
    mstate[0], mstate[1], mstate[2] = count, last, vf


@numba.njit(cache=True)
def observer_kernel(
    current, motor_angle, table_position, state, par, sos, hc, fgrid, fvals,
    force, status, pos_out, vel_out, report,
):  # pragma: no cover - compiled
    """Process one chunk; see the module docstring for the array layouts."""
    n_in = current.shape[0]
    if n_in == 0:
        return
    c_cur = par[PAR_C_CURRENT]
    c_alpha = par[PAR_C_ALPHA]
    c_omega = par[PAR_C_OMEGA]
    c_acc = par[PAR_C_ACC]
    c_vel = par[PAR_C_VEL]
    inv_dt = 1.0 / par[PAR_DT]
    inv_dt2 = inv_dt * inv_dt
    half_inv_dt = 0.5 * inv_dt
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
    bi = HEADER
    bm = HEADER + ring
    bt = HEADER + 2 * ring
    aux = pos_out.shape[0] > 0
    r0, r1, r2, g2, g1 = hc[0], hc[1], hc[2], hc[3], hc[4]
    p00, p01, p02 = hc[5], hc[6], hc[7]
    p10, p11, p12 = hc[8], hc[9], hc[10]
    p20, p21, p22 = hc[11], hc[12], hc[13]
    gm0, gm1, gm2 = hc[14], hc[15], hc[16]
    nsec = sos.shape[0]
    b00, b01, b02, a01, a02 = sos[0, 0], sos[0, 1], sos[0, 2], sos[0, 4], sos[0, 5]
    b10, b11, b12, a11, a12 = 0.0, 0.0, 0.0, 0.0, 0.0
    if nsec > 1:
        b10, b11, b12, a11, a12 = sos[1, 0], sos[1, 1], sos[1, 2], sos[1, 4], sos[1, 5]

    count = int(state[0])
    if count == 0:
        # start at rest: the signals are taken as constant before the first sample
        for i in range(ring):
            state[bi + i] = current[0]
            state[bm + i] = motor_angle[0]
            state[bt + i] = table_position[0]
        state[1] = 0.0
        state[8] = 0.0
        state[9] = -1.0
        state[2] = hc[17] * current[0]
        state[3] = hc[18] * current[0]
        state[10] = hc[19] * current[0]
    vs = state[1]
    xi0 = state[2]
    xi1 = state[3]
    xi2 = state[10]
    z00, z01, z10, z11 = state[4], state[5], state[6], state[7]
    countdown = int(state[8])
    last_row = int(state[9])  # -1: friction not subtracted at the previous sample

    for k in range(n_in):
        j = count + k
        state[bi + (j & mask)] = current[k]
        state[bm + (j & mask)] = motor_angle[k]
        state[bt + (j & mask)] = table_position[k]
        # shift registers T1, T2, T3 (Fig. 9)
        w2 = state[bi + ((j - n1 - 2) & mask)]
        w1 = state[bi + ((j - n1 - 1) & mask)]
        if frac:  # fractional dead times: interpolated positions
            m0 = delayed(state, bm, j - n2, mask, hm0, hm1, hm2, hm3)
            m1 = delayed(state, bm, j - n2 - 1, mask, hm0, hm1, hm2, hm3)
            m2 = delayed(state, bm, j - n2 - 2, mask, hm0, hm1, hm2, hm3)
            t0 = delayed(state, bt, j - n3, mask, ht0, ht1, ht2, ht3)
            t1 = delayed(state, bt, j - n3 - 1, mask, ht0, ht1, ht2, ht3)
            t2 = delayed(state, bt, j - n3 - 2, mask, ht0, ht1, ht2, ht3)
        else:
            m0 = state[bm + ((j - n2) & mask)]
            m1 = state[bm + ((j - n2 - 1) & mask)]
            m2 = state[bm + ((j - n2 - 2) & mask)]
            t0 = state[bt + ((j - n3) & mask)]
            t1 = state[bt + ((j - n3 - 1) & mask)]
            t2 = state[bt + ((j - n3 - 2) & mask)]
        # Eq. (8): actual current H(s)·I_cmd, triangle-averaged around t_{j-1}
        i_bar = r0 * xi0 + r1 * xi1 + r2 * xi2 + g2 * w2 + g1 * w1
        nxi0 = p00 * xi0 + p01 * xi1 + p02 * xi2 + gm0 * w2
        nxi1 = p10 * xi0 + p11 * xi1 + p12 * xi2 + gm1 * w2
        xi2 = p20 * xi0 + p21 * xi1 + p22 * xi2 + gm2 * w2
        xi0 = nxi0
        xi1 = nxi1
        # backward differences, all centred on t_{j-1}
        alpha = (m0 - 2.0 * m1 + m2) * inv_dt2  # α_m
        omega = (m0 - m2) * half_inv_dt  # ω_m
        acc = (t0 - 2.0 * t1 + t2) * inv_dt2  # a_t
        vel = (t0 - t2) * half_inv_dt  # v_t
        vs += beta * ((t0 - t1) * inv_dt - vs)  # smoothed v_t for the friction direction
        # Eq. (7) inside the LPF: (K_t I − J_r α_m − D_r ω_m)/R − M_t a_t − C_t v_t
        raw = c_cur * i_bar - c_alpha * alpha - c_omega * omega - c_acc * acc - c_vel * vel
        code = OK
        if use_friction:
            fric, code, last_row, countdown = friction_step(
                vs, t1, j, last_row, countdown, min_speed, cover_speed, settle, fgrid, fvals,
                report,
            )
            raw -= fric  # Eq. (7): − (T̂_fric/R + F̂_fric)
        if j == 0:
            # LPF at steady state for its first input
            gain0 = (b00 + b01 + b02) / (1.0 + a01 + a02)
            z01 = (b02 - a02 * gain0) * raw
            z00 = (b01 - a01 * gain0) * raw + z01
            y0 = gain0 * raw
            gain1 = (b10 + b11 + b12) / (1.0 + a11 + a12) if nsec > 1 else 1.0
            z11 = (b12 - a12 * gain1) * y0
            z10 = (b11 - a11 * gain1) * y0 + z11
        # LPF{·} of Eq. (7) as SOS, direct form II transposed
        y = b00 * raw + z00
        z00 = b01 * raw - a01 * y + z01
        z01 = b02 * raw - a02 * y
        if nsec > 1:
            x = y
            y = b10 * x + z10
            z10 = b11 * x - a11 * y + z11
            z11 = b12 * x - a12 * y
        force[k] = y
        if j < startup:
            code = STARTUP
        status[k] = code
        if aux:
            pos_out[k] = t1
            vel_out[k] = vs

    state[0] = count + n_in
    state[1] = vs
    state[2] = xi0
    state[3] = xi1
    state[10] = xi2
    state[4], state[5], state[6], state[7] = z00, z01, z10, z11
    state[8] = countdown
    state[9] = last_row


def ring_length(max_shift: int) -> int:
    """Smallest power of two holding ``max_shift + 3`` samples of history."""
    need = max_shift + 3
    return 1 << (need - 1).bit_length()


def empty_aux() -> np.ndarray:
    """Zero-length array that tells the kernel not to write auxiliary outputs."""
    return np.empty(0, dtype=np.float64)
