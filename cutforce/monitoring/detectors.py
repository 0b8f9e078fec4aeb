"""Breakage and chipping decisions of the tooth monitor (numba; see :mod:`.teeth`).

:func:`breakage_step` runs every ``BREAKAGE_DECIMATION`` samples on the force integral,
:func:`chipping_revolution` once per engaged revolution on the flute pattern; both write
event rows of the layout in :mod:`._layout`.
"""

from __future__ import annotations

import math

import numba
from numpy.typing import NDArray

from cutforce.monitoring._layout import (
    CLIP,
    CONFIRM_TEETH,
    DEPTH,
    E_DETECT,
    E_FLUTE,
    E_KIND,
    E_RELATIVE,
    E_SIGMA,
    E_SOURCE,
    E_THRESHOLD,
    E_TIME,
    E_VALUE,
    F_CUSUM,
    F_CUSUM_T,
    F_G,
    F_PEND,
    F_PEND_R,
    F_PEND_S,
    F_PEND_T,
    F_PEND_V,
    F_U,
    F_Z1,
    IMMEDIATE_SIGMA,
    KIND_BREAKAGE,
    KIND_CHIPPING,
    LOAD_REVOLUTIONS,
    LONG_LOAD_REVOLUTIONS,
    MIN_SHARE,
    P_A_D,
    P_A_N,
    P_A_P,
    P_BETA,
    P_BIN_RATE,
    P_BLOAD,
    P_DECIM,
    P_H,
    P_KAPPA,
    P_KB,
    P_LATCH,
    P_LOAD,
    P_M,
    P_REV,
    P_STEADY,
    P_TOOTH,
    P_WARM,
    P_Z,
    RECOVERY,
    REFERENCE_REVOLUTIONS,
    REVOLUTION_SIGMA,
    S_D_T,
    S_DPTR,
    S_DVAR,
    S_DVAR_N,
    S_ENG,
    S_HIST_N,
    S_IP_END,
    S_IP_F,
    S_IP_MIN,
    S_IP_S,
    S_IP_T,
    S_IP_V,
    S_LAST_BAD,
    S_LAST_T,
    S_LATCH,
    S_LOAD,
    S_LOAD_LONG,
    S_N,
    S_NEG_N,
    S_PAT_N,
    S_PTR,
    S_REV_T,
    S_RUN,
    S_RVAR,
    S_SETTLED,
    S_SHIFT,
    S_TRMS,
    S_YVAR,
    S_YVAR_N,
    SETTLE_REVOLUTIONS,
    SOURCE_CUSUM,
    SOURCE_INTEGRAL,
    SOURCE_PATTERN,
)  # fmt: skip


@numba.njit(cache=True, error_model="numpy")
def align(wave: NDArray, z: int, m: int) -> int:
    """Bin shift that puts the tooth boundary at the template's largest jump."""
    tpl = wave[z + 1]
    best, at = -1.0, 0
    for b in range(m):
        jump = abs(tpl[b] - tpl[b - 1])  # b − 1 = −1 wraps to the last bin
        if jump > best:
            best, at = jump, b
    return at


@numba.njit(cache=True, error_model="numpy", _nrt=False)
def learn_variance(s: NDArray, var: int, count: int, x2: float, a_min: float) -> None:
    """Update the mean square ``s[var]`` (a running mean, then an EWMA of ``a_min``).

    Each square is clipped at ``CLIP``·(the estimate so far): a breakage or a burst cannot
    swamp the noise level, and an early estimate that came out low still grows (excluding
    large values instead could lock it there).
    """
    if s[var] > 0.0 and x2 > CLIP * s[var]:  # a zero estimate must not lock at zero
        x2 = CLIP * s[var]
    a = max(a_min, 1.0 / (s[count] + 1.0))
    s[var] += a * (x2 - s[var])
    s[count] += 1.0


@numba.njit(cache=True, error_model="numpy")
def latch(par: NDArray, s: NDArray, flute: NDArray) -> None:
    """After an event: re-learn before the next decision."""
    s[S_LATCH] = par[P_LATCH]
    flute[:, F_CUSUM] = 0.0
    flute[:, F_Z1] = math.nan
    flute[:, F_PEND] = 0.0


