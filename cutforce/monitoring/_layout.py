"""Layout of the tooth monitor's numba arrays: parameters, state, outputs (no logic here).

Shared by :mod:`cutforce.monitoring.teeth` (the per-sample loop),
:mod:`cutforce.monitoring.tooth_window` (closing a tooth window) and
:mod:`cutforce.monitoring.detectors` (breakage and chipping decisions). Numba freezes these
module-level integers as compile-time constants.
"""

# -- parameters -------------------------------------------------------------------------------
(P_BIN_RATE, P_Z, P_M, P_A_T, P_A_P, P_A_N, P_WARM, P_ENG, P_STEADY, P_KB, P_BETA,
 P_KAPPA, P_H, P_LATCH, P_TOOTH, P_REV, P_A_D, P_DECIM, P_LOAD, P_BLOAD) = range(20)  # fmt: skip
N_PAR = 20

# -- scalar state -----------------------------------------------------------------------------
(S_N, S_BIN, S_SUM, S_CNT, S_BAD, S_T_START, S_X_START, S_TBINS, S_TBAD, S_SHIFT,
 S_CHAIN, S_ENG, S_NOISE, S_NOISE_N, S_RVAR, S_RVAR_N, S_PREV_G, S_PREV_P, S_PREV_OK,
 S_OKRUN, S_LATCH, S_D_T, S_LAST_X, S_LAST_T, S_TPL_N, S_ALIGNED, S_TRMS, S_DIR,
 S_RUN, S_LAST_BAD, S_DVAR, S_DVAR_N, S_PTR, S_DPTR, S_PAT_N, S_YVAR, S_YVAR_N, S_NEG_N,
 S_REV_T, S_SETTLED, S_SKIP, S_LOAD, S_LOAD_LONG, S_HIST_N, S_IP_END, S_IP_T, S_IP_MIN,
 S_IP_V, S_IP_F, S_IP_S) = range(50)  # fmt: skip
N_STATE = 50
#: S_IP_END..S_IP_S: a force-integral breakage waiting to be confirmed (the sample count by
#: which it must be, event time, lowest E since, D in noise levels, flute, noise level)

# -- per-flute state --------------------------------------------------------------------------
(F_P, F_G, F_U, F_CUSUM, F_CUSUM_T, F_COUNT, F_FEED, F_REV, F_Z1, F_D1, F_T1, F_R2,
 F_PEND, F_PEND_V, F_PEND_T, F_PEND_R, F_PEND_S) = range(17)  # fmt: skip
N_FLUTE = 17
#: F_PEND..F_PEND_S: a breakage decided by one tooth or one revolution of this flute, waiting
#: for the flute's next tooth to confirm it (statistic, value, event time, relative loss,
#: noise level of the decision)

# -- outputs ----------------------------------------------------------------------------------
(R_T0, R_T1, R_X, R_FEED, R_MEAN, R_PEAK, R_GAIN, R_RES, R_Z, R_LEVEL, R_NOISE, R_FLAGS,
 R_FLUTE) = range(13)  # fmt: skip
N_REC = 13
FLAG_STEADY, FLAG_ENGAGED, FLAG_ARMED = 1, 2, 4
(E_KIND, E_TIME, E_DETECT, E_VALUE, E_THRESHOLD, E_FLUTE, E_RELATIVE, E_SIGMA,
 E_SOURCE) = range(9)  # fmt: skip
N_EV = 9
#: Which statistic decided (E_SOURCE): the tooth's gain, the force integral, the flute
#: pattern of a revolution, the chipping CUSUM, the flute's tooth gains of two revolutions.
SOURCE_TOOTH, SOURCE_INTEGRAL, SOURCE_PATTERN, SOURCE_CUSUM, SOURCE_TEETH = (
    1.0, 2.0, 3.0, 4.0, 5.0)  # fmt: skip
KIND_BREAKAGE, KIND_CHIPPING = 1.0, 2.0
#: Revolutions over which the load must hold still for the chipping CUSUM to run ...
LOAD_REVOLUTIONS = 4
#: ... and revolutions of steady load before it does (the pattern settles after a change).
SETTLE_REVOLUTIONS = 32
#: A revolution's mean gain (its cut against the template) off 1 by more than ``steady_load``
#: and by more than this many of its noise levels is a load change (chipping is not judged).
REVOLUTION_SIGMA = 4.0
#: Breakage is judged only while the load also held within twice ``breakage_load`` over this
#: many revolutions: a cut's exit or entry builds up over many revolutions, each of them
#: changing the load by less than the short test sees, while the flutes' shares move.
LONG_LOAD_REVOLUTIONS = 16
#: A new tooth boundary must jump this much more than the present one before windows move.
ALIGN_MARGIN = 2.0
#: Revolutions whose tooth-period sums, averaged, are the breakage statistic's reference.
REFERENCE_REVOLUTIONS = 3
#: The flute pattern of a revolution is judged for breakage only when its mean gain (the
#: cut against the template) exceeds this.
MIN_SHARE = 0.45
#: Noise levels learn from squares clipped at this multiple of their estimate (3σ).
CLIP = 9.0
#: The breakage statistic is evaluated every this many samples (0.4 ms at 20 kHz).
BREAKAGE_DECIMATION = 8

#: A force-integral deficit is reported as a broken flute's once it formed within one tooth
#: period (``D``) as deep as ``DEPTH`` of the window's cut revolutions before, or once ``E``
#: comes back above ``RECOVERY`` of its lowest value within ``CONFIRM_TEETH`` tooth periods,
#: on steady feed: a broken flute's missing cut is confined to its own window (the next
#: flute even cuts more), while a load that falls (a slot's exit, a feed change, the
#: estimate's error in an acceleration) falls by a part of the cut and stays down.
DEPTH = 0.75
RECOVERY = 0.5
CONFIRM_TEETH = 1.5

#: A single-tooth or single-revolution breakage statistic beyond this many noise levels is
#: reported at once; below, the flute's next tooth must confirm it (a broken flute stays
#: broken; the estimate's excursions that pass the threshold last a revolution or two).
IMMEDIATE_SIGMA = 8.0
