"""Closing a tooth window: features, engagement, window alignment, tooth-level breakage.

Called by :func:`cutforce.monitoring.teeth.tooth_kernel` at the end of every tooth period
(the method is in the docstring of :mod:`cutforce.monitoring.teeth`).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from cutforce.monitoring._layout import (
    ALIGN_MARGIN,
    E_DETECT,
    E_FLUTE,
    E_KIND,
    E_RELATIVE,
    E_SIGMA,
    E_SOURCE,
    E_THRESHOLD,
    E_TIME,
    E_VALUE,
    F_COUNT,
    F_CUSUM,
    F_D1,
    F_FEED,
    F_G,
    F_P,
    F_PEND,
    F_PEND_R,
    F_PEND_S,
    F_PEND_T,
    F_PEND_V,
    F_R2,
    F_REV,
    F_T1,
    F_Z1,
    FLAG_ARMED,
    FLAG_ENGAGED,
    FLAG_STEADY,
    IMMEDIATE_SIGMA,
    KIND_BREAKAGE,
    P_A_N,
    P_A_P,
    P_A_T,
    P_BETA,
    P_ENG,
    P_KB,
    P_M,
    P_STEADY,
    P_WARM,
    P_Z,
    R_FEED,
    R_FLAGS,
    R_FLUTE,
    R_GAIN,
    R_LEVEL,
    R_MEAN,
    R_NOISE,
    R_PEAK,
    R_RES,
    R_T0,
    R_T1,
    R_X,
    R_Z,
    S_ALIGNED,
    S_CHAIN,
    S_DIR,
    S_ENG,
    S_LAST_T,
    S_LAST_X,
    S_LATCH,
    S_NOISE,
    S_NOISE_N,
    S_OKRUN,
    S_PAT_N,
    S_PREV_G,
    S_PREV_OK,
    S_PREV_P,
    S_REV_T,
    S_RVAR,
    S_RVAR_N,
    S_SHIFT,
    S_SKIP,
    S_T_START,
    S_TBAD,
    S_TBINS,
    S_TPL_N,
    S_TRMS,
    S_X_START,
    SOURCE_TEETH,
    SOURCE_TOOTH,
)  # fmt: skip
from cutforce.monitoring.detectors import (
    align,
    chipping_revolution,
    latch,
    learn_variance,
    load_holds,
)  # fmt: skip


@numba.njit(cache=True, error_model="numpy")
def close_tooth(
    k_abs: int, par: NDArray, s: NDArray, wave: NDArray, flute: NDArray, history: NDArray,
    rec: NDArray, n_rec: int, ev: NDArray, n_ev: int,
) -> tuple[int, int]:  # fmt: skip
    """Close tooth ``k_abs`` (its bins are in ``wave[0]``): write its record, judge it.

    Returns the updated ``(n_rec, n_ev)``.
    """
    z = int(par[P_Z])
    m = int(par[P_M])
    j = k_abs % z
    if s[S_SKIP] > 0.0:  # cut short by a boundary move: not a tooth, and no gap in the cut
        s[S_SKIP] = 0.0
        return n_rec, n_ev
    feed = s[S_LAST_X] - s[S_X_START]
    afeed = abs(feed)
    ok = s[S_TBAD] == 0.0 and s[S_TBINS] == m and afeed > 0.0
    # steady feed: the travel over the last revolution (z teeth) against the one before;
    # per revolution, because the cutting force itself makes the table speed ripple with
    # the teeth (±20 % at 1000 min^-1), the more so with a broken flute
    s[S_OKRUN] = s[S_OKRUN] + 1.0 if ok else 0.0  # consecutive complete teeth
    flute[j, F_FEED] = afeed
    rev = 0.0
    for q in range(z):
        rev += flute[q, F_FEED]
    prev_rev = flute[j, F_REV]  # the same sum, z teeth ago
    flute[j, F_REV] = rev
    steady = (
        s[S_OKRUN] >= 2 * z
        and abs(rev - prev_rev) <= par[P_STEADY] * max(rev, prev_rev)
    )
    if n_rec >= rec.shape[0]:
        return n_rec, n_ev  # cannot happen with the capacity process() gives; never write past
    row = rec[n_rec]
    row[:] = math.nan
    row[R_T0] = s[S_T_START]
    row[R_T1] = s[S_LAST_T]
    row[R_X] = s[S_LAST_X]
    row[R_FEED] = feed
    row[R_FLAGS] = 0.0
    row[R_FLUTE] = j
    if not steady:
        if not ok:
            s[S_CHAIN] = 0.0
        s[S_ENG] = 0.0
        flute[:, F_Z1] = math.nan
        s[S_PREV_OK] = 0.0
        return n_rec + 1, n_ev
    direction = 1.0 if feed > 0 else -1.0
    w = wave[0]
    mean = 0.0
    peak = -math.inf
    for b in range(m):
        w[b] *= direction
        mean += w[b]
        peak = max(peak, w[b])
    mean /= m
    # bin noise from the same flute one revolution earlier: var(W_k − W_{k−z}) = 2 σ_b²
    ring = wave[1 + j]
    if s[S_CHAIN] >= z:
        e = 0.0
        for b in range(m):
            e += (w[b] - ring[b]) ** 2
        e *= 0.5 / m
        if s[S_NOISE_N] > 10 and e > 16.0 * s[S_NOISE]:
            e = 16.0 * s[S_NOISE]  # a breakage or a burst must not swamp the noise estimate
        a_n = max(par[P_A_N], 1.0 / (s[S_NOISE_N] + 1.0))
        s[S_NOISE] += a_n * (e - s[S_NOISE])
        s[S_NOISE_N] += 1.0
    ring[:] = w
    # the gain against the template of the teeth before (unbiased: in an air cut the noise
    # of this tooth is not in it), then the template learns this tooth
    tpl = wave[z + 1]
    tt = 0.0
    at = 0.0
    for b in range(m):
        ac = w[b] - mean
        tt += tpl[b] * tpl[b]
        at += ac * tpl[b]
    a_tpl = max(par[P_A_T], 1.0 / (s[S_TPL_N] + 1.0))
    for b in range(m):
        tpl[b] += a_tpl * (w[b] - mean - tpl[b])
    s[S_TPL_N] += 1.0
    s[S_CHAIN] += 1.0
    noise = s[S_NOISE]
    row[R_MEAN] = mean
    row[R_PEAK] = peak
    row[R_NOISE] = math.sqrt(noise) if s[S_NOISE_N] > 0 else math.nan
    row[R_FLAGS] = FLAG_STEADY
    s[S_DIR] = direction
    # the template is the cut only where it stands out of what averaging noise leaves in it:
    # an EWMA of waveforms of bin noise σ_b has RMS σ_b·sqrt(α/(2 − α))
    a_t = par[P_A_T]
    floor = 3.0 * math.sqrt(noise * a_t / (2.0 - a_t))
    if not tt > 0.0:
        s[S_PREV_OK] = 0.0
        return n_rec + 1, n_ev
    trms = math.sqrt(tt / m)
    gain = at / tt
    row[R_GAIN] = gain
    row[R_LEVEL] = gain * trms  # zero on average in an air cut: the envelopes need it there
    if not (s[S_NOISE_N] > 0 and tt / m > floor * floor):
        s[S_PREV_OK] = 0.0
        s[S_ENG] = 0.0
        flute[:, F_Z1] = math.nan
        return n_rec + 1, n_ev
    s[S_TRMS] = trms
    warm = par[P_WARM]
    # gain residual against the neighbouring tooth: r = g_k − p_j·g_{k−1}/p_{j−1}
    p_j = flute[j, F_P] if flute[j, F_COUNT] > 0 else gain
    resid = math.nan
    zr = math.nan
    # the residual's noise in newtons (r·rms(T)) is the estimator's, whatever the load: the
    # relative noise, and with it every threshold, follows the load at once
    sigma = math.sqrt(s[S_RVAR]) / trms if s[S_RVAR_N] > 0 else math.inf
    expected = math.nan
    # both flutes' usual gains must be known: a first gain is its own baseline, and the
    # exact zeros that gives would drag the noise level down
    known = flute[j, F_COUNT] > 4 and flute[(j - 1) % z, F_COUNT] > 4
    if s[S_PREV_OK] > 0.0 and s[S_PREV_P] > 0.0 and known:
        expected = p_j * s[S_PREV_G] / s[S_PREV_P]
        resid = gain - expected
        zr = resid / sigma
        row[R_RES] = resid
        row[R_Z] = zr
        # the noise level learns each residual a revolution late: the test over this flute's
        # next tooth must not find a breakage's own residuals in it
        if math.isfinite(flute[j, F_R2]):
            learn_variance(s, S_RVAR, S_RVAR_N, flute[j, F_R2], par[P_A_N])
        flute[j, F_R2] = (resid * trms) ** 2
    # engaged below engaged_noise, and it stays engaged up to twice that: the breakage it
    # must report raises the residuals it learns from
    limit = 2.0 * par[P_ENG] if s[S_ENG] > 0.0 else par[P_ENG]
    engaged = s[S_RVAR_N] >= 2 * z and sigma < limit
    a_p = max(par[P_A_P], 1.0 / (flute[j, F_COUNT] + 1.0))
    flute[j, F_P] = p_j + a_p * (gain - p_j)
    flute[j, F_COUNT] += 1.0
    s[S_PREV_G] = gain
    s[S_PREV_P] = p_j
    s[S_PREV_OK] = 1.0
    if s[S_LATCH] > 0.0:
        s[S_LATCH] -= 1.0
    if not engaged:
        s[S_ENG] = 0.0
        flute[:, F_Z1] = math.nan
        flute[:, F_CUSUM] = 0.0
        return n_rec + 1, n_ev
    s[S_ENG] += 1.0
    row[R_FLAGS] = FLAG_STEADY + FLAG_ENGAGED
    # (holding the boundaries while a chipping CUSUM runs found 3 more of 84 f_z/3 chips
    # within 40 revolutions, but at a slot's exit, where the flutes' shares move on their
    # own, it kept windows the engagement had left and raised a false breakage alarm)
    if j == z - 1 and s[S_ENG] >= 2 * z:
        # keep the tooth boundary where one flute's cut ends and the next one's begins (the
        # template's largest jump); the engagement changes on entry, exit and width steps
        shift = align(wave, z, m)
        tpl = wave[z + 1]
        if shift != 0 and abs(tpl[shift] - tpl[shift - 1]) > ALIGN_MARGIN * abs(tpl[0] - tpl[-1]):
            s[S_SHIFT] += shift
            for r_ in range(1, z + 2):
                wave[r_] = np.roll(wave[r_], -shift)
            # what was learned per flute belonged to the old windows
            flute[:, F_COUNT] = 0.0
            flute[:, F_CUSUM] = 0.0
            flute[:, F_Z1] = math.nan
            s[S_PAT_N] = 0.0
            s[S_CHAIN] = 0.0
            s[S_PREV_OK] = 0.0
            s[S_SKIP] = 1.0  # the tooth in progress has the wrong boundaries: drop it only
            s[S_ALIGNED] += 1.0
            return n_rec + 1, n_ev
    flute[j, F_G] = gain
    if j == 0:
        s[S_REV_T] = s[S_T_START]
    if s[S_ENG] > warm and s[S_LATCH] <= 0.0 and load_holds(par, s):
        row[R_FLAGS] += FLAG_ARMED
        # breakage seen by the tooth's gain: most of the cut it should have made is missing;
        # judged only where the loss of its usual cut would pass the threshold (below, the
        # test has no power and only noise could pass it)
        # ... and over this flute's last two teeth: a breakage stays, noise does not, so
        # that a loss a single tooth shows by less than the threshold is found a revolution on
        drop = resid / expected if expected > 0.0 else math.nan
        # a decision of one tooth or one revolution on this flute waits for the flute's next
        # tooth, which must have lost most of its cut too: a broken flute stays broken, while
        # the estimate's excursions that pass the threshold last a revolution or two (the
        # chain of armed teeth must not have broken in between: F_Z1 still set)
        pend = flute[j, F_PEND] if math.isfinite(flute[j, F_Z1]) else 0.0
        flute[j, F_PEND] = 0.0
        z2 = (zr + flute[j, F_Z1]) / math.sqrt(2.0)
        drop2 = 0.5 * (drop + flute[j, F_D1])
        t_pair = flute[j, F_T1]
        flute[j, F_Z1], flute[j, F_D1], flute[j, F_T1] = zr, drop, s[S_T_START]
        source = 0.0
        single = zr < -par[P_KB] and drop < -par[P_BETA] and p_j > par[P_KB] * sigma
        if pend > 0.0 and drop < -par[P_BETA]:
            source, value, relative = pend, flute[j, F_PEND_V], flute[j, F_PEND_R]
            t_event, sigma = flute[j, F_PEND_T], flute[j, F_PEND_S]
        elif single and zr < -IMMEDIATE_SIGMA:
            source, value, relative, t_event = SOURCE_TOOTH, zr, drop, s[S_T_START]
        elif single:
            flute[j, F_PEND], flute[j, F_PEND_V] = SOURCE_TOOTH, zr
            flute[j, F_PEND_T], flute[j, F_PEND_R], flute[j, F_PEND_S] = s[S_T_START], drop, sigma
        elif (z2 < -par[P_KB] and drop2 < -par[P_BETA]
              and math.sqrt(2.0) * p_j > par[P_KB] * sigma):  # fmt: skip
            flute[j, F_PEND], flute[j, F_PEND_V], flute[j, F_PEND_T] = SOURCE_TEETH, z2, t_pair
            flute[j, F_PEND_R], flute[j, F_PEND_S] = drop2, sigma
        if source > 0.0:
            e_row = ev[min(n_ev, ev.shape[0] - 1)]  # the caller sizes ev; never past it
            e_row[E_KIND] = KIND_BREAKAGE
            e_row[E_TIME] = t_event
            e_row[E_DETECT] = s[S_LAST_T]
            e_row[E_VALUE] = value
            e_row[E_THRESHOLD] = -par[P_KB]
            e_row[E_FLUTE] = j
            e_row[E_RELATIVE] = relative
            e_row[E_SIGMA] = sigma
            e_row[E_SOURCE] = source
            n_ev += 1
            latch(par, s, flute)
    else:
        flute[j, F_Z1] = math.nan  # the next tooth of this flute starts a new pair
    if s[S_ENG] >= z and j == z - 1:  # a whole engaged revolution: its flute pattern
        n_ev = chipping_revolution(par, s, flute, trms, n_ev, ev, history)
    return n_rec + 1, n_ev
