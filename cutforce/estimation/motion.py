"""Where and how fast a trace moves at feed, and the check that idle runs repeat one trajectory.

A foreign trace has no feed rate in its metadata: :func:`feed_motion` takes the feed from the
smoothed speed (99th percentile), :func:`check_idle_trajectory` compares the runs of a
friction map by their cruise values. ``cutforce estimate`` warns when a trace's feed differs
from its friction map's by more than :data:`FEED_TOLERANCE`.

Percentiles of a stream
-----------------------
A stream cannot be sorted, so percentiles come from a :class:`SpeedHistogram`: a speed's bin
is its float64 exponent and the leading 11 bits of its mantissa (2048 bins per octave, a
relative width of at most 2⁻¹¹ = 0.049 %), from 2⁻³⁰ m/s (1 nm/s) to 64 m/s; a percentile is
the centre of the bin holding it (within 0.025 % of the sorted value). :class:`FeedTracker`
feeds it chunk by chunk, and :func:`feed_motion` is the tracker fed one chunk: the counts are
integers and the positions per bin minima and maxima, so any chunking gives the same result
bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.signal

from cutforce.estimation.design import DEFAULT_DESIGN
from cutforce.friction.provenance import DIRECTION_LABEL, FeedMotion
from cutforce.trace import Trace

__all__ = [
    "FEED_TOLERANCE", "TRAJECTORY_OVERLAP", "FeedTracker", "SpeedHistogram",
    "check_feed_motions", "check_idle_trajectory", "check_sample_periods", "feed_motion",
]  # fmt: skip

TRAJECTORY_OVERLAP = 0.5
"""Idle runs share a trajectory if, per direction, the positions all runs pass at feed
overlap by at least this fraction of the shortest run's range."""
FEED_TOLERANCE = 0.2
"""Largest relative spread of feed speeds among idle runs, and between the map and a trace
(a warning there): friction changes with speed."""

_FEED_PERCENTILE = 99.0
_MIN_TRAVEL = 10e-6  # m: a run that travels less does not move
_MIN_DIRECTION_SHARE = 0.05

_MANTISSA_BITS = 11  # bins per octave: 2**11, relative width <= 2**-11
_SHIFT = 52 - _MANTISSA_BITS
_FLOOR_KEY = int(np.array(2.0**-30).view(np.int64)) >> _SHIFT  # 2**-30 m/s and slower: bin 0
_TOP_KEY = int(np.array(2.0**6).view(np.int64)) >> _SHIFT  # 64 m/s and faster: last bin
N_SPEED_BINS = _TOP_KEY - _FLOOR_KEY + 2
"""Bins of a :class:`SpeedHistogram` (below-floor bin, 36 octaves, overflow bin)."""


def _bin_edge(index: np.ndarray) -> np.ndarray:
    """Lower edge [m/s] of bins ``index`` >= 1 (the float with those leading bits)."""
    keys = (np.asarray(index, dtype=np.int64) - 1 + _FLOOR_KEY) << _SHIFT
    return keys.view(np.float64)


class SpeedHistogram:
    """Counts of a non-negative speed on fine log-spaced bins (see the module docstring).

    Attributes
    ----------
    counts : ndarray of int64, shape (N_SPEED_BINS,)
        Samples per bin.
    """

    def __init__(self) -> None:
        self.counts = np.zeros(N_SPEED_BINS, dtype=np.int64)

    @staticmethod
    def bins(speed: np.ndarray) -> np.ndarray:
        """Return the bin of each speed [m/s] (>= 0)."""
        keys = np.ascontiguousarray(speed, dtype=np.float64).view(np.int64) >> _SHIFT
        return np.clip(keys - (_FLOOR_KEY - 1), 0, N_SPEED_BINS - 1)

    @staticmethod
    def centre(index: int) -> float:
        """Return the speed [m/s] that stands for bin ``index`` (0 for the bottom bin)."""
        if index <= 0:
            return 0.0
        lo, hi = _bin_edge(np.array([index, index + 1]))
        return float(0.5 * (lo + hi))

    def add(self, speed: np.ndarray) -> np.ndarray:
        """Count the speeds [m/s]; return their bins."""
        index = self.bins(speed)
        np.add.at(self.counts, index, 1)  # touches only the bins present (small chunks)
        return index

    @property
    def total(self) -> int:
        """Samples counted."""
        return int(self.counts.sum())

    def rank_bin(self, rank: int, start: int = 0) -> int:
        """Return the bin holding the ``rank``-th smallest speed (0-based) in bins >= ``start``."""
        cumulative = np.cumsum(self.counts[start:])
        return start + int(np.searchsorted(cumulative, rank + 1))

    def percentile(self, q: float, start: int = 0) -> float:
        """Return the ``q``-th percentile [m/s] of the speeds counted in bins >= ``start``.

        The centre of the bin holding the sample of rank ``floor(q/100 · (n − 1))``; NaN if
        nothing was counted.
        """
        n = int(self.counts[start:].sum())
        if n == 0:
            return math.nan
        return self.centre(self.rank_bin(math.floor(q / 100.0 * (n - 1)), start))


