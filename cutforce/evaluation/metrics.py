"""Accuracy of a force estimate against a reference: the scoring window and every score.

The paper's Fig. 19 metric is :func:`error_std`: the standard deviation of (estimate −
reference) after the 8th-order 400 Hz zero-phase Butterworth on both (the reference first
through the observer's own low-pass). :func:`scoring_window` says where it is taken,
:func:`score_estimate` adds the spreads of estimate and reference, :func:`score` is what
``cutforce estimate`` reports, :func:`compared_signals` gives the signals as compared (for
figures).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import scipy.signal

from cutforce.evaluation.filters import comparison_filter
from cutforce.observers.base import ForceEstimate

__all__ = [
    "MIN_SCORED_MARGINS", "SCORE_MARGIN", "Score", "Scores", "compared_signals", "error_std",
    "longest_run", "lpf_matched", "score", "score_estimate", "scoring_window", "valid_span",
]  # fmt: skip


def valid_span(mask: np.ndarray, first: int, last: int) -> tuple[int, int] | None:
    """Return the largest run of True in ``mask`` holding indices first..last (inclusive).

    Returns ``(start, stop)`` with ``stop`` exclusive, or None if a sample in first..last
    is False.
    """
    if not mask[first : last + 1].all():
        return None
    lo = first
    while lo > 0 and mask[lo - 1]:
        lo -= 1
    hi = last
    while hi + 1 < mask.shape[0] and mask[hi + 1]:
        hi += 1
    return lo, hi + 1


def longest_run(mask: np.ndarray) -> tuple[int, int] | None:
    """Return the longest run of True in ``mask`` as ``(start, stop)``, None if none."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if starts.size == 0:
        return None
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


def lpf_matched(reference: np.ndarray, estimate: ForceEstimate) -> np.ndarray:
    """Pass ``reference`` through the estimate's own LPF, causal, at rest on its first value.

    What :func:`error_std` does with ``match_lpf``: the reference then carries the phase lag
    the observer's noise filter gives the estimate by design.
    """
    zi = scipy.signal.sosfilt_zi(estimate.lpf_sos) * reference[0]
    return scipy.signal.sosfilt(estimate.lpf_sos, reference, zi=zi)[0]


def error_std(
    estimate: ForceEstimate,
    window: tuple[float, float],
    filtered: bool = True,
    reference: np.ndarray | None = None,
    *,
    match_lpf: bool = True,
    cutoff: float = 400.0,
    order: int = 8,
) -> float:
    """Return the standard deviation of (estimate − reference) over a time window [N].

    Parameters
    ----------
    estimate : ForceEstimate
        The estimate; ``window`` refers to its ``time`` (when the force acted).
    window : (float, float)
        Start and end time [s], inclusive.
    filtered : bool
        Apply :func:`~cutforce.evaluation.filters.comparison_filter` to both signals
        first. The filter runs over the whole valid stretch around the window, so the
        window sees no filter edge effects.
    reference : ndarray, shape (n,), optional
        Reference force on the estimate's time stamps; default ``estimate.force_measured``.
    match_lpf : bool
        Pass the reference through the observer's own LPF (``estimate.lpf_sos``, causal,
        started at rest on its first value) before comparing, as the paper filtered
        estimate and dynamometer alike. Without it even an exact estimate differs from the
        reference by the LPF's phase lag (about 19° at 340 Hz for 2 kHz, order 2).
    cutoff, order : float, int
        Comparison filter (paper: 400 Hz, 8th order).

    Returns
    -------
    float

    Raises
    ------
    ValueError
        If there is no reference, the window holds no sample, or it contains invalid
        estimates or missing reference values.
    """
    ref = estimate.force_measured if reference is None else np.asarray(reference, dtype=float)
    if ref is None:
        raise ValueError("the estimate carries no force_measured; pass a reference")
    if ref.shape != estimate.force.shape:
        raise ValueError(f"reference has shape {ref.shape}, estimate {estimate.force.shape}")
    t0, t1 = window
    inside = np.flatnonzero((estimate.time >= t0) & (estimate.time <= t1))
    if inside.size == 0:
        raise ValueError(
            f"window [{t0:g}, {t1:g}] s holds no sample; the estimate spans"
            f" [{estimate.time[0]:g}, {estimate.time[-1]:g}] s"
        )
    usable = estimate.valid & np.isfinite(ref) & np.isfinite(estimate.force)
    span = valid_span(usable, int(inside[0]), int(inside[-1]))
    if span is None:
        bad = int((~usable[inside]).sum())
        raise ValueError(
            f"window [{t0:g}, {t1:g}] s contains {bad} invalid estimate or missing reference"
            " samples; choose a window inside one valid stretch"
        )
    lo, hi = span
    est, rf = estimate.force[lo:hi], ref[lo:hi]
    if match_lpf:
        rf = lpf_matched(rf, estimate)
    if filtered:
        est = comparison_filter(est, estimate.sample_period, cutoff, order)
        rf = comparison_filter(rf, estimate.sample_period, cutoff, order)
    sel = slice(int(inside[0]) - lo, int(inside[-1]) + 1 - lo)
    return float(np.std(est[sel] - rf[sel]))


