r"""Chatter: vibration that is not periodic with the spindle (numba front end, streaming).

Comb
----
A stable cut repeats every revolution, so ``c(t) = F(t) − F(t − T_rev)`` (``T_rev = 60/n``,
linear interpolation between samples) removes the spindle frequency and all its harmonics —
tooth pass, runout and the forced tool vibration with them. What is left is the estimator's
noise and, when the cut chatters, the regenerative vibration near the tool mode, at a
frequency that is no spindle harmonic. But a cut whose load changes from one revolution to
the next — an entry, an exit, a depth or feed step — leaks through ``c`` at its harmonics:
over an entry ``c`` is the load's growth per revolution times the tooth-pass waveform. The
decisions therefore run on the double comb ``c₂(t) = c(t) − c(t − T_rev) = F(t) −
2F(t − T_rev) + F(t − 2T_rev)``, which also cancels a load that changes by the same amount
every revolution (its response ``|1 − e^{−jωT}|² = 4 sin²(πf/f_s)`` squared: deeper
notches at the harmonics, the same mean gain for noise and chatter between them). Both are
band-limited to ``chatter_band`` (2nd-order Butterworth band-pass, SOS) and their mean
squares taken over each hop (``chatter_hop``). On the stage family's low speeds, where the
tooth pass and its first harmonics lie inside the band, the single comb's leak at entries
and exits raised hundreds of chatter alarms an hour (docs/monitoring.md).

Decision
--------
Hops whose energy (double comb) stays below ``chatter_ratio`` times the running stable level
update that level: the first two valid hops set it (the air feed before the cut, or the cut's
start), the next eight that stay below average into it, and later ones move it slowly. A hop above
it is a candidate — from the third valid hop on, so that a cut that chatters from its entry
is not learned as stable (one hop alone is too uncertain a level: the air feed's noise
varies by 4× from hop to hop). The last ``chatter_window`` band-limited samples of both combs
are kept; the double comb's spectrum (Hann window, 4× zero padding, spindle harmonics left
out) must show a peak ``chatter_peak`` times the band's median level — chatter is
narrow-band, noise and transients are not — and the hop's once-per-revolution indicator
(below) must reach ``chatter_opr``: at an entry the growing load leaks through the comb at
the tooth-pass harmonics, and the skirt of that line, just outside its guard band, can pass
the spectral test, but the force still repeats every revolution. Chatter is declared after
``chatter_hops`` consecutive such hops, none with less than :data:`DECAY` of the single
comb's energy of the one before (a ring that dies away is no chatter; the double comb's
copy of a ring a revolution later is up to twice the ring, so it would look like growth);
its time is the start of the first, its frequency the strongest line of the single comb's
spectrum (parabolic interpolation on the log spectrum: the double comb's response would
favour the members of the chatter family that lie halfway between spindle harmonics).

Teach-in
--------
Where the program changes its load (entries, exits, depth and width steps, reversals) the
cut's non-periodic part rings the axis's own modes, and the estimate shows those lines — a
table–workpiece mode above the identified band (family-0-0, 1.6 kHz: estimate 3–5 N against
0.5 N of true force in the band), a closed-loop mode near the first resonance (family-0-4,
190 Hz) — with the chatter energy, the narrow peak and the non-periodicity of chatter,
4–23× the stable level. A first part cannot tell them from chatter. Good parts of the same
program show them at the same places of the path: every part keeps the largest hop energy
of the double comb per path bin (:meth:`ChatterMonitor.profile`, its
:class:`~cutforce.monitoring.envelope.PartSummary`'s ``chatter``), a teach-in keeps the
largest over its good parts, and against a reference a hop is a candidate only if it also
exceeds ``chatter_ratio`` times that taught energy (the larger of its path bin and the
two next to it). Chatter grows to 10²–10⁵ times the stable level within a few hops of its
onset, far beyond what the good parts rang with.

Once per revolution
-------------------
The once-per-revolution indicator ``var(c)/(2·var(F))`` over the hop (unfiltered comb against
the force's own variance: about 0 for a cut that repeats every revolution, about 1 for one
that does not) gates the candidates (``chatter_opr``) and goes with every event, with the
value it had in the last stable hop before.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
import scipy.signal
from numpy.typing import NDArray

from cutforce.monitoring.config import MonitorConfig, ProcessInfo
from cutforce.monitoring.events import MonitorEvent

__all__ = ["BRIDGE", "DECAY", "HARMONIC_GUARD", "ChatterMonitor"]

#: Half-width of the bands around spindle harmonics left out of the chatter peak search, as
#: a fraction of the spindle frequency (at least two bins of the spectrum).
HARMONIC_GUARD = 0.05
#: A candidate hop with less than this fraction of the previous candidate's energy (single
#: comb) ends the run: chatter grows or holds; a ring that halves within a hop (the tool's
#: first contact exciting a stage mode) dies away.
DECAY = 0.5
#: Invalid stretches up to this fraction of a revolution are bridged by the force the two
#: revolutions before predict, ``2F(t − T) − F(t − 2T)`` (the double comb sees no change
#: there), instead of starting the combs over, which needs two revolutions of history: a
#: few milliseconds without friction compensation
#: inside a cut (the table's smoothed speed dipping under the friction map's minimum in a
#: heavy cut at low feed) say nothing about the vibration the comb looks for. Longer gaps
#: start the comb over.
BRIDGE = 0.25

# scalar state
(S_N, S_PTR, S_HOP_N, S_HOP_E, S_HOP_C, S_HOP_F, S_HOP_FF, S_HOP_BAD, S_HOP_T0, S_SETTLE,
 S_BASE, S_BASE_N, S_LAST_BAD, S_SNAP, S_GAP, S_HOP_E1) = range(16)  # fmt: skip
N_STATE = 16
# hop records
H_T0, H_T1, H_ENERGY, H_BASE, H_OPR, H_CAND, H_BAD, H_ENERGY1 = range(8)
N_HOP = 8


@numba.njit(cache=True, error_model="numpy")
def band_pass_step(
    x: float, c: tuple, z: tuple[float, float, float, float]
) -> tuple[float, tuple[float, float, float, float]]:  # fmt: skip
    """One sample through the band-pass's two biquads (direct form II transposed).

    ``c`` = (b00, b01, b02, a01, a02, b10, b11, b12, a11, a12) of the SOS, ``z`` the four
    delays; returns the output and the new delays.
    """
    b00, b01, b02, a01, a02, b10, b11, b12, a11, a12 = c
    z00, z01, z10, z11 = z
    u = b00 * x + z00
    z00 = b01 * x - a01 * u + z01
    z01 = b02 * x - a02 * u
    y = b10 * u + z10
    z10 = b11 * u - a11 * y + z11
    z11 = b12 * u - a12 * y
    return y, (z00, z01, z10, z11)


@numba.njit(cache=True, error_model="numpy")
def chatter_kernel(
    time: NDArray, force: NDArray, valid: NDArray, par: NDArray, s: NDArray,
    ring: NDArray, sos: NDArray, zi: NDArray, snap_ring: NDArray, hops: NDArray,
    snaps: NDArray,
) -> tuple[int, int]:  # fmt: skip
    """Comb, band-pass and hop energies for one chunk; returns (hops, snapshots) written.

    ``par`` = [samples per revolution, hop length, chatter ratio, baseline memory [hops],
    longest bridged gap [samples]].
    """
    lag = par[0]
    hop = int(par[1])
    ratio = par[2]
    a_base = 1.0 / par[3]
    bridge = par[4]
    n_ring = ring.shape[0]
    n_snap = snap_ring.shape[1]
    # the band-pass (order 2: two biquads) and its delays per comb, in locals for the loop
    coef = (sos[0, 0], sos[0, 1], sos[0, 2], sos[0, 4], sos[0, 5],
            sos[1, 0], sos[1, 1], sos[1, 2], sos[1, 4], sos[1, 5])  # fmt: skip
    z2 = (zi[0, 0], zi[0, 1], zi[1, 0], zi[1, 1])  # the double comb's
    z1 = (zi[2, 0], zi[2, 1], zi[3, 0], zi[3, 1])  # the single comb's
    i0 = int(lag)
    frac = lag - i0
    i2 = int(2.0 * lag)
    frac2 = 2.0 * lag - i2
    n_hops = 0
    n_snaps = 0
    # the per-sample work in locals; the state array is read and written per hop
    ptr = int(s[S_PTR])
    n = s[S_N]
    hop_n, hop_e, hop_c, hop_e1 = s[S_HOP_N], s[S_HOP_E], s[S_HOP_C], s[S_HOP_E1]
    hop_f, hop_ff, hop_bad = s[S_HOP_F], s[S_HOP_FF], s[S_HOP_BAD]
    settle, last_bad, gap = s[S_SETTLE], s[S_LAST_BAD], s[S_GAP]
    snap = int(s[S_SNAP])
    for i in range(force.shape[0]):
        f = force[i]
        ok = valid[i]
        a = ptr - i0
        if a < 0:
            a += n_ring
        b = a - 1 if a > 0 else n_ring - 1
        a2 = ptr - i2
        if a2 < 0:
            a2 += n_ring
        b2 = a2 - 1 if a2 > 0 else n_ring - 1
        f1 = (1.0 - frac) * ring[a] + frac * ring[b]  # a revolution ago
        f2 = (1.0 - frac2) * ring[a2] + frac2 * ring[b2]  # two revolutions ago
        if ok:
            gap = 0.0
        else:
            gap += 1.0
            if gap > bridge:
                last_bad = n
            else:  # a short gap is bridged by the cut of the revolutions before: no comb output
                f = 2.0 * f1 - f2
        ring[ptr] = f if gap <= bridge else 0.0
        c = 0.0
        c2 = 0.0
        usable = n - last_bad > 2.0 * lag + 2.0  # this sample and two revolutions ago valid
        if usable:
            c = f - f1
            c2 = c - f1 + f2
        else:
            settle = 2.0 * hop  # the band-pass rings after a gap
        # the same band-pass on both combs: the double comb's energy and spectrum decide,
        # the single comb's give the reported frequency and the ring-decay test
        y, z2 = band_pass_step(c2, coef, z2)
        y1, z1 = band_pass_step(c, coef, z1)
        snap_ring[0, snap] = y
        snap_ring[1, snap] = y1
        snap = snap + 1 if snap + 1 < n_snap else 0
        if hop_n == 0.0:
            s[S_HOP_T0] = time[i]
        hop_n += 1.0
        if usable and settle <= 0.0:
            hop_e += y * y
            hop_e1 += y1 * y1
            hop_c += c * c
            hop_f += f
            hop_ff += f * f
        else:
            hop_bad = 1.0
        if settle > 0.0:
            settle -= 1.0
        n += 1.0
        ptr = ptr + 1 if ptr + 1 < n_ring else 0
        if hop_n >= hop:
            row = hops[n_hops]
            row[H_T0] = s[S_HOP_T0]
            row[H_T1] = time[i]
            row[H_BAD] = hop_bad
            row[H_CAND] = 0.0
            energy = hop_e / hop
            row[H_ENERGY] = energy
            row[H_ENERGY1] = hop_e1 / hop
            mean = hop_f / hop
            var = hop_ff / hop - mean * mean
            row[H_OPR] = (hop_c / hop) / (2.0 * var) if var > 0.0 else math.nan
            if hop_bad == 0.0:
                if s[S_BASE_N] >= 2.0 and energy > ratio * s[S_BASE]:
                    row[H_CAND] = 1.0
                    for q in range(n_snap):  # oldest first
                        k = snap + q
                        k = k if k < n_snap else k - n_snap
                        snaps[n_snaps, 0, q] = snap_ring[0, k]
                        snaps[n_snaps, 1, q] = snap_ring[1, k]
                    n_snaps += 1
                elif s[S_BASE_N] < 10.0:  # the first ten below: their mean
                    s[S_BASE] += (energy - s[S_BASE]) / (s[S_BASE_N] + 1.0)
                    s[S_BASE_N] += 1.0
                else:
                    s[S_BASE] += a_base * (energy - s[S_BASE])
            row[H_BASE] = s[S_BASE]
            n_hops += 1
            hop_n = hop_e = hop_c = hop_f = hop_ff = hop_bad = hop_e1 = 0.0
    s[S_PTR] = ptr
    s[S_N] = n
    s[S_HOP_N], s[S_HOP_E], s[S_HOP_C], s[S_HOP_E1] = hop_n, hop_e, hop_c, hop_e1
    s[S_HOP_F], s[S_HOP_FF], s[S_HOP_BAD] = hop_f, hop_ff, hop_bad
    s[S_SETTLE], s[S_LAST_BAD], s[S_GAP] = settle, last_bad, gap
    s[S_SNAP] = snap
    zi[0, 0], zi[0, 1], zi[1, 0], zi[1, 1] = z2
    zi[2, 0], zi[2, 1], zi[3, 0], zi[3, 1] = z1
    return n_hops, n_snaps


@numba.njit(cache=True, error_model="numpy")
def held_by_teach_in(energy: float, path_bin: int, taught: NDArray, ratio: float) -> bool:
    """Whether a hop's energy is at most ``ratio`` times the taught energy of its path bin.

    ``taught`` per path bin (:meth:`~cutforce.monitoring.envelope.TeachIn.chatter_limit`);
    a bin outside it (or an empty one: a first part) holds nothing.
    """
    return 0 <= path_bin < taught.shape[0] and energy <= ratio * taught[path_bin]


@numba.njit(cache=True, error_model="numpy")
def hop_path_bins(
    time: NDArray, path: NDArray, rows: NDArray, path_bin: float, profile: NDArray,
    taught: NDArray, ratio: float, bins: NDArray, taught_out: NDArray,
) -> None:  # fmt: skip
    """Path bin of each hop's last sample; the part's profile; the hops the teach-in holds.

    ``profile`` (sized for the chunk's last bin) keeps the largest valid hop energy per
    bin; ``taught_out[h]`` is set where hop ``h``'s energy is at most ``ratio`` times the
    taught energy of its bin (``taught`` empty: a first part).
    """
    j = 0
    for h in range(rows.shape[0]):
        t1 = rows[h, H_T1]
        while j + 1 < time.shape[0] and time[j + 1] <= t1:
            j += 1
        # the path only grows (PathTracker), so the caller sized the profile by its last
        # sample; clamped all the same, a path from elsewhere must not write outside it
        b = min(max(math.floor(path[j] / path_bin), 0), profile.shape[0] - 1)
        bins[h] = b
        e = rows[h, H_ENERGY]
        if rows[h, H_BAD] == 0.0 and e > profile[b]:  # NaN never exceeds
            profile[b] = e
        taught_out[h] = held_by_teach_in(e, b, taught, ratio)


@functools.lru_cache(maxsize=16)
def _band_pass(low: float, high: float, fs: float) -> NDArray:
    """2nd-order Butterworth band-pass as SOS (cached, read-only)."""
    sos = scipy.signal.butter(2, [low, high], "bandpass", output="sos", fs=fs)
    sos.setflags(write=False)
    return sos


def _spectrum(
    snapshot: NDArray, sample_period: float, band: tuple[float, float], spindle: float
) -> tuple[NDArray, NDArray, NDArray]:
    """Power spectrum of a snapshot, its frequencies, and the bins searched for chatter.

    Bins within ``HARMONIC_GUARD`` of a spindle harmonic are left out: chatter is never
    there, and what leaks through the comb while the load changes is.
    """
    n = snapshot.size
    spec = np.abs(np.fft.rfft(snapshot * np.hanning(n), 4 * n)) ** 2
    freq = np.fft.rfftfreq(4 * n, sample_period)
    guard = max(HARMONIC_GUARD * spindle, 2.0 / (n * sample_period))
    off = np.abs(freq - spindle * np.round(freq / spindle)) > min(guard, 0.25 * spindle)
    return spec, freq, np.flatnonzero((freq >= band[0]) & (freq <= band[1]) & off)


def _peak(
    snapshots: NDArray, sample_period: float, band: tuple[float, float], spindle: float
) -> tuple[float, float]:
    """Return the chatter frequency [Hz] and the peak-to-median ratio of a hop's snapshots.

    ``snapshots[0]`` is the double comb's output, whose spectrum must show the narrow peak
    (what an entry or exit leaks next to the harmonics it cancels as well);
    ``snapshots[1]`` the single comb's, whose strongest line is the reported frequency
    (parabolic interpolation on the log spectrum): the double comb's response,
    ``16 sin⁴(πf/f_s)``, would favour the members of the chatter family ``f_c + k·f_tp``
    that lie halfway between spindle harmonics.
    """
    spec, _, inside = _spectrum(snapshots[0], sample_period, band, spindle)
    band_spec = spec[inside]
    median = float(np.median(band_spec))
    ratio = float(np.max(band_spec) / median) if median > 0 else math.inf
    spec, freq, inside = _spectrum(snapshots[1], sample_period, band, spindle)
    i = inside[int(np.argmax(spec[inside]))]
    f = freq[i]
    if 0 < i < spec.size - 1 and spec[i - 1] > 0 and spec[i + 1] > 0:
        lo, mid, hi = np.log(spec[i - 1 : i + 2])
        den = lo - 2 * mid + hi
        if den < 0:
            f += 0.5 * (lo - hi) / den * (freq[1] - freq[0])
    return float(f), ratio


class ChatterMonitor:
    """Streaming chatter detection (see the module docstring).

    Parameters
    ----------
    process : ProcessInfo
    sample_period : float
        [s].
    config : MonitorConfig
    taught : ndarray, optional
        Per path bin (``config.path_bin``), the largest hop energy [N²] a teach-in's good
        parts showed (:meth:`~cutforce.monitoring.envelope.TeachIn.chatter_limit`: with
        the neighbouring bins'); a hop must exceed ``chatter_ratio`` times it too. None: a
        first part.
    """

    def __init__(
        self, process: ProcessInfo, sample_period: float, config: MonitorConfig,
        taught: NDArray | None = None,
    ) -> None:  # fmt: skip
        lo, hi = config.chatter_band
        nyquist = 0.5 / sample_period
        if hi >= nyquist:
            raise ValueError(f"chatter_band upper edge {hi:g} Hz must lie below {nyquist:g} Hz")
        self.info = process
        self.sample_period = float(sample_period)
        self.config = config
        lag = 1.0 / (process.spindle_frequency * sample_period)
        self._hop = max(1, round(config.chatter_hop / sample_period))
        self._par = np.array([lag, self._hop, config.chatter_ratio, 50.0, BRIDGE * lag])
        self._ring_len = int(2.0 * lag) + 4
        self._sos = _band_pass(lo, hi, 1.0 / sample_period)
        assert self._sos.shape == (2, 6)  # the kernel holds two biquads in locals
        self._taught = np.zeros(0) if taught is None else np.asarray(taught, dtype=np.float64)
        self.reset()

    def reset(self) -> None:
        """Forget all history."""
        self._s = np.zeros(N_STATE)
        self._s[S_LAST_BAD] = -1.0  # as if the sample before the first had been invalid
        self._ring = np.zeros(self._ring_len)
        self._zi = np.zeros((2 * self._sos.shape[0], 2))  # the double comb's, the single's
        self._snap = np.zeros((2, self.config.chatter_window))
        self._run = 0
        self._run_start = math.nan
        self._in_chatter = False
        self._quiet_opr = math.nan
        self._hops = 0
        self._last_pass = -2
        self._run_energy = 0.0
        self._profile = np.zeros(0)  # grown by doubling; the first _bins bins are used
        self._bins = 0

    def profile(self) -> NDArray:
        """Largest hop energy [N²] of the double comb per path bin so far (0: no valid hop)."""
        return self._profile[: self._bins].copy()

    def process(
        self, time: NDArray, force: NDArray, valid: NDArray, path: NDArray | None = None
    ) -> list[tuple[MonitorEvent, float]]:
        """Consume one chunk; return the chatter events (and the time their hop ended).

        Parameters
        ----------
        time, force, valid : ndarray, shape (n,)
        path : ndarray, shape (n,), optional
            Path coordinate [m] (:class:`~cutforce.monitoring.path.PathTracker`) of each
            sample: the hops' energies go to :meth:`profile` by the path bin of their last
            sample, and a taught energy is looked up there. Without it, neither.

        Returns
        -------
        list of (MonitorEvent, float)
            Events with ``detected_at`` still on the estimate's clock (the caller adds the
            estimator delay), and the end time of the deciding hop.
        """
        n = force.shape[0]
        cap = n // self._hop + 2
        hops = np.empty((cap, N_HOP))
        snaps = np.empty((cap, 2, self.config.chatter_window))
        n_hops, _ = chatter_kernel(
            time, force, valid, self._par, self._s, self._ring, self._sos, self._zi,
            self._snap, hops, snaps,
        )  # fmt: skip
        out: list[tuple[MonitorEvent, float]] = []
        rows = hops[:n_hops]
        cfg = self.config
        quiet = np.flatnonzero((rows[:, H_CAND] == 0) & (rows[:, H_BAD] == 0)
                               & np.isfinite(rows[:, H_OPR]))  # fmt: skip
        candidates = np.flatnonzero(rows[:, H_CAND] > 0)
        bins = None
        taught_out = np.zeros(n_hops, dtype=np.bool_)  # at or below the taught ring
        if path is not None and n_hops:
            bins = np.empty(n_hops, dtype=np.int64)
            need = max(math.floor(path[-1] / cfg.path_bin) + 1, 1)  # the path only grows
            if need > self._profile.size:
                grown = np.zeros(max(need, 2 * self._profile.size))
                grown[: self._profile.size] = self._profile
                self._profile = grown
            hop_path_bins(time, path, rows, cfg.path_bin, self._profile, self._taught,
                          cfg.chatter_ratio, bins, taught_out)  # fmt: skip
            self._bins = max(self._bins, int(bins[-1]) + 1)
        # only candidate hops need a look; any other hop ends a run (hop numbers are global,
        # so that runs carry over chunk boundaries exactly)
        for k_snap, h in enumerate(candidates.tolist()):
            g = self._hops + h
            if g != self._last_pass + 1:
                self._run = 0
                self._in_chatter = False
            before = quiet[quiet < h]
            if before.size:
                self._quiet_opr = float(rows[before[-1], H_OPR])
            row = rows[h]
            freq, peak = math.nan, 0.0  # no closer look where the good parts rang as much
            if not taught_out[h]:
                freq, peak = _peak(snaps[k_snap], self.sample_period, cfg.chatter_band,
                                   self.info.spindle_frequency)  # fmt: skip
            if peak < cfg.chatter_peak or not row[H_OPR] >= cfg.chatter_opr:
                self._run = 0
                self._in_chatter = False
                self._last_pass = -2
                continue
            if self._run > 0 and row[H_ENERGY1] < DECAY * self._run_energy:
                self._run = 0  # a ring that dies away (an impact), not a vibration that grows
                self._in_chatter = False
            self._run_energy = float(row[H_ENERGY1])
            self._last_pass = g
            if self._run == 0:
                self._run_start = float(row[H_T0])
            self._run += 1
            if self._run >= cfg.chatter_hops and not self._in_chatter:
                self._in_chatter = True
                ratio = float(row[H_ENERGY] / row[H_BASE]) if row[H_BASE] > 0 else math.inf
                data = {
                    "frequency": freq,
                    "peak_ratio": peak,
                    "once_per_revolution": float(row[H_OPR]),
                    "once_per_revolution_stable": self._quiet_opr,
                    "energy": float(row[H_ENERGY]),
                    "unit": "energy ratio",
                }
                if bins is not None:  # where along the path: the deciding hop's bin
                    data["path_bin"] = int(bins[h])
                event = MonitorEvent(
                    time=self._run_start,
                    kind="chatter",
                    severity="alarm",
                    value=ratio,
                    threshold=cfg.chatter_ratio,
                    detail=(
                        f"chatter at {freq:.0f} Hz: non-periodic band energy {ratio:.1f}x the"
                        f" stable level, spectral peak {peak:.0f}x the band median"
                    ),
                    detected_at=float(row[H_T1]),
                    data=data,
                )
                out.append((event, float(row[H_T1])))
        if quiet.size:
            self._quiet_opr = float(rows[quiet[-1], H_OPR])
        self._hops += n_hops
        return out

