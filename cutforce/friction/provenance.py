"""How a friction map was made: the estimator it serves and the idling runs it came from.

A map holds what *its* observer outputs while idling (T̂_fric/R + F̂_fric through that
method, lag-compensation setting and low-pass), so it serves only the same method and lag
setting; its feed matters because friction changes with speed. :class:`FrictionProvenance`
records all of it with types; :mod:`cutforce.friction.files` writes and reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["DIRECTION_LABEL", "FeedMotion", "FrictionProvenance"]

DIRECTION_LABEL: dict[int, str] = {1: "+x", -1: "-x"}
"""Name of each direction of travel (+1, −1), in messages and files."""


@dataclass(frozen=True)
class FeedMotion:
    """Where and how fast a trace moves at feed.

    Parameters
    ----------
    feed_speed : float
        [m/s]: median of the smoothed table speed where it exceeds half its 99th
        percentile (the cruise speed, robust to the speed ripple of cutting).
    ranges : dict of int to (float, float)
        Direction (+1, −1) → positions [m] passed at feed (see
        :func:`cutforce.estimation.feed_motion`).
    """

    feed_speed: float
    ranges: dict[int, tuple[float, float]] = field(default_factory=dict)

    @property
    def directions(self) -> tuple[int, ...]:
        """Directions of travel at feed, +1 before −1."""
        return tuple(d for d in (1, -1) if d in self.ranges)


@dataclass(frozen=True)
class FrictionProvenance:
    """The facts of how one friction map was made.

    Parameters
    ----------
    method : str
        Observer that produced the idling curves (the estimate must use the same).
    lag_compensation : bool
        Its phase-lag compensation setting (the estimate must use the same).
    cutoff, order : float or None, int or None
        Its low-pass [Hz] and order (None: not recorded).
    motor_resolution, table_resolution : float or None
        Catalog encoder resolutions the observer was given [rad, m] (model-based methods).
    speed_fraction : float
        Idling samples were binned where the smoothed speed was at least this fraction of
        the run's feed.
    apply_fraction : float
        The map applies down to this fraction of the slowest kept feed.
    min_samples : int
        Fewest samples for a bin of one run to count.
    feed_speeds : tuple of float
        Per run, in the order given: the feed [m/s] its binning used (``|meta.feed_rate|``,
        else the 99th percentile of the smoothed speed of its valid samples).
    motions : tuple of FeedMotion
        Feed speed and positions at feed of every run, in the order given (empty when the
        runs were not checked, e.g. an old file that did not record them).
    inputs : tuple of str
        The idling runs' files (or labels), in the order given.
    stage : str
        The stage the observer used (stage file or its source).
    stage_fingerprint : str
        Hash of the stage values (:func:`cutforce.estimation.stage_fingerprint`); "" if
        not recorded.
    sample_period : float or None
        Sample period of the runs [s].
    filled_bins : int
        Interior bins without data in some kept run, filled by interpolation.
    version : str
        cutforce version that made the map ("" if not recorded).
    resample : tuple of str
        Per run, how the reader brought channels of different sample periods onto one
        (``"hold"``, ``"linear"``; ``""`` where it did not; empty when not recorded).
    """

    method: str
    lag_compensation: bool = True
    cutoff: float | None = None
    order: int | None = None
    motor_resolution: float | None = None
    table_resolution: float | None = None
    speed_fraction: float = 0.8
    apply_fraction: float = 0.25
    min_samples: int = 10
    feed_speeds: tuple[float, ...] = ()
    motions: tuple[FeedMotion, ...] = ()
    inputs: tuple[str, ...] = ()
    stage: str = ""
    stage_fingerprint: str = ""
    sample_period: float | None = None
    filled_bins: int = 0
    version: str = ""
    resample: tuple[str, ...] = ()

    def feed_speed(self, discarded: int = 0) -> float | None:
        """Mean feed speed [m/s] of the kept runs (all runs if none is kept), None if unknown.

        The cruise speed of :attr:`motions` (what :func:`cutforce.estimation.feed_motion`
        gives for any trace, so a map and a trace compare alike); the binning feeds for a
        map whose runs were not checked.

        Parameters
        ----------
        discarded : int
            Leading (warm-up) runs left out of the map.
        """
        feeds = [m.feed_speed for m in self.motions] or list(self.feed_speeds)
        if not feeds:
            return None
        kept = feeds[discarded:] or feeds
        return float(np.mean(np.abs(kept)))