# ---------------------------------------------------------------------------------------------
# The scoring window and the scores


SCORE_MARGIN = 0.025
"""Time [s] left out at each end of a valid stretch when scoring: the 400 Hz comparison
filter's edge transients (8th order, zero phase) have died out by then."""
MIN_SCORED_MARGINS = 4
"""A stretch shorter than this many margins (100 ms) is too short to score."""


class Scores(NamedTuple):
    """The Fig. 19 metric over a window and the spreads of estimate and reference alone [N]."""

    error_std: float
    estimate_std: float
    reference_std: float


class Score(NamedTuple):
    """What ``cutforce estimate`` reports per input [N].

    ``force_mean`` and ``force_peak`` (max |F|) over valid samples, ``error_std`` the Fig. 19
    metric against the reference over :func:`scoring_window`; NaN where undefined.
    """

    force_mean: float
    force_peak: float
    error_std: float


def scoring_window(
    estimates: Sequence[ForceEstimate],
    cut_window: tuple[float, float] | None = None,
    label: str = "trace",
) -> tuple[float, float]:
    """Return the window [s] in which estimates are scored.

    A simulated cut records its full-engagement window (``cut_window``), which is used as
    it is. Otherwise: the longest stretch of each estimate that is valid and has a
    reference, less :data:`SCORE_MARGIN` (in whole samples) at each end, intersected over
    the estimates.

    Parameters
    ----------
    estimates : sequence of ForceEstimate
        One or more estimates of the same trace.
    cut_window : (float, float), optional
        The trace's full-engagement window (``meta.extra["cut_window"]``).
    label : str
        The trace, for messages.

    Returns
    -------
    (float, float)

    Raises
    ------
    ValueError
        If an estimate has no valid sample, a stretch is shorter than
        :data:`MIN_SCORED_MARGINS` margins, or the stretches do not overlap.
    """
    if cut_window is not None:
        return float(cut_window[0]), float(cut_window[1])
    lo, hi = -math.inf, math.inf
    for est in estimates:
        usable = est.valid & np.isfinite(est.force)
        if est.force_measured is not None:
            usable &= np.isfinite(est.force_measured)
        span = longest_run(usable)
        if span is None:
            raise ValueError(f"{label}: the {est.method} estimate has no valid sample")
        margin = math.ceil(SCORE_MARGIN / est.sample_period)
        if span[1] - span[0] < MIN_SCORED_MARGINS * margin:
            raise ValueError(f"{label}: the {est.method} estimate's valid stretch is shorter"
                             f" than {MIN_SCORED_MARGINS * SCORE_MARGIN * 1e3:g} ms")
        lo = max(lo, float(est.time[span[0] + margin]))
        hi = min(hi, float(est.time[span[1] - 1 - margin]))
    if not hi > lo:
        raise ValueError(f"{label}: the estimates share no valid stretch long enough to score;"
                         " give a window")
    return lo, hi