class FeedTracker:
    """Feed speed and positions at feed of a trace fed chunk by chunk (:func:`feed_motion`).

    The velocity is the backward difference of ``table_position`` through the first-order
    low-pass (``velocity_cutoff`` [Hz], at rest at the start) the observers use for the
    friction direction. The feed is the median of the smoothed speed where it is at least
    half its 99th percentile; "at feed" is at least ``speed_fraction`` of that percentile.
    Per direction and speed bin it keeps the count and the range of positions.

    Parameters
    ----------
    velocity_cutoff : float
        [Hz].
    speed_fraction : float
        Share of the 99th-percentile speed that counts as "at feed".
    """

    def __init__(
        self,
        *,
        velocity_cutoff: float = DEFAULT_DESIGN.velocity_cutoff,
        speed_fraction: float = DEFAULT_DESIGN.speed_fraction,
    ) -> None:
        self.velocity_cutoff = float(velocity_cutoff)
        self.speed_fraction = float(speed_fraction)
        self.histogram = SpeedHistogram()
        shape = (2, N_SPEED_BINS)  # row 0: +x, row 1: -x
        self._counts = np.zeros(shape, dtype=np.int64)
        self._low = np.full(shape, np.inf)
        self._high = np.full(shape, -np.inf)
        self._filter: tuple[np.ndarray, np.ndarray, float] | None = None
        self._zi = np.zeros(1)
        self._last: float | None = None
        self.samples = 0
        self.label = ""
        self._range = (math.inf, -math.inf)

    def add(self, chunk: Trace) -> None:
        """Take the next chunk of the trace."""
        x = chunk.table_position
        if not x.size:
            return
        if self._filter is None:
            self.label = chunk.meta.source or "trace"
            dt = chunk.sample_period
            beta = 1.0 - math.exp(-2.0 * math.pi * self.velocity_cutoff * dt)
            self._filter = (np.array([beta]), np.array([1.0, beta - 1.0]), dt)
            self._last = float(x[0])
        b, a, dt = self._filter
        v = np.diff(x, prepend=self._last) / dt
        v, self._zi = scipy.signal.lfilter(b, a, v, zi=self._zi)
        self._last = float(x[-1])
        self.samples += x.size
        self._range = (min(self._range[0], float(x.min())), max(self._range[1], float(x.max())))
        index = self.histogram.add(np.abs(v))
        for row, sel in ((0, v > 0), (1, v < 0)):
            idx, pos = index[sel], x[sel]
            np.add.at(self._counts[row], idx, 1)
            np.minimum.at(self._low[row], idx, pos)
            np.maximum.at(self._high[row], idx, pos)

    def result(self) -> FeedMotion:
        """Return the feed motion of what was added.

        Raises
        ------
        ValueError
            If the table does not move (fewer than 3 samples or less than 10 µm travel).
        """
        travel = self._range[1] - self._range[0] if self.samples else 0.0
        if self.samples < 3 or travel < _MIN_TRAVEL:
            raise ValueError(f"{self.label or 'trace'}: the table does not move"
                             f" (travel {travel * 1e6:.3g} µm)")
        hist = self.histogram
        top = hist.percentile(_FEED_PERCENTILE)
        feed = hist.percentile(50.0, start=int(hist.bins(np.array([0.5 * top]))[0]))
        first = int(hist.bins(np.array([self.speed_fraction * top]))[0])
        at_feed = int(hist.counts[first:].sum())
        ranges = {}
        for row, direction in ((0, 1), (1, -1)):
            count = int(self._counts[row, first:].sum())
            if count and count >= max(10, _MIN_DIRECTION_SHARE * at_feed):
                ranges[direction] = (float(self._low[row, first:].min()),
                                     float(self._high[row, first:].max()))
        return FeedMotion(feed, ranges)


