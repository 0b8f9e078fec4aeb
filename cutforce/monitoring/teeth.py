r"""Per-tooth features and the breakage and chipping detectors (numba, streaming).

Tooth waveforms
---------------
The spindle angle is known from the spindle speed (``θ = 2π·n/60·t``, up to a constant the
monitor never needs). The force is averaged in ``M`` angle bins per tooth period: tooth ``k``
gives a waveform ``W_k`` of ``M`` bin means, multiplied by the direction of travel (so that
cutting force is positive both ways). At the end of each engaged revolution the tooth
boundaries move to the largest jump of the mean waveform, where one flute's engagement ends
and the next one starts (edge forces jump there), so that each window holds one flute's cut;
they move only when that jump is ``ALIGN_MARGIN`` times the present boundary's (entry, exit
and width steps change the engagement), and what was learned per flute starts again.

Features of tooth ``k`` (flute ``j = k mod z``), all in :class:`ToothRecords`:

* mean ``m_k`` and peak of ``W_k`` (bin resolution);
* gain ``g_k = ⟨A_k, T⟩/⟨T, T⟩`` with ``A_k = W_k − m_k`` and ``T`` the running mean of the
  earlier teeth's ``A`` (template): the matched-filter estimate of how hard this tooth cut
  relative to the usual tooth, free of the friction offset that ``m_k`` carries;
* the neighbouring-tooth ratio ``λ_k = g_{k−1}/p_{j−1}`` (the previous tooth against its own
  usual gain ``p``), which carries every change common to all teeth (load, depth, immersion,
  entry and exit);
* the residual ``r_k = g_k − p_j·λ_k`` — a first difference over teeth of the normalised
  gains, so load changes cancel — and ``z_k = r_k/σ_r`` with ``σ_r`` its running RMS;
* the cutting level ``g_k·rms(T)``: the tooth's AC force along the template, unbiased (zero
  on average in an air cut), used by the envelope monitor;
* the bin noise σ_b (the same flute one revolution apart: ``var(W_k − W_{k−z}) = 2σ_b²``).

Teeth are judged only in steady feed (the table's travel over the last revolution within
``steady_feed`` of the revolution before: per revolution, because the cutting force itself
makes the table speed ripple with the teeth) with every sample valid. The cut is *engaged*
while the template stands out of the noise that averaging leaves in it and ``σ_r`` is below
``engaged_noise`` (in an air cut the gains are noise); once engaged, up to twice that.

Chipping
--------
Per flute, a two-sided CUSUM of ``z`` (reference κ, threshold h), after ``warmup_revolutions``
of engaged cutting: a persistent small change of one flute's share. A flute that cuts less
has chipped; one that cuts more follows a flute that chipped (it removes what that flute
left); one that lost more than ``breakage_drop`` of its share has broken (reported as a
breakage). The event time is where the CUSUM's run began, the detection time the end of the
deciding tooth.

Breakage
--------
Breakage is judged while the load holds (the template's RMS within ``breakage_load`` over
the last four revolutions and within twice that over the last sixteen: a breakage barely
moves it, while on entry, exit and steps each flute's share moves on its own; a slot's exit
takes the load down by a few per cent per revolution, which only the longer span sees — the
study's false alarms there came with the load 27 % below its value 16 revolutions before,
steady cutting and the detected breakages stayed below 10 %), and each test only where it
has the power to see a broken flute (the loss of the flute's usual cut would cross its
threshold; below that only noise could). By the tooth's gain, at the end of each armed
tooth: ``z_k < −breakage_sigma`` and ``r_k < −breakage_drop·p_j·λ_k`` (the tooth lost most
of the cut it should have made), or the
same over the flute's last two teeth, ``(z_k + z_{k−z})/√2`` and the mean loss — a breakage
stays, noise does not; ``σ_r`` learns each residual a revolution late, so that the broken
flute's first residual is not in the noise level its second one is judged by. The gains see
the waveform, which at low speed carries the most information per tooth. Once per revolution
on the flute pattern (:func:`~cutforce.monitoring.detectors.chipping_revolution`). And every
``BREAKAGE_DECIMATION`` samples on the force integral (which at high speed averages the
estimator's wide-band noise best): ``S(t)``, the force summed over the last tooth period
``T``, against the mean of the same sums 1, 2 and 3 revolutions earlier,

    E(t) = (S(t) − (S(t − T_rev) + S(t − 2T_rev) + S(t − 3T_rev))/3) / T    [N of mean force]

(fractional delays by linear interpolation of the running sum). A cut repeats every
revolution, runout included, so ``E`` is the estimator's noise (averaging three revolutions
for the reference makes it 1.15 times that of one window rather than 1.41) plus how much the
load changed in two revolutions — a few per cent at most for depth and width steps, entry and
exit, which all build up over many revolutions as the tool's circle crosses the edge; feed
changes are not judged (the feed gate). A step of the estimate's offset (the friction
compensation moving between map bins) would look alike, so the decision is on
``D(t) = E(t) − E(t − T)``, this deficit against the previous tooth's: common to both for an
offset step, not for a broken flute (whose neighbour even cuts more). Breakage when ``D``
falls below ``−breakage_sigma·σ_D`` (``σ_D`` its running RMS, learned on this cut) and ``E``
below ``−breakage_drop·rms(T)`` (a relative loss), while the tooth detectors are armed and
the feed is steady (the travel over the last tooth period within ``steady_feed`` of the same
period a revolution earlier). Summing the force first keeps the estimate's wide-band noise
small while the deficit of a broken flute grows with every sample: the alarm can come during
the broken flute's first missing cut. The event time is where ``D`` fell below ``−3σ_D`` in
this excursion.

Such a deficit is reported once it shows a broken flute's shape, on steady feed: formed
within one tooth period (``D``) as deep as ``DEPTH`` (0.75) of the window's cut of the
revolutions before, or back above ``RECOVERY`` (half) of its lowest ``E`` within
``CONFIRM_TEETH`` (1.5) tooth periods — the missing cut is confined to the broken flute's
window and the next flute even cuts more. A load that falls stays down: a slot's exit
takes 10–15 % of the feed force within a tooth (the front of the engagement, where the chip
is thickest, leaves the block first), and the estimate's error in a feed change takes
30–60 % over two teeth (the friction map is a function of position: the 100 µm bin in
which the feed falls holds the mean of both feeds' friction, applied already while the
table still moves fast, and the identified inertia's error follows with the
deceleration). Both passed the deficit test: on stage-family member family-0-2 they were 93
breakage alarms in 1.24 h of normal cutting.

The tooth, two-teeth and flute-pattern decisions wait for the flute's next tooth (one
revolution), which must have lost more than ``breakage_drop`` of its expected cut too: a
broken flute stays broken, while the estimate's excursions that pass the threshold last a
revolution or two (at 10 000–12 000 min⁻¹ the armed teeth of normal cutting fall below −5.5
noise levels about 2000 times more often than Gaussian noise would, mostly as "the tooth
before high, this one low"). A tooth or pattern statistic beyond ``IMMEDIATE_SIGMA`` (8)
noise levels is reported at once (none of 454 000 armed teeth of normal cutting at 10 000 and
12 000 min⁻¹ came below −7.5). The force integral decides by the shape of its deficit
(above), within two tooth periods. The event time stays that of the first deciding tooth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from cutforce.monitoring.config import MonitorConfig, ProcessInfo

__all__ = ["ToothMonitor", "ToothRecords"]

from cutforce.monitoring._layout import (
    BREAKAGE_DECIMATION,
    F_R2,
    F_Z1,
    LOAD_REVOLUTIONS,
    LONG_LOAD_REVOLUTIONS,
    N_EV,
    N_FLUTE,
    N_PAR,
    N_REC,
    N_STATE,
    P_A_D,
    P_A_N,
    P_A_P,
    P_A_T,
    P_BETA,
    P_BIN_RATE,
    P_BLOAD,
    P_DECIM,
    P_ENG,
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
    R_FLAGS,
    R_FLUTE,
    REFERENCE_REVOLUTIONS,
    S_BAD,
    S_BIN,
    S_CNT,
    S_D_T,
    S_DIR,
    S_DPTR,
    S_LAST_BAD,
    S_LAST_T,
    S_LAST_X,
    S_LOAD,
    S_LOAD_LONG,
    S_N,
    S_PTR,
    S_RUN,
    S_SHIFT,
    S_SUM,
    S_T_START,
    S_TBAD,
    S_TBINS,
    S_X_START,
)  # fmt: skip
from cutforce.monitoring.detectors import breakage_step
from cutforce.monitoring.tooth_window import close_tooth


@numba.njit(cache=True, error_model="numpy")
def tooth_kernel(
    time: NDArray, force: NDArray, valid: NDArray, position: NDArray,
    par: NDArray, s: NDArray, wave: NDArray, flute: NDArray, history: NDArray,
    run_ring: NDArray, q_ring: NDArray, e_ring: NDArray, x_ring: NDArray, rec: NDArray,
    ev: NDArray,
) -> tuple[int, int]:  # fmt: skip
    """Advance the tooth monitor over one chunk; return (records, events) written.

    The per-sample work is kept in local variables (bin sums, the running force sum and
    the ring pointer); the state array is written back before the per-bin, per-tooth and
    decimated steps, which read it.
    """
    m = int(par[P_M])
    rate = par[P_BIN_RATE]
    decim = int(par[P_DECIM])
    n_full = run_ring.shape[0]
    n_rec = 0
    n_ev = 0
    n = s[S_N]
    cur_bin = s[S_BIN]
    bsum, bcnt, bbad = s[S_SUM], s[S_CNT], s[S_BAD]
    run, last_bad = s[S_RUN], s[S_LAST_BAD]
    ptr = int(s[S_PTR])
    direction = s[S_DIR] if s[S_DIR] != 0.0 else 1.0
    countdown = decim - int(n) % decim
    for i in range(force.shape[0]):
        b = math.floor(n * rate)
        n += 1.0
        f = force[i]
        ok = valid[i]
        if ok:
            run += direction * f
        else:
            last_bad = n
        ptr += 1
        if ptr >= n_full:
            ptr = 0
        run_ring[ptr] = run
        if b != cur_bin:
            s[S_N] = n
            # the tooth's travel runs to where the next one starts; its evidence is complete
            # with the sample before
            s[S_LAST_X] = position[i]
            if i > 0:
                s[S_LAST_T] = time[i - 1]
            if cur_bin >= 0.0:
                rel = int(cur_bin - s[S_SHIFT])
                pos = rel % m
                if bcnt > 0.0 and bbad == 0.0:
                    wave[0, pos] = bsum / bcnt
                    s[S_TBINS] += 1.0
                else:
                    s[S_TBAD] = 1.0
                if pos == m - 1:
                    n_rec, n_ev = close_tooth(rel // m, par, s, wave, flute, history, rec,
                                               n_rec, ev, n_ev)  # fmt: skip
                    direction = s[S_DIR] if s[S_DIR] != 0.0 else 1.0
            cur_bin = b
            bsum = 0.0
            bcnt = 0.0
            bbad = 0.0
            if int(b - s[S_SHIFT]) % m == 0:
                s[S_T_START] = time[i]
                s[S_X_START] = position[i]
                s[S_TBINS] = 0.0
                s[S_TBAD] = 0.0
        if ok:
            bsum += f
            bcnt += 1.0
        else:
            bbad += 1.0
        countdown -= 1
        if countdown == 0:
            countdown = decim
            s[S_N] = n
            s[S_RUN] = run
            s[S_LAST_BAD] = last_bad
            s[S_PTR] = ptr
            n_ev = breakage_step(time[i], position[i], par, s, run_ring, q_ring, e_ring,
                                  x_ring, ev, n_ev)  # fmt: skip
    s[S_N] = n
    if force.shape[0] > 0:  # the last sample seen (a tooth may end with it)
        s[S_LAST_X] = position[force.shape[0] - 1]
        s[S_LAST_T] = time[force.shape[0] - 1]
    s[S_BIN] = cur_bin
    s[S_SUM], s[S_CNT], s[S_BAD] = bsum, bcnt, bbad
    s[S_RUN], s[S_LAST_BAD] = run, last_bad
    s[S_PTR] = ptr
    return n_rec, n_ev


@dataclass(frozen=True)
class ToothRecords:
    """Per-tooth features of a chunk (one row per completed tooth window).

    Columns (all ndarray, shape (n,)): ``start``, ``end`` [s]; ``position`` [m] (table, at
    the end); ``feed`` [m] (signed table travel over the tooth); ``mean``, ``peak`` [N]
    (direction-corrected); ``gain``, ``residual`` [-], ``z`` [noise levels]; ``level``,
    ``noise`` [N]; ``flags`` (1 steady, 2 engaged, 4 armed); ``flute``.
    """

    start: NDArray
    end: NDArray
    position: NDArray
    feed: NDArray
    mean: NDArray
    peak: NDArray
    gain: NDArray
    residual: NDArray
    z: NDArray
    level: NDArray
    noise: NDArray
    flags: NDArray
    flute: NDArray

    @classmethod
    def from_array(cls, rows: NDArray) -> ToothRecords:
        """Columns of the kernel's record rows (one transposed copy, not one per column)."""
        cols = list(np.ascontiguousarray(rows.T))
        cols[R_FLAGS] = cols[R_FLAGS].astype(np.int64)
        cols[R_FLUTE] = cols[R_FLUTE].astype(np.int64)
        return cls(*cols)

    @classmethod
    def concatenate(cls, parts: list[ToothRecords]) -> ToothRecords:
        """Join records of successive chunks."""
        if not parts:
            return cls.from_array(np.zeros((0, N_REC)))
        names = cls.__dataclass_fields__
        return cls(**{n: np.concatenate([getattr(p, n) for p in parts]) for n in names})

    def __len__(self) -> int:
        return int(self.start.shape[0])


