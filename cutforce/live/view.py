"""What the page draws, computed from the last seconds of the estimate: :class:`LiveView`.

The view keeps the last :data:`HISTORY` seconds of the estimated force in a ring buffer, on a
*display* time axis: the estimate's time stamps, moved only when the source's clock jumps
back or far ahead at a restart, so that the plot scrolls on. From it, per request:

* the **envelope**: the minimum and maximum of the force in each pixel column of the chosen
  window (0.1–10 s) and the share of valid samples there, so that no peak is lost however
  many samples fall into one pixel; columns sit on multiples of the column width, so the
  trace does not shimmer as it scrolls;
* the **spectrum**: the amplitude spectrum [N] of the last :data:`SPECTRUM_SAMPLES` samples
  (Hann window), with the tooth-pass frequency and its harmonics;
* the **per-tooth peaks**: the largest valid force in each tooth period (60 / (n z) s,
  counted from time 0 of the source's clock) of the last :data:`TOOTH_REVOLUTIONS`
  revolutions, with the flute each belongs to.

The estimate at 20 kHz carries the encoders' quantization noise up to the observer's 2 kHz
low-pass, far above the tooth-pass harmonics, so the plot can show it *smoothed* as well: a
causal Butterworth low-pass of order :data:`DISPLAY_ORDER` at :func:`display_cutoff` (two
tooth-pass harmonics kept, at least 400 Hz: the paper's comparison bandwidth). The
envelope of either is sent on request; the per-tooth peaks are those of the smoothed force
(peaks of noise say nothing about a tooth), the spectrum is of the estimate itself.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import scipy.signal

__all__ = [
    "DISPLAY_ORDER",
    "HISTORY",
    "SPECTRUM_SAMPLES",
    "TOOTH_REVOLUTIONS",
    "WINDOW_RANGE",
    "Envelope",
    "LiveView",
    "Spectrum",
    "ToothPeaks",
    "display_cutoff",
]

HISTORY = 10.0
"""Seconds of estimate kept for the plot (the longest window)."""
WINDOW_RANGE = (0.1, 10.0)
"""Shortest and longest plot window [s]."""
SPECTRUM_SAMPLES = 8192
"""Samples of the spectrum (0.41 s at 20 kHz: 2.4 Hz resolution)."""
TOOTH_REVOLUTIONS = 8
"""Revolutions of per-tooth peaks shown."""
MAX_JUMP = HISTORY
"""A restart whose clock moves on by at most this much [s] keeps the display time."""
DISPLAY_ORDER = 4
"""Order of the display low-pass."""


def display_cutoff(spindle_speed: float, flutes: int, sample_period: float) -> float:
    """Cutoff [Hz] of the display low-pass: 2.5 tooth-pass harmonics, >= 400 Hz, < 0.4 fs."""
    tooth_pass = spindle_speed * flutes / 60.0
    return min(max(2.5 * tooth_pass, 400.0), 0.4 / sample_period)


@dataclass(frozen=True)
class Envelope:
    """Min/max of the force per pixel column.

    Parameters
    ----------
    start, end : float
        Display time of the left and right edge [s].
    minimum, maximum : ndarray of float32, shape (width,)
        [N]; NaN where a column has no sample.
    valid : ndarray of float32, shape (width,)
        Share of valid samples in each column (NaN where empty).
    """

    start: float
    end: float
    minimum: np.ndarray
    maximum: np.ndarray
    valid: np.ndarray


@dataclass(frozen=True)
class Spectrum:
    """Amplitude spectrum of the latest samples.

    Parameters
    ----------
    frequency_step : float
        Bin spacing [Hz] (bin k is at k·step).
    amplitude : ndarray of float32
        [N], from 0 Hz up.
    harmonics : ndarray of float
        Tooth-pass harmonics in range [Hz].
    spindle : float
        Spindle frequency [Hz].
    samples : int
        Samples used.
    """

    frequency_step: float
    amplitude: np.ndarray
    harmonics: np.ndarray
    spindle: float
    samples: int


@dataclass(frozen=True)
class ToothPeaks:
    """Peak force per tooth period of the last revolutions (oldest first).

    Parameters
    ----------
    peak : ndarray of float32
        [N]; NaN where a tooth period had no valid sample.
    flute : ndarray of int
        Flute index 0..z-1 of each.
    tooth : ndarray of int
        Tooth number: tooth periods on the source's clock, or the count of the monitors'
        teeth when they give them (:meth:`LiveView.add_teeth`).
    """

    peak: np.ndarray
    flute: np.ndarray
    tooth: np.ndarray


class _Ring:
    """The last ``capacity`` samples, contiguous (a doubled buffer, shifted when full)."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.time = np.empty(2 * capacity)
        self.force = np.empty(2 * capacity, dtype=np.float32)
        self.smooth = np.empty(2 * capacity, dtype=np.float32)
        self.valid = np.empty(2 * capacity, dtype=bool)
        self.start = self.stop = 0

    def append(self, *columns: np.ndarray) -> None:
        """Append time, force, smoothed force and validity."""
        arrays = (self.time, self.force, self.smooth, self.valid)
        n = columns[0].shape[0]
        if n >= self.capacity:
            columns = tuple(c[-self.capacity:] for c in columns)
            n = self.capacity
            self.start = self.stop = 0
        if self.stop + n > 2 * self.capacity:
            keep = self.capacity - n
            for a in arrays:
                a[:keep] = a[self.stop - keep:self.stop]
            self.start, self.stop = 0, keep
        end = self.stop + n
        for a, c in zip(arrays, columns, strict=True):
            a[self.stop:end] = c
        self.stop = end
        self.start = max(self.start, self.stop - self.capacity)

    def __len__(self) -> int:
        return self.stop - self.start

    def views(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        s = slice(self.start, self.stop)
        return self.time[s], self.force[s], self.smooth[s], self.valid[s]


class LiveView:
    """The page's data, kept from the estimate as it comes (see the module docstring).

    Parameters
    ----------
    sample_period : float
        [s].
    spindle_speed : float
        [min⁻¹].
    flutes : int
        Flutes of the tool.
    """

    def __init__(self, sample_period: float, spindle_speed: float, flutes: int) -> None:
        if not (sample_period > 0 and spindle_speed > 0 and flutes >= 1):
            raise ValueError(f"need sample_period > 0, spindle_speed > 0, flutes >= 1, got"
                             f" {sample_period!r}, {spindle_speed!r}, {flutes!r}")
        self.sample_period = float(sample_period)
        self.spindle_speed = float(spindle_speed)
        self.flutes = int(flutes)
        self.tooth_period = 60.0 / (self.spindle_speed * self.flutes)
        self.cutoff = display_cutoff(self.spindle_speed, self.flutes, self.sample_period)
        self._sos = scipy.signal.butter(DISPLAY_ORDER, self.cutoff, output="sos",
                                        fs=1.0 / self.sample_period)  # fmt: skip
        self._zi: np.ndarray | None = None  # display filter state (None: start anew)
        self._ring = _Ring(math.ceil(HISTORY / sample_period) + 1)
        self.offset = 0.0  # display time − estimate time
        self._last_time = math.nan  # last estimate time
        self._tooth = None  # (tooth number, running peak) of the open tooth period
        # (tooth number, peak, flute) of the last revolutions' completed teeth
        self._peaks: deque[tuple[int, float, int]] = deque(
            maxlen=TOOTH_REVOLUTIONS * self.flutes)
        self._monitor_teeth = False  # the teeth come from the monitors (add_teeth)
        self._teeth_seen = 0

    # -- input ---------------------------------------------------------------------------
    def restart(self, first_time: float, wall_elapsed: float) -> float:
        """Place a stream that restarts at estimate time ``first_time``; return its display time.

        Parameters
        ----------
        first_time : float
            Estimate time of the first sample after the break [s].
        wall_elapsed : float
            Wall time since the last sample before it [s].

        Returns
        -------
        float
            Display time of that first sample.
        """
        self._close_tooth()
        self._zi = None
        if math.isfinite(self._last_time):
            jump = first_time - self._last_time
            if not 0 < jump <= MAX_JUMP:  # the clock went back or far ahead: keep scrolling
                last_display = self._last_time + self.offset
                self.offset = last_display + max(wall_elapsed, self.sample_period) - first_time
        return first_time + self.offset

    def append(self, time: np.ndarray, force: np.ndarray, valid: np.ndarray) -> None:
        """Add estimate samples (estimate time stamps, force [N], validity)."""
        if time.shape[0] == 0:
            return
        smooth = self._smooth(force)
        self._ring.append(time + self.offset, force, smooth, valid)
        self._last_time = float(time[-1])
        if not self._monitor_teeth:
            self._teeth(time, smooth, valid)

    def _smooth(self, force: np.ndarray) -> np.ndarray:
        """Apply the display low-pass, state carried; NaN (no estimate) restarts it."""
        x = np.asarray(force, dtype=np.float64)
        finite = np.isfinite(x)
        if not finite.all():
            self._zi = None
            return np.full(x.shape[0], np.nan)
        if self._zi is None:  # at rest at the first value: no start-up transient
            self._zi = scipy.signal.sosfilt_zi(self._sos) * x[0]
        y, self._zi = scipy.signal.sosfilt(self._sos, x, zi=self._zi)
        return y

    @property
    def newest(self) -> float:
        """Display time of the newest sample (NaN before any)."""
        return self._last_time + self.offset

    def display_time(self, time: float) -> float:
        """Display time of an estimate time stamp of the current stream."""
        return time + self.offset

    # -- per tooth -------------------------------------------------------------------------
    def _teeth(self, time: np.ndarray, force: np.ndarray, valid: np.ndarray) -> None:
        tooth = np.floor(time / self.tooth_period).astype(np.int64)
        values = np.where(valid, force, np.nan).astype(np.float64)
        cuts = np.flatnonzero(np.diff(tooth)) + 1
        starts = np.concatenate(([0], cuts))
        with np.errstate(invalid="ignore"):
            peaks = np.fmax.reduceat(values, starts)
        for k, (t, p) in enumerate(zip(tooth[starts], peaks, strict=True)):
            if self._tooth is not None and self._tooth[0] == t:
                p = np.fmax(self._tooth[1], p)
            elif self._tooth is not None:
                self._close_tooth()
            if k < len(starts) - 1:
                self._peaks.append((int(t), float(p), int(t) % self.flutes))
                self._tooth = None
            else:
                self._tooth = (int(t), float(p))

    def _close_tooth(self) -> None:
        if self._tooth is not None:
            t, p = self._tooth
            self._peaks.append((t, p, t % self.flutes))
            self._tooth = None

    def add_teeth(self, flute: np.ndarray, peak: np.ndarray) -> None:
        """Take the teeth from the tool monitors instead of the view's own tooth clock.

        The monitors place each tooth window on the force (where one flute's cut ends and the
        next begins) and number the flutes; drawn with those numbers, the page's bars and the
        alarms name the same flute. From the first call on the view's clock is not used.

        Parameters
        ----------
        flute : ndarray of int
            Flute index 0..z-1 of each completed tooth, oldest first.
        peak : ndarray of float
            Its peak force [N] (NaN: no valid sample).
        """
        if not self._monitor_teeth:
            self._monitor_teeth = True
            self._tooth = None
            self._peaks.clear()
        for f, p in zip(flute.tolist(), peak.tolist(), strict=True):
            self._peaks.append((self._teeth_seen, float(p), int(f)))
            self._teeth_seen += 1

    def tooth_peaks(self) -> ToothPeaks:
        """Return the peaks of the completed tooth periods of the last revolutions."""
        tooth = np.array([t for t, _, _ in self._peaks], dtype=np.int64)
        peak = np.array([p for _, p, _ in self._peaks], dtype=np.float32)
        flute = np.array([f for _, _, f in self._peaks], dtype=np.int64)
        return ToothPeaks(peak, flute, tooth)

    # -- envelope, spectrum --------------------------------------------------------------
    def envelope(self, window: float, width: int, smooth: bool = True) -> Envelope:
        """Return the min/max envelope of the last ``window`` seconds in ``width`` columns.

        Parameters
        ----------
        window : float
            [s], clipped to :data:`WINDOW_RANGE`.
        width : int
            Pixel columns, 16..8192.
        smooth : bool
            Of the display-filtered force (else of the estimate itself).

        Returns
        -------
        Envelope
        """
        window = min(max(float(window), WINDOW_RANGE[0]), WINDOW_RANGE[1])
        width = min(max(int(width), 16), 8192)
        step = window / width
        nan = np.full(width, np.nan, dtype=np.float32)
        if len(self._ring) == 0:
            return Envelope(-window, 0.0, nan, nan.copy(), nan.copy())
        time, raw, smoothed, valid = self._ring.views()
        force = smoothed if smooth else raw
        last = math.floor(time[-1] / step) + 1
        edges = (last - width + np.arange(width + 1)) * step
        idx = np.searchsorted(time, edges)
        counts = np.diff(idx)
        full = counts > 0
        lo, hi, ok = nan.copy(), nan.copy(), nan.copy()
        if full.any():
            starts = idx[:-1][full] - idx[0]
            segment = slice(idx[0], idx[-1])
            f = force[segment]
            with np.errstate(invalid="ignore"):
                lo[full] = np.fmin.reduceat(f, starts)
                hi[full] = np.fmax.reduceat(f, starts)
            ok[full] = np.add.reduceat(valid[segment].astype(np.float32), starts) / counts[full]
        return Envelope(float(edges[0]), float(edges[-1]), lo, hi, ok)

    def spectrum(self, max_frequency: float | None = None) -> Spectrum:
        """Return the amplitude spectrum of the latest samples (NaN samples left out).

        Parameters
        ----------
        max_frequency : float, optional
            Highest frequency [Hz]; default ten tooth-pass harmonics, at least 1 kHz, at
            most Nyquist.

        Returns
        -------
        Spectrum
        """
        fs = 1.0 / self.sample_period
        tooth_pass = self.spindle_speed * self.flutes / 60.0
        top = max(10 * tooth_pass, 1000.0) if max_frequency is None else max_frequency
        top = min(top, 0.5 * fs)
        force = self._ring.views()[1]
        x = force[-SPECTRUM_SAMPLES:].astype(np.float64)
        x = x[np.isfinite(x)]
        n = x.shape[0]
        step = fs / max(n, 1)
        if n < 64:
            amp = np.zeros(0, dtype=np.float32)
        else:
            w = np.hanning(n)
            spec = np.abs(np.fft.rfft((x - x.mean()) * w)) * (2.0 / w.sum())
            amp = spec[: int(top / step) + 1].astype(np.float32)
        harmonics = tooth_pass * np.arange(1, int(top / tooth_pass) + 1)
        return Spectrum(step, amp, harmonics, self.spindle_speed / 60.0, n)