def score_estimate(
    estimate: ForceEstimate, window: tuple[float, float], match_lpf: bool = True
) -> Scores:
    """Paper Fig. 19 metric plus the spreads of estimate and reference alone.

    All three are computed with :func:`error_std` on the same valid stretch with the same
    filters (observer LPF on the reference, 400 Hz 8th-order zero-phase Butterworth on
    both).

    Parameters
    ----------
    estimate : ForceEstimate
        Estimate carrying the dynamometer force (``force_measured``).
    window : (float, float)
        Scoring window [s] on the estimate's time stamps.
    match_lpf : bool
        Pass the reference through the observer's own low-pass too (default), so the score
        is the error against the estimator's design response; False: the reference gets
        the 400 Hz comparison filter only (the paper's literal procedure), so the
        observer LPF's phase lag counts as error.

    Returns
    -------
    Scores
    """
    zeros = np.zeros_like(estimate.force)
    err = error_std(estimate, window, match_lpf=match_lpf)
    est_spread = error_std(estimate, window, reference=zeros, match_lpf=match_lpf)
    # std(0 − filtered reference) = spread of the reference
    ref_spread = error_std(dataclasses.replace(estimate, force=zeros), window, match_lpf=match_lpf)
    return Scores(err, est_spread, ref_spread)


def score(estimate: ForceEstimate) -> Score:
    """Mean and peak |F| over valid samples, and the error std against the reference.

    The error std is :func:`error_std` over :func:`scoring_window` of the estimate alone;
    NaN where undefined (no valid sample, no reference, a stretch too short to score).

    Parameters
    ----------
    estimate : ForceEstimate
        The estimate.

    Returns
    -------
    Score
    """
    valid = estimate.valid
    if not valid.any():
        return Score(math.nan, math.nan, math.nan)
    force = estimate.force[valid]
    mean, peak = float(np.mean(force)), float(np.max(np.abs(force)))
    if estimate.force_measured is None:
        return Score(mean, peak, math.nan)
    try:
        window = scoring_window([estimate])
    except ValueError:
        return Score(mean, peak, math.nan)
    return Score(mean, peak, error_std(estimate, window))


def compared_signals(
    estimate: ForceEstimate,
    window: tuple[float, float],
    filtered: bool = True,
    *,
    cutoff: float = 400.0,
    order: int = 8,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Estimate and reference as the Fig. 19 metric compares them, over ``window``.

    As :func:`error_std`: over the valid stretch holding the middle of the window, the
    reference passes the observer's own LPF, then (``filtered``) both the zero-phase
    400 Hz 8th-order Butterworth; the result is cut to the window.

    Parameters
    ----------
    estimate : ForceEstimate
        The estimate (``force_measured`` optional).
    window : (float, float)
        [s] on the estimate's time stamps.
    filtered : bool
        Apply the comparison filter (off: the signals as scored, before it).
    cutoff, order : float, int
        Comparison filter.

    Returns
    -------
    time : ndarray
        [s].
    force : ndarray
        Estimate [N].
    reference : ndarray or None
        Reference [N], None without one.

    Raises
    ------
    ValueError
        If the middle of the window holds no valid estimate.
    """
    ref = estimate.force_measured
    has_ref = ref is not None and bool(np.isfinite(ref).any())
    usable = estimate.valid & np.isfinite(estimate.force)
    if ref is not None and has_ref:
        usable &= np.isfinite(ref)
    inside = (estimate.time >= window[0]) & (estimate.time <= window[1])
    where = np.flatnonzero(inside)
    if where.size == 0:
        raise ValueError(f"window [{window[0]:g}, {window[1]:g}] s holds no sample")
    centre = int(where[where.size // 2])
    around = valid_span(usable, centre, centre)
    if around is None:
        raise ValueError(f"the {estimate.method} estimate is not valid in the middle of the"
                         f" window [{window[0]:g}, {window[1]:g}] s")
    span = slice(*around)

    def smooth(x: np.ndarray) -> np.ndarray:
        return comparison_filter(x, estimate.sample_period, cutoff, order) if filtered else x

    keep = inside[span]
    out_ref = None
    if ref is not None and has_ref:
        out_ref = smooth(lpf_matched(ref[span], estimate))[keep]
    return estimate.time[span][keep], smooth(estimate.force[span])[keep], out_ref
