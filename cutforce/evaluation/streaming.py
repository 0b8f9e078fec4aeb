"""The score of an estimate fed chunk by chunk: :class:`StreamingScore`, for logs of any length.

It gives what :func:`~cutforce.evaluation.metrics.score` gives for the whole estimate, with
the definitions of :mod:`~cutforce.evaluation.metrics` (scoring window, margins, observer-LPF
matched reference, comparison filter), in memory that does not grow with the stream:

* mean and peak |F| over the valid samples (the mean summed chunk by chunk);
* the error std over the longest stretch that is valid and has a reference, less
  :data:`~cutforce.evaluation.metrics.SCORE_MARGIN` at each end: the reference passes the
  observer's LPF causally from the stretch's first sample (its state carried over chunk
  boundaries, exact); the zero-phase comparison filter runs blockwise over the current
  stretch on the difference estimate − reference (the filter is linear), each block with
  :func:`overlap_samples` of the neighbouring samples on both sides, the stretch's own ends
  treated as the whole-stretch filter treats them. The overlap is where the filter's slowest
  pole has decayed below 2⁻⁶⁰, so every sample equals the whole-stretch result to rounding;
  the std is merged block by block (Chan et al.). The result agrees with
  :func:`~cutforce.evaluation.metrics.score` to about 1e-12 relative (tested).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import scipy.signal

from cutforce.evaluation.filters import comparison_filter, comparison_sos
from cutforce.evaluation.metrics import MIN_SCORED_MARGINS, SCORE_MARGIN, Score
from cutforce.observers.base import ForceEstimate

__all__ = ["BLOCK_SAMPLES", "StreamingScore", "overlap_samples"]

BLOCK_SAMPLES = 1 << 16
"""Samples the comparison filter finishes per block (besides the overlaps)."""
_DECAY = 2.0**-60


def overlap_samples(sos: np.ndarray) -> int:
    """Return the samples after which the slowest pole of ``sos`` has decayed below 2⁻⁶⁰.

    Parameters
    ----------
    sos : ndarray, shape (n, 6)
        A stable filter.

    Returns
    -------
    int
    """
    radius = max(float(np.max(np.abs(np.roots(s[3:])))) for s in sos)
    return math.ceil(math.log(_DECAY) / math.log(radius))


class _Moments:
    """Count, mean and sum of squared deviations, merged block by block."""

    def __init__(self) -> None:
        self.n, self.mean, self.m2 = 0, 0.0, 0.0

    def add(self, x: np.ndarray) -> None:
        if not x.size:
            return
        n_b, mean_b = x.size, float(np.mean(x))
        m2_b = float(np.sum((x - mean_b) ** 2))
        n = self.n + n_b
        delta = mean_b - self.mean
        self.mean += delta * n_b / n
        self.m2 += m2_b + delta**2 * self.n * n_b / n
        self.n = n

    @property
    def std(self) -> float:
        return math.sqrt(self.m2 / self.n) if self.n else math.nan


class _Stretch:
    """The current valid stretch: reference through the LPF, comparison filter blockwise."""

    def __init__(self, lpf_sos: np.ndarray, first_reference: float, scorer: StreamingScore):
        self.scorer = scorer
        self.zi = scipy.signal.sosfilt_zi(lpf_sos) * first_reference
        self.length = 0  # samples so far
        self.done = 0  # samples whose filtered value is final
        self.start = 0  # first sample held in `held`
        self.held: list[np.ndarray] = []
        self.moments = _Moments()

    def push(self, force: np.ndarray, reference: np.ndarray) -> None:
        s = self.scorer
        matched, self.zi = scipy.signal.sosfilt(s.lpf_sos, reference, zi=self.zi)
        self.held.append(force - matched)
        self.length += force.size
        if self.length - self.done >= s.block + s.overlap:
            self._filter(final=False)

    def _filter(self, final: bool) -> None:
        s = self.scorer
        window = np.concatenate(self.held)
        smooth = comparison_filter(window, s.sample_period)
        stop = self.length if final else self.length - s.overlap
        first = max(self.done, s.margin)
        last = self.length - s.margin if final else stop  # exclusive
        self.moments.add(smooth[first - self.start : last - self.start])
        self.done = stop
        keep = max(0, self.done - s.overlap)
        self.held = [window[keep - self.start :]]
        self.start = keep

    def finish(self) -> float:
        """Return the error std of the whole stretch (NaN if it is too short to score)."""
        if self.length < MIN_SCORED_MARGINS * self.scorer.margin:
            return math.nan
        self._filter(final=True)
        return self.moments.std


class StreamingScore:
    """:func:`~cutforce.evaluation.metrics.score` of an estimate fed chunk by chunk.

    Feed each chunk's :class:`~cutforce.observers.ForceEstimate` to :meth:`add`, in order;
    :meth:`result` gives the :class:`~cutforce.evaluation.metrics.Score` of all of them
    (see the module docstring).

    Parameters
    ----------
    block : int
        Samples the comparison filter finishes per block (besides the overlaps); memory
        holds about ``block`` + 2 overlaps + a chunk of samples.

    Attributes
    ----------
    samples, valid : int
        Samples added, and how many are valid.
    """

    def __init__(self, block: int = BLOCK_SAMPLES) -> None:
        if block < 1:
            raise ValueError(f"block must be >= 1, got {block}")
        self.block = int(block)
        self.samples = 0
        self.valid = 0
        self._sum = 0.0
        self._peak = -math.inf
        self._reference: bool | None = None
        self._scorable = True
        self._stretch: _Stretch | None = None
        self._best = (0, math.nan)  # length and error std of the longest stretch so far
        self.sample_period = math.nan
        self.lpf_sos = np.zeros((0, 6))
        self.margin = 0
        self.overlap = 0

    def add(self, estimate: ForceEstimate) -> None:
        """Take the next chunk of the estimate."""
        if not len(estimate):
            return
        if self._reference is None:
            self._reference = estimate.force_measured is not None
            self.sample_period = estimate.sample_period
            self.lpf_sos = estimate.lpf_sos
            self.margin = math.ceil(SCORE_MARGIN / estimate.sample_period)
            try:
                sos = comparison_sos(estimate.sample_period)
            except ValueError:  # sampled too slowly for the 400 Hz comparison filter
                self._scorable = False
            else:
                self.overlap = max(overlap_samples(sos), self.margin + 1)
        self.samples += len(estimate)
        force, valid = estimate.force, estimate.valid
        self.valid += int(np.count_nonzero(valid))
        if valid.any():
            chosen = force[valid]
            self._sum += float(np.sum(chosen))
            self._peak = max(self._peak, float(np.max(np.abs(chosen))))
        if not (self._reference and self._scorable) or estimate.force_measured is None:
            return
        reference = estimate.force_measured
        usable = valid & np.isfinite(force) & np.isfinite(reference)
        edges = np.flatnonzero(np.diff(usable.astype(np.int8))) + 1
        bounds = [0, *edges.tolist(), usable.size]
        for lo, hi in itertools.pairwise(bounds):
            if not usable[lo]:
                self._end_stretch()
                continue
            if self._stretch is None:
                self._stretch = _Stretch(self.lpf_sos, float(reference[lo]), self)
            self._stretch.push(force[lo:hi], reference[lo:hi])

    @property
    def has_reference(self) -> bool:
        """The estimate carries a reference force (known after the first chunk)."""
        return bool(self._reference)

    def _end_stretch(self) -> None:
        stretch, self._stretch = self._stretch, None
        if stretch is not None and stretch.length > self._best[0]:
            self._best = (stretch.length, stretch.finish())

    def result(self) -> Score:
        """Return mean and peak |F| over valid samples and the error std [N] (NaN if undefined).

        Ends the current stretch: call it once, after the last chunk.
        """
        self._end_stretch()
        if not self.valid:
            return Score(math.nan, math.nan, math.nan)
        mean = self._sum / self.valid
        return Score(mean, self._peak, self._best[1] if self._reference else math.nan)
