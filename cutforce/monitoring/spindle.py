"""Spindle speed and flute count from the force spectrum, and the check of a given speed.

The cutting force repeats with the tooth pass ``z·n/60`` and, with runout, with the spindle
frequency ``n/60``. :func:`find_tooth_pass` takes the middle of the longest valid stretch of
the estimate (at most ``MAX_SAMPLES``), its Hann periodogram (zero-padded 4×) and the harmonic
sum ``Σ_h P(h·f)`` over the first ``HARMONICS`` harmonics; its maximum is the tooth-pass
frequency, refined on the strongest harmonic. Without a given flute count, it is the largest
``z`` for which runout makes a line at ``f/z`` stand out (best effort: without visible runout,
or with other lines below the tooth pass, it is unknown or wrong — give the flute count).
:func:`check_spindle_speed` looks near the given tooth pass first (a broken flute or runout
put lines at the spindle frequency too) and words the warning that a disagreement above 2 %
deserves. A speed off by a whole factor can pass for a runout line; the check is for the few
per cent that a wrong program or override makes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cutforce.monitoring.config import ProcessInfo

__all__ = ["HARMONICS", "SpindleCheck", "SpindleEstimate", "check_spindle_speed", "find_tooth_pass"]

HARMONICS = 4
MAX_FLUTES = 8
#: Longest stretch analysed (3.3 s at 20 kHz: 0.3 Hz bins before interpolation).
MAX_SAMPLES = 2**16
#: A harmonic sum below this multiple of its median over the band is no tooth-pass line.
MIN_STRENGTH = 20.0
#: A spindle harmonic that is no tooth-pass harmonic with this multiple of the tooth pass's
#: power says the flute count is wrong (:func:`check_spindle_speed`).
FLUTE_DOMINANCE = 2.0


@dataclass(frozen=True)
class SpindleEstimate:
    """What the spectrum says about the spindle.

    Parameters
    ----------
    tooth_pass_frequency : float
        [Hz].
    flutes : int or None
        Found from a runout line, or the given count; None if unknown.
    spindle_speed : float or None
        [min⁻¹], when the flute count is known.
    strength : float
        Harmonic sum at the tooth pass over its median over the searched band (≫ 1 for a
        cut, about 1 for noise).
    """

    tooth_pass_frequency: float
    flutes: int | None
    spindle_speed: float | None
    strength: float


@dataclass(frozen=True)
class SpindleCheck:
    """A given spindle speed against the spectrum.

    Parameters
    ----------
    given : ProcessInfo
    estimate : SpindleEstimate
    deviation : float
        ``measured tooth pass / given tooth pass − 1``.
    warning : str or None
        Set when ``|deviation|`` exceeds the tolerance (naming both values), when the force
        shows no tooth-pass line, or when it contradicts the flute count.
    off : bool
        The force's tooth pass is clear and more than the tolerance off the given one.
    """

    given: ProcessInfo
    estimate: SpindleEstimate
    deviation: float
    warning: str | None
    off: bool = False


def _longest_valid(force: NDArray, valid: NDArray) -> NDArray:
    v = np.concatenate([[False], np.asarray(valid, bool), [False]])
    edges = np.flatnonzero(np.diff(v.astype(np.int8)))
    if edges.size == 0:
        return np.zeros(0)
    starts, stops = edges[::2], edges[1::2]
    k = int(np.argmax(stops - starts))
    return np.asarray(force[starts[k] : stops[k]], dtype=float)


def find_tooth_pass(
    force: NDArray,
    valid: NDArray,
    sample_period: float,
    *,
    flutes: int | None = None,
    near: float | None = None,
    band: tuple[float, float] = (5.0, 1000.0),
) -> SpindleEstimate:
    """Tooth-pass frequency (and flute count, speed) from the force spectrum.

    Parameters
    ----------
    force, valid : ndarray, shape (n,)
        Estimated force [N] and its validity.
    sample_period : float
        [s].
    flutes : int, optional
        Known flute count (then the speed follows).
    near : float, optional
        Expected tooth pass [Hz]; the search is then limited to ±15 % around it.
    band : (float, float)
        Search range of the tooth pass [Hz] otherwise.

    Returns
    -------
    SpindleEstimate

    Raises
    ------
    ValueError
        If fewer than 0.1 s of valid samples exist.
    """
    power, df = _periodogram(force, valid, sample_period)
    return _find(power, df, sample_period, flutes, near=near, band=band)


def _periodogram(force: NDArray, valid: NDArray, sample_period: float) -> tuple[NDArray, float]:
    """Hann periodogram (4× zero-padded) of the longest valid stretch, and its bin [Hz]."""
    x = _longest_valid(force, valid)
    if x.size * sample_period < 0.1:
        raise ValueError("the spindle speed needs at least 0.1 s of valid force estimate")
    if x.size > MAX_SAMPLES:
        mid = (x.size - MAX_SAMPLES) // 2
        x = x[mid : mid + MAX_SAMPLES]
    x = x - np.polyval(np.polyfit(np.arange(x.size), x, 1), np.arange(x.size))
    n_fft = 4 * x.size
    power = np.abs(np.fft.rfft(x * np.hanning(x.size), n_fft)) ** 2
    return power, 1.0 / (n_fft * sample_period)


def _find(
    power: NDArray, df: float, sample_period: float, flutes: int | None, *,
    near: float | None = None, band: tuple[float, float] = (5.0, 1000.0),
) -> SpindleEstimate:  # fmt: skip
    """:func:`find_tooth_pass` on a periodogram."""
    lo, hi = (0.85 * near, 1.15 * near) if near else band
    hi = min(hi, 0.5 / sample_period / HARMONICS)
    grid = np.arange(max(lo, 2 * df), hi, df)
    if grid.size == 0:
        raise ValueError(f"no frequency to search in [{lo:g}, {hi:g}] Hz")
    total = np.zeros(grid.size)
    for h in range(1, HARMONICS + 1):
        total += np.interp(h * grid, np.arange(power.size) * df, power)
    k = int(np.argmax(total))
    strength = float(total[k] / np.median(total))
    f0 = grid[k]
    # refine on the strongest harmonic: its peak, parabolic on the log spectrum, divided by h
    best_h, best_p, best_f = 1, -1.0, f0
    for h in range(1, HARMONICS + 1):
        j = _line(power, df, h * f0)
        if power[j] > best_p and 0 < j < power.size - 1:
            a, b, c = np.log(power[j - 1 : j + 2] + 1e-300)
            off = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) < 0 else 0.0
            best_h, best_p, best_f = h, float(power[j]), (j + off) * df
    f_tp = best_f / best_h
    z = flutes
    if z is None:
        z = _flutes_from_runout(power, df, f_tp)
    speed = None if z is None else 60.0 * f_tp / z
    return SpindleEstimate(float(f_tp), z, speed, strength)


def _line(power: NDArray, df: float, f: float) -> int:
    """Bin of the strongest line within ±1 % (at least two bins) of ``f``."""
    i = round(f / df)
    w = max(2, round(0.01 * f / df))
    lo = max(i - w, 1)
    return int(np.argmax(power[lo : i + w + 1])) + lo


def _flutes_from_runout(power: NDArray, df: float, f_tp: float) -> int | None:
    """Largest z whose spindle line ``f_tp/z`` stands out (> 10× the local median)."""
    for z in range(MAX_FLUTES, 1, -1):
        f = f_tp / z
        i = round(f / df)
        w = max(3, round(0.3 * f / df))
        local = power[max(i - w, 1) : i + w + 1]
        near = power[max(i - round(0.02 * f / df) - 1, 1) : i + round(0.02 * f / df) + 2]
        if local.size and near.max() > 10.0 * np.median(local):
            return z
    return None


def check_spindle_speed(
    force: NDArray, valid: NDArray, sample_period: float, process: ProcessInfo,
    tolerance: float = 0.02,
) -> SpindleCheck:  # fmt: skip
    """Compare the given spindle speed with the tooth pass in the force.

    Parameters
    ----------
    force, valid : ndarray
    sample_period : float
        [s].
    process : ProcessInfo
        The given speed and flutes.
    tolerance : float
        Relative disagreement that warns.

    Returns
    -------
    SpindleCheck
    """
    given = process.tooth_pass_frequency
    power, df = _periodogram(force, valid, sample_period)
    # near the given tooth pass first (±15 %): a broken flute or runout put lines at the
    # spindle frequency too, which must not be taken for the tooth pass
    est = _find(power, df, sample_period, process.flutes, near=given)
    if est.strength < MIN_STRENGTH:
        wide = _find(power, df, sample_period, process.flutes,
                     band=(0.25 * given, 4.0 * given))  # fmt: skip
        if wide.strength >= MIN_STRENGTH:
            est = wide
    dev = est.tooth_pass_frequency / given - 1.0
    off = est.strength >= MIN_STRENGTH and abs(dev) > tolerance
    if est.strength < MIN_STRENGTH:
        warning = (
            f"no tooth-pass line in the force near the {given:.1f} Hz of spindle speed"
            f" {process.spindle_speed:g} min^-1 and {process.flutes} flutes (harmonic sum"
            f" {est.strength:.1f}x its median): not cutting, or the speed is wrong"
        )
    elif off:
        warning = (
            f"spindle speed {process.spindle_speed:g} min^-1 ({process.flutes} flutes: tooth"
            f" pass {given:.1f} Hz) disagrees by {dev * 100:+.1f} % with the tooth pass"
            f" {est.tooth_pass_frequency:.1f} Hz in the force ({est.spindle_speed:.0f} min^-1)"
        )
    else:
        warning = _flute_warning(power, df, process, est.tooth_pass_frequency)
    return SpindleCheck(process, est, float(dev), warning, off)


def _flute_warning(power: NDArray, df: float, process: ProcessInfo, f_tp: float) -> str | None:
    """Warn where a spindle harmonic that is no tooth-pass harmonic outweighs the tooth pass.

    The spindle harmonics ``k·f_tp/z`` (k ≤ 2z) carry the cut: the tooth pass and its
    harmonics (k a multiple of z) and, with runout, the others, weaker. Where one of the
    others has :data:`FLUTE_DOMINANCE` times the tooth pass's power, the count is wrong (a
    2-flute cut given as 4 flutes has its tooth pass at half the given one, which is its
    second harmonic; a 4-flute cut given as 2 has only runout at the given one), or a flute
    does not cut (broken).
    """
    z = process.flutes
    f_sp = f_tp / z
    if z == 1 or 2 * z * f_sp * 1.01 >= df * (power.size - 1):  # one flute: every line fits
        return None
    lines = [float(power[_line(power, df, k * f_sp)]) for k in range(1, 2 * z + 1)]
    tooth = lines[z - 1]
    k = int(np.argmax([p if (j + 1) % z else -1.0 for j, p in enumerate(lines)])) + 1
    if not lines[k - 1] > FLUTE_DOMINANCE * tooth:
        return None
    return (f"the force's strongest line is at {k * f_sp:.1f} Hz, {k}x the spindle frequency"
            f" of {process.spindle_speed:g} min^-1 ({lines[k - 1] / tooth:.1f}x the power at"
            f" the tooth pass {f_tp:.1f} Hz of {z} flutes): the flute count does not fit the"
            " force (check --flutes), or a flute does not cut; breakage and chipping are"
            f" judged per tooth of {z} flutes")