def feed_motion(
    trace: Trace,
    *,
    velocity_cutoff: float = DEFAULT_DESIGN.velocity_cutoff,
    speed_fraction: float = DEFAULT_DESIGN.speed_fraction,
) -> FeedMotion:
    """Feed speed and the positions passed at feed, per direction, of one trace.

    The trace through a :class:`FeedTracker` as one chunk (the same result as any chunking).
    Raises ``ValueError`` if the table does not move.
    """
    tracker = FeedTracker(velocity_cutoff=velocity_cutoff, speed_fraction=speed_fraction)
    tracker.add(trace)
    if not len(trace):
        tracker.label = trace.meta.source or "trace"
    return tracker.result()


def check_idle_trajectory(traces: Sequence[Trace]) -> list[FeedMotion]:
    """Refuse idle runs that do not repeat one trajectory; return each run's feed motion.

    See :func:`check_feed_motions`; the ``ValueError`` names the runs (``meta.source``).
    """
    if not traces:
        raise ValueError("no idle runs given")
    labels = [t.meta.source or f"run {i + 1}" for i, t in enumerate(traces)]
    check_sample_periods(labels, [t.sample_period for t in traces])
    return check_feed_motions(labels, [feed_motion(t) for t in traces])


def check_sample_periods(labels: Sequence[str], periods: Sequence[float]) -> None:
    """Refuse idle runs sampled at different periods [s] (``ValueError`` naming each)."""
    if not all(math.isclose(p, periods[0], rel_tol=1e-6) for p in periods):
        listing = ", ".join(f"{a} {p * 1e6:.6g} µs" for a, p in zip(labels, periods, strict=True))
        raise ValueError(f"the idle runs are sampled at different periods: {listing}")


def check_feed_motions(labels: Sequence[str], motions: Sequence[FeedMotion]) -> list[FeedMotion]:
    """Refuse idle runs whose feed motions do not repeat one trajectory; return the motions.

    They must move in the same directions, pass overlapping positions at feed
    (:data:`TRAJECTORY_OVERLAP`) at feed speeds within :data:`FEED_TOLERANCE` (and be
    sampled alike: :func:`check_sample_periods`). The ``ValueError`` names the runs
    (``labels``) and how they differ.
    """
    if not motions:
        raise ValueError("no idle runs given")
    directions = [sorted(m.ranges) for m in motions]
    if any(d != directions[0] for d in directions):
        listing = ", ".join(f"{a} {_directions(d)}" for a, d in zip(labels, directions,
                                                                      strict=True))
        raise ValueError(f"the idle runs do not share a trajectory: {listing}")
    for direction in directions[0]:
        spans = [m.ranges[direction] for m in motions]
        overlap = min(s[1] for s in spans) - max(s[0] for s in spans)
        shortest = min(s[1] - s[0] for s in spans)
        if overlap < TRAJECTORY_OVERLAP * shortest:
            listing = ", ".join(f"{a} [{s[0] * 1e3:.3f}, {s[1] * 1e3:.3f}] mm"
                                for a, s in zip(labels, spans, strict=True))
            raise ValueError(
                "the idle runs do not share a trajectory: towards"
                f" {DIRECTION_LABEL[direction]} they pass different positions at feed: {listing}"
            )
    feeds = [m.feed_speed for m in motions]
    if max(feeds) > (1.0 + FEED_TOLERANCE) * min(feeds):
        listing = ", ".join(f"{a} {f * 1e3:.3g} mm/s" for a, f in zip(labels, feeds,
                                                                        strict=True))
        raise ValueError(f"the idle runs do not share a trajectory: feed speeds differ by more"
                         f" than {FEED_TOLERANCE:.0%}: {listing}")
    return list(motions)


def _directions(directions: list[int]) -> str:
    return "moves towards " + " and ".join(DIRECTION_LABEL[d] for d in directions)