@numba.njit(cache=True, error_model="numpy", _nrt=False)
def load_holds(par: NDArray, s: NDArray) -> bool:
    """Whether breakage may be judged: the load held over the short and the long span.

    The template's RMS moved by at most ``breakage_load`` over ``LOAD_REVOLUTIONS`` and by
    at most twice that over ``LONG_LOAD_REVOLUTIONS``: on a slot's exit the flutes' shares
    move while the load falls by a few per cent per revolution (the study's one false alarm
    on paper2016 came 0.14 s before the tool left the block, the load 27 % below its value
    16 revolutions before; in steady cutting that change stays below 10 %, at the detected
    breakages and chips too).
    """
    return s[S_LOAD] <= par[P_BLOAD] and s[S_LOAD_LONG] <= 2.0 * par[P_BLOAD]


@numba.njit(cache=True, error_model="numpy")
def chipping_revolution(
    par: NDArray, s: NDArray, flute: NDArray, trms: float, n_ev: int, ev: NDArray,
    history: NDArray,
) -> int:
    """Chipping CUSUMs on the flute pattern of the revolution just completed.

    While the load changes (the template's RMS moves by more than ``steady_load`` over
    ``LOAD_REVOLUTIONS``: entry, exit, depth and width steps) and for ``SETTLE_REVOLUTIONS``
    after, the usual pattern follows quickly and nothing is judged; in steady cutting it is
    held while any CUSUM runs, so that a chip stands out until it is reported, and the noise
    level learns only in control. A revolution whose mean gain leaves 1 by more than
    ``steady_load`` and :data:`REVOLUTION_SIGMA` of its noise levels is such a change too (a
    step the template's RMS follows revolutions late). A flute that lost more than
    ``breakage_drop`` of its usual share in this revolution, by more than ``breakage_sigma``
    noise levels, is reported as broken at once, while the load held within
    ``breakage_load`` (a breakage barely moves it: the next flute takes the chip). The
    noise level is learned in gain units (the shares' noise grows as the revolution's mean
    gain falls, on an exit for instance).
    """
    z = flute.shape[0]
    mean = 0.0
    for q in range(z):
        mean += flute[q, F_G]
    mean /= z
    if not mean > 0.0:
        return n_ev
    # shares are judged only while the revolution cut most of what the template says (a
    # broken flute of two leaves a half): as a cut fades out the gains are mostly noise
    if (mean > MIN_SHARE and s[S_PAT_N] >= par[P_WARM] / z and s[S_ENG] > par[P_WARM]
            and s[S_LATCH] <= 0.0 and s[S_YVAR_N] >= par[P_WARM]
            and load_holds(par, s)):  # fmt: skip
        sigma = math.sqrt(s[S_YVAR]) / (trms * mean)
        for c in range(z):
            prev = (c - 1) % z
            e_c = flute[c, F_G] / mean - flute[c, F_U]
            y = flute[prev, F_G] / mean - flute[prev, F_U] - e_c
            # a broken flute's share goes to the next one: y = 2·u_c, which must be able to
            # pass the threshold for the test to mean anything
            powered = 2.0 * flute[c, F_U] > par[P_KB] * sigma
            if (powered and y > par[P_KB] * sigma and -e_c > par[P_BETA] * flute[c, F_U]
                    and y <= IMMEDIATE_SIGMA * sigma):  # fmt: skip
                # decided when the flute's next tooth confirms it (tooth_window.close_tooth)
                flute[c, F_PEND], flute[c, F_PEND_V] = SOURCE_PATTERN, -y / sigma
                flute[c, F_PEND_T], flute[c, F_PEND_R] = s[S_REV_T], e_c / flute[c, F_U]
                flute[c, F_PEND_S] = sigma
            elif powered and y > par[P_KB] * sigma and -e_c > par[P_BETA] * flute[c, F_U]:
                e_row = ev[min(n_ev, ev.shape[0] - 1)]  # the caller sizes ev; never past it
                e_row[E_KIND] = KIND_BREAKAGE
                e_row[E_TIME] = s[S_REV_T]
                e_row[E_DETECT] = s[S_LAST_T]
                e_row[E_VALUE] = -y / sigma
                e_row[E_THRESHOLD] = -par[P_KB]
                e_row[E_FLUTE] = c
                e_row[E_RELATIVE] = e_c / flute[c, F_U]
                e_row[E_SIGMA] = sigma
                e_row[E_SOURCE] = SOURCE_PATTERN
                latch(par, s, flute)
                return n_ev + 1
    # history: the template RMS of the last LOAD_REVOLUTIONS revolutions since the windows
    # last moved, then a ring of the last LONG_LOAD_REVOLUTIONS engaged ones (a move rolls
    # the template, its RMS stays)
    k_hist = int(s[S_PAT_N]) % LOAD_REVOLUTIONS
    old = history[k_hist]  # the template RMS LOAD_REVOLUTIONS ago
    history[k_hist] = trms
    full = s[S_PAT_N] >= LOAD_REVOLUTIONS
    s[S_LOAD] = abs(trms - old) / trms if full else math.inf
    k_long = LOAD_REVOLUTIONS + int(s[S_HIST_N]) % LONG_LOAD_REVOLUTIONS
    oldest = history[k_long]  # ... and LONG_LOAD_REVOLUTIONS ago
    history[k_long] = trms
    s[S_HIST_N] += 1.0
    s[S_LOAD_LONG] = (abs(trms - oldest) / trms if s[S_HIST_N] > LONG_LOAD_REVOLUTIONS
                      else math.inf)  # fmt: skip
    # the revolution's cut against the template: a chip moves material from one flute to
    # the next and leaves its mean gain as it was, a depth, width or feed change moves it
    # at once, revolutions before the template's RMS follows (so does a breakage, but the
    # breakage tests above have judged this revolution already; and so does a large chip
    # that starts in a revolution's last tooth, once: it is then re-learned as the usual
    # pattern, the price of no alarm at load steps, docs/monitoring.md)
    jump = abs(mean - 1.0)
    moved = (jump > par[P_LOAD]
             and jump > REVOLUTION_SIGMA * math.sqrt(s[S_RVAR] / (2.0 * z)) / trms)  # fmt: skip
    steady = full and s[S_LOAD] <= par[P_LOAD] and not moved
    # after a load change the pattern settles before it is judged (it followed with a lag)
    s[S_SETTLED] = s[S_SETTLED] + 1.0 if steady else 0.0
    settling = s[S_SETTLED] < SETTLE_REVOLUTIONS
    running = False
    for c in range(z):
        running = running or flute[c, F_CUSUM] > 0.0
    learned = s[S_PAT_N] >= par[P_WARM] / z
    if settling:
        flute[:, F_CUSUM] = 0.0
        running = False
        if learned:  # the noise level learns here too (the breakage test needs it early)
            for c in range(z):
                prev = (c - 1) % z
                y = (flute[prev, F_G] / mean - flute[prev, F_U]
                     - flute[c, F_G] / mean + flute[c, F_U])  # fmt: skip
                learn_variance(s, S_YVAR, S_YVAR_N, (y * mean * trms) ** 2, par[P_A_N])
    elif learned and s[S_ENG] > par[P_WARM]:
        sigma = math.sqrt(s[S_YVAR]) / (trms * mean) if s[S_YVAR_N] > 0 else math.inf
        for c in range(z):
            # flute c cut less than its usual share and the one after it, c − 1, more
            prev = (c - 1) % z
            e_c = flute[c, F_G] / mean - flute[c, F_U]
            e_p = flute[prev, F_G] / mean - flute[prev, F_U]
            y = e_p - e_c
            zc = y / sigma
            if not running:  # the noise level learns in control only
                learn_variance(s, S_YVAR, S_YVAR_N, (y * mean * trms) ** 2, par[P_A_N])
            if s[S_LATCH] > 0.0 or s[S_YVAR_N] < par[P_WARM]:
                continue
            up = flute[c, F_CUSUM] + zc - par[P_KAPPA]
            if flute[c, F_CUSUM] <= 0.0 and up > 0.0:
                flute[c, F_CUSUM_T] = s[S_REV_T]
            flute[c, F_CUSUM] = max(0.0, up)
            if flute[c, F_CUSUM] > par[P_H]:
                e_row = ev[min(n_ev, ev.shape[0] - 1)]  # the caller sizes ev; never past it
                # a flute that lost most of its share at once has broken, not chipped
                broken = -e_c > par[P_BETA] * flute[c, F_U]
                e_row[E_KIND] = KIND_BREAKAGE if broken else KIND_CHIPPING
                e_row[E_TIME] = flute[c, F_CUSUM_T]
                e_row[E_DETECT] = s[S_LAST_T]
                e_row[E_VALUE] = flute[c, F_CUSUM]
                e_row[E_THRESHOLD] = par[P_H]
                e_row[E_FLUTE] = c
                e_row[E_RELATIVE] = e_c
                e_row[E_SIGMA] = sigma
                e_row[E_SOURCE] = SOURCE_CUSUM
                n_ev += 1
                latch(par, s, flute)
                running = False
                break
    # the usual pattern: quick while the load changes, the mean since the load became steady
    # while it settles (an accurate start for the CUSUM), held while a CUSUM runs, else slow
    if not steady:
        a_u = max(1.0 / LOAD_REVOLUTIONS, 1.0 / (s[S_PAT_N] + 1.0))
    elif settling:
        a_u = 1.0 / s[S_SETTLED]  # S_SETTLED ≥ 1 here: this revolution was steady
    elif running:
        a_u = 0.0
    else:
        a_u = max(par[P_A_P], 1.0 / (s[S_PAT_N] + 1.0))
    for q in range(z):
        flute[q, F_U] += a_u * (flute[q, F_G] / mean - flute[q, F_U])
    s[S_PAT_N] += 1.0
    return n_ev



