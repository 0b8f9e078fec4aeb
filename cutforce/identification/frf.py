"""Frequency responses of a swept-sine trace: H1 estimates, coherence, usable band.

From the three logged signals (paper Section 5.2)::

    F_m[k] = K_t·I[k] / R                                  motor thrust command [N]
    a_t[k] = (x_t[k] − 2 x_t[k−1] + x_t[k−2]) / T²           table acceleration [m/s²]
    R·α_m[k] = R·(θ_m[k] − 2 θ_m[k−1] + θ_m[k−2]) / T²       motor side, at the table [m/s²]

and Welch-averaged spectra (Hann window, 50 % overlap, mean removed per segment)::

    H1 = S_{F y} / S_{F F},      γ² = |S_{F y}|² / (S_{F F} S_{y y})

The H1 estimate is unbiased by noise on the positions (encoder quantization, torque
ripple). Friction is not noise: it is a deterministic function of the motion, so it keeps
γ² high and shows in the FRF as extra damping (see :mod:`.fit`).

Usable band
-----------
Coherence falls where the excitation is weak compared with the noise of the differenced
positions (beyond the sweep's range, deep antiresonances). The band is where the coherence
of *both* responses, median-smoothed over five bins, is at least ``coherence_threshold``
(default 0.9: the log-magnitude scatter of one bin is then ``sqrt((1−γ²)/(2 n γ²))`` ≈ 0.24
/ sqrt(n) for n averages, a few per cent at worst): the widest such frequency range on a log
scale, where runs separated by gaps of less than 15 % in frequency (a narrow antiresonance
dip) count as one. Bins inside the band keep their coherence, which weights them in the
fit. The band ends at a tenth of the sample rate at most (``max_frequency``): the fitted
model neglects aliasing (:mod:`.response`), and a noise-free simulation would otherwise
count every bin up to Nyquist as usable.

Encoder skew
------------
Below the first antiresonance the axis moves as one body: the table's acceleration is the
motor's, referred through the lead, up to a compliance that changes the magnitude but
hardly the phase (a spring with 1–5 % damping at a third of its antiresonance shifts it by
well under a degree). The phase of ``table / motor`` there is ``−ω (T_b − T_a)``: the delay
of the linear encoder behind the motor encoder, measured without any model of the
mechanics or the current loop (:func:`encoder_skew`). The fit of the whole band can miss
it: a structure that misrepresents a mode near the top of the band (a torsion mode, a nut
mode just above it) shifts the phase of the table response there, and the fit buys it back
with a table dead time hundreds of µs off. Where the two disagree, the fits hold the
measured skew (:func:`~.select.select_model`).

Segments overlap by 50 % or slightly more, chosen so that they tile the trace to its last
sample (Welch would drop up to half a segment at the end: the top of the sweep).

Segment length
--------------
Welch smooths the response over the window's main lobe (±2 bins for Hann), which flattens
sharp resonance peaks: the relative error at a peak of half-power width B is about
(2Δf/B)². The default segment gives Δf ≈ 1.2 Hz (the power of two nearest ``fs``/1.2 Hz,
16384 samples at 20 kHz), well below the 15–20 Hz half-power width of a ball-screw mode
with 2–3 % damping, and at most a quarter of the trace so that at least seven segments
are averaged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.ndimage
import scipy.signal

from cutforce.machine import Machine
from cutforce.trace import Trace

__all__ = [
    "DEFAULT_COHERENCE_THRESHOLD",
    "DEFAULT_RESOLUTION",
    "FRF",
    "EncoderSkew",
    "encoder_skew",
    "estimate_frf",
    "usable_band",
]

#: Minimum (smoothed) coherence of both responses inside the usable band.
DEFAULT_COHERENCE_THRESHOLD = 0.9
#: Default upper limit of the usable band, as a fraction of the sample rate.
MAX_FREQUENCY_FRACTION = 0.1
#: Target frequency resolution of the Welch segments [Hz].
DEFAULT_RESOLUTION = 1.2
#: Coarsest resolution [Hz] the default segments may give: the peak of a mode of 15 Hz
#: half-power width is then flattened by about (2·5/15)² ≈ 44 %; a shorter sweep (a
#: truncated export) is refused. An explicit ``segment_length`` is taken as given.
MAX_RESOLUTION = 5.0
_SMOOTH_BINS = 5
#: Top of the encoder-skew band, as a fraction of the first antiresonance; with fewer than
#: SKEW_MIN_BINS bins below it the band reaches SKEW_WIDE_FRACTION of it.
SKEW_FRACTION = 0.3
SKEW_WIDE_FRACTION = 0.5
SKEW_MIN_BINS = 8
_GAP_RATIO = 1.15


@dataclass(frozen=True)
class FRF:
    """Measured acceleration responses per motor thrust command.

    Parameters
    ----------
    frequency : ndarray, shape (nf,)
        Welch bin frequencies [Hz] from the first bin above 0 Hz to Nyquist.
    table : ndarray of complex, shape (nf,)
        H1 estimate of a_t / F_m [1/kg].
    motor : ndarray of complex, shape (nf,)
        H1 estimate of R·α_m / F_m [1/kg].
    table_coherence, motor_coherence : ndarray, shape (nf,)
        Magnitude-squared coherence of each response with F_m, 0..1.
    band : tuple of float
        Usable band ``(f_low, f_high)`` [Hz].
    sample_period : float
        Sample period of the trace [s].
    segment_length : int
        Welch segment length [samples].
    n_segments : int
        Number of averaged segments.
    coherence_threshold : float
        Threshold the band was chosen with.
    source : str
        The trace's file, if known.
    skew : EncoderSkew, optional
        The linear encoder's delay behind the motor encoder, measured below the first
        antiresonance (:func:`encoder_skew`); when it is ``held``, every fit of these
        responses holds ``T_b − T_a`` to it (:class:`~.problem.FitProblem`).
    """

    frequency: np.ndarray
    table: np.ndarray
    motor: np.ndarray
    table_coherence: np.ndarray
    motor_coherence: np.ndarray
    band: tuple[float, float]
    sample_period: float
    segment_length: int
    n_segments: int
    coherence_threshold: float
    source: str = ""
    skew: EncoderSkew | None = None

    def __len__(self) -> int:
        return int(self.frequency.shape[0])

    @property
    def resolution(self) -> float:
        """Bin spacing [Hz]."""
        return 1.0 / (self.segment_length * self.sample_period)

    @property
    def in_band(self) -> np.ndarray:
        """Boolean mask of the bins inside the usable band."""
        return (self.frequency >= self.band[0]) & (self.frequency <= self.band[1])

    @property
    def coherence(self) -> np.ndarray:
        """The smaller of the two coherences per bin."""
        return np.minimum(self.table_coherence, self.motor_coherence)


@dataclass(frozen=True)
class EncoderSkew:
    """Delay of the linear encoder behind the motor encoder, ``T_b − T_a`` [s].

    Parameters
    ----------
    value : float
        [s]; negative when the linear encoder is read earlier.
    sigma : float
        One standard deviation [s]: the phase fit's own, how much the value moves when the
        band reaches :data:`SKEW_WIDE_FRACTION` of the antiresonance (what the compliance
        adds), and a quarter sample period, in quadrature.
    band : (float, float)
        The bins it was measured on [Hz].
    n_bins : int
    free : float
        ``T_b − T_a`` of the model chosen with both dead times free [s] (NaN until a
        selection has compared them, :func:`~.select.select_model`).
    held : bool
        Whether the fits hold ``T_b − T_a`` to :attr:`value` (:class:`~.problem.FitProblem`).
    """

    value: float
    sigma: float
    band: tuple[float, float]
    n_bins: int
    free: float = math.nan
    held: bool = False


def _phase_delay(frf: FRF, top: float) -> tuple[float, float, int]:
    """Weighted least-squares delay of table/motor on the band's bins below ``top``.

    Returns the delay [s], its standard error [s] and the number of bins.
    """
    sel = frf.in_band & (frf.frequency < top)
    n = int(np.count_nonzero(sel))
    if n < 2:
        return math.nan, math.nan, n
    omega = 2.0 * math.pi * frf.frequency[sel]
    phase = np.unwrap(np.angle(frf.table[sel] / frf.motor[sel]))
    w = frf.coherence[sel]
    delay = -float(np.sum(w * omega * phase) / np.sum(w * omega**2))
    variance = float(np.sum(w * (phase + omega * delay) ** 2)) / (n - 1)
    return delay, math.sqrt(variance / float(np.sum(w * omega**2))), n


def encoder_skew(frf: FRF, first_antiresonance: float) -> EncoderSkew | None:
    """Measure ``T_b − T_a`` from the phase of ``table / motor`` below the first mode.

    See the module docstring ("Encoder skew"): the bins below :data:`SKEW_FRACTION` of
    the antiresonance, or below :data:`SKEW_WIDE_FRACTION` of it when those are fewer
    than :data:`SKEW_MIN_BINS`.

    Parameters
    ----------
    frf : FRF
        Measured responses (their band).
    first_antiresonance : float
        Lowest antiresonance of R·α_m/F_m [Hz].

    Returns
    -------
    EncoderSkew or None
        None when fewer than 5 bins lie below :data:`SKEW_WIDE_FRACTION` of the
        antiresonance.
    """
    narrow = _phase_delay(frf, SKEW_FRACTION * first_antiresonance)
    wide = _phase_delay(frf, SKEW_WIDE_FRACTION * first_antiresonance)
    (delay, sigma, n), top = narrow, SKEW_FRACTION * first_antiresonance
    if n < SKEW_MIN_BINS:
        (delay, sigma, n), top = wide, SKEW_WIDE_FRACTION * first_antiresonance
    if n < 5 or not math.isfinite(delay):
        return None
    spread = wide[0] - narrow[0] if narrow[2] >= 2 else 0.0
    total = math.sqrt(sigma**2 + spread**2 + (0.25 * frf.sample_period) ** 2)
    return EncoderSkew(delay, total, (float(frf.band[0]), float(top)), n)


def _default_segment(n: int, sample_period: float) -> int:
    target = 1.0 / (DEFAULT_RESOLUTION * sample_period)
    nper = 1 << max(4, round(math.log2(target)))
    while nper > n // 4 and nper > 16:
        nper //= 2
    return nper


def _tiling(n: int, nper: int) -> tuple[int, int, int]:
    """Segment step (overlap 50 % or a little more) whose segments end at the last sample.

    Welch drops the samples after the last whole segment; at 50 % overlap that can be up
    to half a segment — the end of a sweep, its highest frequencies. A step a little
    shorter than ``nper/2`` that divides the span leaves at most a few samples, which are
    dropped equally from both ends (a sweep starts and ends at rest).

    Returns
    -------
    start, stop, step : int
    """
    if n <= nper:
        return 0, n, max(nper // 2, 1)
    best = min(range(nper // 2, max(nper // 2 - nper // 8, 1) - 1, -1),
               key=lambda st: ((n - nper) % st, -st))
    rest = (n - nper) % best
    return rest // 2, n - (rest - rest // 2), best


def usable_band(
    frequency: np.ndarray,
    coherence: np.ndarray,
    threshold: float = DEFAULT_COHERENCE_THRESHOLD,
) -> tuple[float, float]:
    """Choose the usable band from a coherence curve (see the module docstring).

    Parameters
    ----------
    frequency : ndarray, shape (nf,)
        Ascending frequencies > 0 [Hz].
    coherence : ndarray, shape (nf,)
        Coherence per bin (for two responses, the smaller one).
    threshold : float
        Minimum smoothed coherence, in (0, 1).

    Returns
    -------
    tuple of float
        ``(f_low, f_high)`` [Hz].

    Raises
    ------
    ValueError
        If no bin reaches the threshold.
    """
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"coherence_threshold must lie in (0, 1), got {threshold!r}")
    smooth = scipy.ndimage.median_filter(
        np.nan_to_num(coherence, nan=0.0), size=_SMOOTH_BINS, mode="nearest"
    )
    good = smooth >= threshold
    if not np.any(good):
        raise ValueError(
            f"no frequency reaches coherence {threshold:g} (best {np.nanmax(coherence):.3g}):"
            " the trace does not look like a sweep of this axis"
        )
    edges = np.flatnonzero(np.diff(np.r_[0, good.astype(np.int8), 0]))
    runs = [[frequency[a], frequency[b - 1]] for a, b in zip(edges[::2], edges[1::2], strict=True)]
    merged = [runs[0]]
    for lo, hi in runs[1:]:
        if lo / merged[-1][1] < _GAP_RATIO:
            merged[-1][1] = hi
        else:
            merged.append([lo, hi])
    best = max(merged, key=lambda r: math.log(r[1] / r[0]))
    return float(best[0]), float(best[1])


def estimate_frf(
    trace: Trace,
    machine: Machine,
    *,
    segment_length: int | None = None,
    coherence_threshold: float = DEFAULT_COHERENCE_THRESHOLD,
    max_frequency: float | None = None,
) -> FRF:
    """Estimate a_t/F_m and R·α_m/F_m of a swept-sine trace (H1, Welch, coherence).

    Parameters
    ----------
    trace : Trace
        The sweep: current command, motor angle, table position (``force_true`` is not
        read).
    machine : Machine
        Catalog data: torque constant and screw lead for F_m = K_t·I/R; a
        ``[signals] sample_period`` must agree with the trace's.
    segment_length : int, optional
        Welch segment length [samples]; default: see the module docstring.
    coherence_threshold : float
        Minimum coherence of the usable band.
    max_frequency : float, optional
        Upper limit of the usable band [Hz]; default a tenth of the sample rate, up to
        which the model of the logging chain (:mod:`.response`) neglects aliasing safely.

    Returns
    -------
    FRF

    Raises
    ------
    ValueError
        If the trace is too short (fewer than 256 samples, or with the default segments
        a resolution coarser than :data:`MAX_RESOLUTION`), not finite, or has no band of
        sufficient coherence.
    """
    machine.check_sample_period(trace.sample_period, "sweep")
    n = len(trace)
    if n < 256:
        raise ValueError(f"sweep has {n} samples; at least 256 are needed for an FRF")
    for name in ("current", "motor_angle", "table_position"):
        if not np.all(np.isfinite(getattr(trace, name))):
            raise ValueError(f"sweep channel {name!r} holds NaN or infinite values")
    dt = trace.sample_period
    fs = 1.0 / dt
    r = machine.R
    thrust = machine.torque_constant * trace.current[2:] / r  # F_m = K_t I / R
    table_acc = np.diff(trace.table_position, 2) / dt**2  # backward second difference
    motor_acc = r * np.diff(trace.motor_angle, 2) / dt**2
    nper = _default_segment(n - 2, dt) if segment_length is None else int(segment_length)
    if segment_length is None and 1.0 / (nper * dt) > MAX_RESOLUTION:
        need = 4.0 * (1 << math.ceil(math.log2(1.0 / (MAX_RESOLUTION * dt)))) * dt
        raise ValueError(
            f"{trace.meta.source or 'sweep'}: {n * dt:.3g} s of sweep give segments of"
            f" {nper} samples (at most a quarter of it) and a resolution of"
            f" {1.0 / (nper * dt):.3g} Hz, too coarse for the axis's resonances (half-power"
            f" widths of 15–20 Hz): a sweep of"
            f" at least {need:.2g} s is needed ({MAX_RESOLUTION:g} Hz; the default"
            f" {DEFAULT_RESOLUTION:g} Hz takes about {4.0 / DEFAULT_RESOLUTION:.2g} s)"
        )
    if not 16 <= nper <= n - 2:
        raise ValueError(f"segment_length must lie in [16, {n - 2}], got {segment_length!r}")
    start, stop, step = _tiling(n - 2, nper)
    thrust, table_acc, motor_acc = (a[start:stop] for a in (thrust, table_acc, motor_acc))
    welch = {"fs": fs, "nperseg": nper, "noverlap": nper - step, "window": "hann"}
    f, s_ff = scipy.signal.welch(thrust, **welch)
    _, s_ft = scipy.signal.csd(thrust, table_acc, **welch)
    _, s_fm = scipy.signal.csd(thrust, motor_acc, **welch)
    _, s_tt = scipy.signal.welch(table_acc, **welch)
    _, s_mm = scipy.signal.welch(motor_acc, **welch)
    keep = slice(1, None)  # drop 0 Hz
    f, s_ff, s_ft, s_fm, s_tt, s_mm = (a[keep] for a in (f, s_ff, s_ft, s_fm, s_tt, s_mm))
    with np.errstate(divide="ignore", invalid="ignore"):
        table = s_ft / s_ff
        motor = s_fm / s_ff
        coh_t = np.clip(np.abs(s_ft) ** 2 / (s_ff * s_tt), 0.0, 1.0)
        coh_m = np.clip(np.abs(s_fm) ** 2 / (s_ff * s_mm), 0.0, 1.0)
    coh_t = np.nan_to_num(coh_t, nan=0.0)
    coh_m = np.nan_to_num(coh_m, nan=0.0)
    f_max = MAX_FREQUENCY_FRACTION * fs if max_frequency is None else float(max_frequency)
    if not f_max > f[0]:
        raise ValueError(f"max_frequency must exceed {f[0]:g} Hz, got {max_frequency!r}")
    below = f <= f_max
    band = usable_band(f[below], np.minimum(coh_t, coh_m)[below], coherence_threshold)
    n_segments = 1 + (stop - start - nper) // step
    return FRF(
        frequency=f,
        table=table,
        motor=motor,
        table_coherence=coh_t,
        motor_coherence=coh_m,
        band=band,
        sample_period=dt,
        segment_length=nper,
        n_segments=n_segments,
        coherence_threshold=float(coherence_threshold),
        source=trace.meta.source or "",
    )
