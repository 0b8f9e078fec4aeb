"""Where and how fast a trace moves at feed, and the check that idle runs repeat one trajectory.

A foreign trace has no feed rate in its metadata: :func:`feed_motion` takes the feed from the
smoothed speed (99th percentile), :func:`check_idle_trajectory` compares the runs of a
friction map by their cruise values. ``cutforce estimate`` warns when a trace's feed differs
from its friction map's by more than :data:`FEED_TOLERANCE`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import scipy.signal

from cutforce.estimation.design import DEFAULT_DESIGN
from cutforce.friction.provenance import DIRECTION_LABEL, FeedMotion
from cutforce.trace import Trace

__all__ = ["FEED_TOLERANCE", "TRAJECTORY_OVERLAP", "check_idle_trajectory", "feed_motion"]

TRAJECTORY_OVERLAP = 0.5
"""Idle runs share a trajectory if, per direction, the positions all runs pass at feed
overlap by at least this fraction of the shortest run's range."""
FEED_TOLERANCE = 0.2
"""Largest relative spread of feed speeds among idle runs, and between the map and a trace
(a warning there): friction changes with speed."""

_FEED_PERCENTILE = 99.0
_MIN_TRAVEL = 10e-6  # m: a run that travels less does not move
_MIN_DIRECTION_SHARE = 0.05


def feed_motion(
    trace: Trace,
    *,
    velocity_cutoff: float = DEFAULT_DESIGN.velocity_cutoff,
    speed_fraction: float = DEFAULT_DESIGN.speed_fraction,
) -> FeedMotion:
    """Feed speed and the positions passed at feed, per direction, of one trace.

    The velocity is the backward difference of ``table_position`` through the first-order
    low-pass (``velocity_cutoff`` [Hz]) the observers use for the friction direction;
    "at feed" is at least ``speed_fraction`` of the feed speed. Raises ``ValueError`` if
    the table does not move.
    """
    x = trace.table_position
    label = trace.meta.source or "trace"
    travel = float(np.ptp(x)) if x.size else 0.0
    if x.size < 3 or travel < _MIN_TRAVEL:
        raise ValueError(f"{label}: the table does not move (travel {travel * 1e6:.3g} µm)")
    dt = trace.sample_period
    v = np.diff(x, prepend=x[0]) / dt
    beta = 1.0 - math.exp(-2.0 * math.pi * velocity_cutoff * dt)
    v = scipy.signal.lfilter([beta], [1.0, beta - 1.0], v, zi=[0.0])[0]  # starts at rest
    speed = np.abs(v)
    top = float(np.percentile(speed, _FEED_PERCENTILE))
    feed = float(np.median(speed[speed >= 0.5 * top]))
    at_feed = speed >= speed_fraction * top
    ranges = {}
    for direction in (1, -1):
        sel = at_feed & (np.sign(v) == direction)
        if np.count_nonzero(sel) >= max(10, _MIN_DIRECTION_SHARE * np.count_nonzero(at_feed)):
            ranges[direction] = (float(x[sel].min()), float(x[sel].max()))
    return FeedMotion(feed, ranges)


def check_idle_trajectory(traces: Sequence[Trace]) -> list[FeedMotion]:
    """Refuse idle runs that do not repeat one trajectory; return each run's feed motion.

    They must be sampled alike, move in the same directions, pass overlapping positions at
    feed (:data:`TRAJECTORY_OVERLAP`) at feed speeds within :data:`FEED_TOLERANCE`. The
    ``ValueError`` names the runs (``meta.source``) and how they differ.
    """
    if not traces:
        raise ValueError("no idle runs given")
    labels = [t.meta.source or f"run {i + 1}" for i, t in enumerate(traces)]
    periods = [t.sample_period for t in traces]
    if not all(math.isclose(p, periods[0], rel_tol=1e-6) for p in periods):
        listing = ", ".join(f"{a} {p * 1e6:.6g} µs" for a, p in zip(labels, periods, strict=True))
        raise ValueError(f"the idle runs are sampled at different periods: {listing}")
    motions = [feed_motion(t) for t in traces]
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
    return motions


def _directions(directions: list[int]) -> str:
    return "moves towards " + " and ".join(DIRECTION_LABEL[d] for d in directions)