@numba.njit(cache=True, error_model="numpy", _nrt=False)
def ago(ring: NDArray, ptr: int, delay: float) -> float:
    """Ring value ``delay`` samples before the newest (at ``ptr``), linear interpolation."""
    n = ring.shape[0]
    i0 = int(delay)
    frac = delay - i0
    a = ptr - i0
    if a < 0:
        a += n
    b = a - 1 if a > 0 else n - 1
    return (1.0 - frac) * ring[a] + frac * ring[b]


@numba.njit(cache=True, error_model="numpy", _nrt=False)  # no refcounting: called often
def breakage_step(
    t: float, x: float, par: NDArray, s: NDArray, run_ring: NDArray, q_ring: NDArray,
    e_ring: NDArray, x_ring: NDArray, ev: NDArray, n_ev: int,
) -> int:  # fmt: skip
    """Breakage statistics ``E`` and ``D`` at a decimated sample (see :mod:`.teeth`)."""
    tooth = par[P_TOOTH]
    rev = par[P_REV]
    step = par[P_DECIM]
    n = s[S_N]  # samples so far, this one included
    dptr = int(s[S_DPTR]) + 1
    if dptr >= q_ring.shape[0]:
        dptr = 0
    s[S_DPTR] = dptr
    # S: the force summed over the last tooth period (full-rate running sum)
    q = s[S_RUN] - ago(run_ring, int(s[S_PTR]), tooth) if n > tooth + 2.0 else 0.0
    q_ring[dptr] = q
    x_ring[dptr] = x
    e_ring[dptr] = 0.0
    span = REFERENCE_REVOLUTIONS * rev + tooth
    if n < span + 2.0 * step or n - s[S_LAST_BAD] <= span + step:
        s[S_D_T] = math.nan  # not yet a whole span of valid samples
        s[S_IP_END] = 0.0
        return n_ev
    ref = 0.0
    for k in range(1, REFERENCE_REVOLUTIONS + 1):
        ref += ago(q_ring, dptr, k * rev / step)
    e = (q - ref / REFERENCE_REVOLUTIONS) / tooth  # E, in newtons of mean force
    e_ring[dptr] = e
    # the feed must be steady: the travel over the last tooth period against the same tooth
    # period a revolution earlier (phase-matched, so that the speed ripple the teeth make
    # cancels), judged at every step so that a stop or a feed change is seen within a tooth
    f1 = abs(x - ago(x_ring, dptr, tooth / step))
    f0 = abs(ago(x_ring, dptr, rev / step) - ago(x_ring, dptr, (rev + tooth) / step))
    top = max(f1, f0)
    steady = top > 0.0 and abs(f1 - f0) <= par[P_STEADY] * top
    gap = s[S_ENG] <= 0.0 or n - s[S_LAST_BAD] <= span + tooth + step
    if gap:
        s[S_IP_END] = 0.0  # a deficit waiting for its recovery is not judged across a gap
    if not steady or gap:
        s[S_D_T] = math.nan
        if s[S_IP_END] <= 0.0:  # nothing waits (always so after a gap)
            return n_ev
    # D: this deficit against the previous tooth's; a step of the estimate's offset (friction
    # compensation) is common to both, a broken flute's deficit is not
    d = e - ago(e_ring, dptr, tooth / step)
    learned = s[S_DVAR_N] >= 2.0 * par[P_WARM] * tooth / step  # two warm-ups of D values
    var = s[S_DVAR]
    if steady and learned and s[S_IP_END] <= 0.0 and s[S_ENG] > par[P_WARM] \
            and s[S_LATCH] <= 0.0 and load_holds(par, s):  # fmt: skip
        if d * d > 9.0 * var and d < 0.0:  # a deficit: where it began
            if math.isnan(s[S_D_T]):
                s[S_D_T] = t
                s[S_NEG_N] = n
        else:
            s[S_D_T] = math.nan
        kb = par[P_KB]
        if d < 0.0 and d * d > kb * kb * var and e < -par[P_BETA] * s[S_TRMS]:
            sigma = math.sqrt(var)
            s[S_IP_END] = n + CONFIRM_TEETH * tooth
            s[S_IP_T] = s[S_D_T]
            s[S_IP_MIN] = e
            s[S_IP_V] = d / sigma
            # the flute whose tooth window holds the sample where the deficit began (the
            # missing cut starts there; half a tooth earlier is the previous flute's window)
            k = math.floor((s[S_NEG_N] * par[P_BIN_RATE] - s[S_SHIFT]) / par[P_M])
            s[S_IP_F] = int(k) % int(par[P_Z])
            s[S_IP_S] = sigma
            s[S_D_T] = math.nan
    if s[S_IP_END] > 0.0:
        # a deficit found: a broken flute's forms within one tooth period (D) as deep as
        # the window's cut, or comes back up once the window has passed; a load that falls
        # stays part of the way down
        s[S_IP_MIN] = min(s[S_IP_MIN], e)
        load = ref / (REFERENCE_REVOLUTIONS * tooth)  # this window's cut, revolutions ago
        if s[S_LATCH] > 0.0:  # another test reported the breakage meanwhile
            s[S_IP_END] = 0.0
        elif steady and (e >= RECOVERY * s[S_IP_MIN] or (load > 0.0 and d <= -DEPTH * load)):
            e_row = ev[min(n_ev, ev.shape[0] - 1)]  # the caller sizes ev; never past it
            e_row[E_KIND] = KIND_BREAKAGE
            e_row[E_TIME] = s[S_IP_T]
            e_row[E_DETECT] = t
            e_row[E_VALUE] = s[S_IP_V]
            e_row[E_THRESHOLD] = -par[P_KB]
            e_row[E_FLUTE] = s[S_IP_F]
            e_row[E_RELATIVE] = s[S_IP_MIN] / s[S_TRMS]
            e_row[E_SIGMA] = s[S_IP_S]
            e_row[E_SOURCE] = SOURCE_INTEGRAL
            n_ev += 1
            s[S_IP_END] = 0.0
            s[S_LATCH] = par[P_LATCH]
        elif n >= s[S_IP_END]:
            s[S_IP_END] = 0.0
    if steady:
        learn_variance(s, S_DVAR, S_DVAR_N, d * d, par[P_A_D])
    return n_ev