class ToothMonitor:
    """Streaming tooth features and breakage/chipping detection (see the module docstring).

    Parameters
    ----------
    process : ProcessInfo
        Spindle speed and flute count.
    sample_period : float
        [s].
    config : MonitorConfig
    """

    def __init__(self, process: ProcessInfo, sample_period: float, config: MonitorConfig) -> None:
        z, m = int(process.flutes), int(config.bins_per_tooth)
        self.info = process
        self.sample_period = float(sample_period)
        self.config = config
        par = np.zeros(N_PAR)
        par[P_BIN_RATE] = sample_period * process.tooth_pass_frequency * m
        if par[P_BIN_RATE] >= 1.0:
            raise ValueError(
                f"{m} bins per tooth at {process.tooth_pass_frequency:g} Hz tooth pass need"
                f" a sample rate above {process.tooth_pass_frequency * m:g} Hz"
            )
        par[P_Z] = z
        par[P_M] = m
        par[P_A_T] = 1.0 / config.template_teeth
        par[P_A_P] = 1.0 / config.baseline_revolutions
        par[P_A_N] = 1.0 / config.noise_teeth
        par[P_WARM] = config.warmup_revolutions * z
        par[P_ENG] = config.engaged_noise
        par[P_STEADY] = config.steady_feed
        par[P_KB] = config.breakage_sigma
        par[P_BETA] = config.breakage_drop
        par[P_KAPPA] = config.chipping_reference
        par[P_H] = config.chipping_threshold
        par[P_LATCH] = config.latch_revolutions * z
        tooth = 1.0 / (sample_period * process.tooth_pass_frequency)
        par[P_TOOTH] = tooth
        par[P_REV] = tooth * z
        par[P_A_D] = 1.0 / (config.breakage_memory * tooth * z) * BREAKAGE_DECIMATION
        par[P_DECIM] = BREAKAGE_DECIMATION
        par[P_LOAD] = config.steady_load
        par[P_BLOAD] = config.breakage_load
        self._par = par
        self._samples_per_tooth = tooth
        self._ring_len = int(tooth) + 8
        self._dec_len = int(tooth * (REFERENCE_REVOLUTIONS * z + 2) / BREAKAGE_DECIMATION) + 8
        self.reset()

    def reset(self) -> None:
        """Forget everything learned: the next sample starts a new cut."""
        z, m = int(self._par[P_Z]), int(self._par[P_M])
        self._s = np.zeros(N_STATE)
        self._s[S_BIN] = -1.0
        self._s[S_D_T] = math.nan
        self._s[S_LOAD] = math.inf
        self._s[S_LOAD_LONG] = math.inf
        self._s[S_PTR] = -1.0
        self._s[S_DPTR] = -1.0
        self._wave = np.zeros((z + 2, m))
        self._flute = np.zeros((z, N_FLUTE))
        self._flute[:, F_Z1] = math.nan
        self._flute[:, F_R2] = math.nan
        self._history = np.zeros(LOAD_REVOLUTIONS + LONG_LOAD_REVOLUTIONS)
        self._run_ring = np.zeros(self._ring_len)
        self._q_ring = np.zeros(self._dec_len)
        self._e_ring = np.zeros(self._dec_len)
        self._x_ring = np.zeros(self._dec_len)

    def process(
        self, time: NDArray, force: NDArray, valid: NDArray, position: NDArray
    ) -> tuple[ToothRecords, NDArray]:
        """Consume one chunk.

        Parameters
        ----------
        time, force, valid, position : ndarray, shape (n,)
            Estimate time [s], force [N], validity, table position [m].

        Returns
        -------
        (ToothRecords, ndarray)
            The teeth completed in this chunk, and event rows (kernel layout, see
            :mod:`cutforce.monitoring.stream`).
        """
        n = force.shape[0]
        # teeth end at most every tooth period, and a boundary move (at most once per
        # revolution) may end one more early
        teeth = int(n / self._samples_per_tooth) + 2
        cap = teeth + teeth // int(self._par[P_Z]) + 2
        rec = np.empty((cap, N_REC))
        ev = np.empty((2 * cap + 2, N_EV))
        n_rec, n_ev = tooth_kernel(
            time, force, valid, position, self._par, self._s, self._wave, self._flute,
            self._history, self._run_ring, self._q_ring, self._e_ring, self._x_ring, rec, ev,
        )  # fmt: skip
        return ToothRecords.from_array(rec[:n_rec]), ev[:n_ev].copy()
