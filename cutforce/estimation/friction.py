"""Friction maps from idling runs (paper Section 4.2), and which map serves which estimate.

:func:`build_friction_map` runs the estimate's own observer, without friction compensation,
over idling runs of the cutting trajectory: at constant feed and without cutting its output
is the total friction T̂_fric/R + F̂_fric. Binning: each output is paired with the position
and smoothed velocity the observer used for it, delayed by the LPF's low-frequency group
delay (whole samples) so that the filtered force is binned where it acted. Kept samples are
those the observer marks valid and where the smoothed table velocity (first-order low-pass,
``velocity_cutoff``) is at least ``speed_fraction`` of the run's feed speed; its sign is
the direction. A run's feed is the trace's stated feed rate, else the slowest feed it holds
(the 10th percentile of its moving speeds): a program with feed overrides is mapped at all
its feeds, not only at the fastest. Positions are binned on one uniform grid
(``position_start + i·bin_width``); a run's curve is the mean force per bin (bins with
fewer than ``min_samples`` samples are empty). The map is the mean of the kept runs'
curves over the bins every kept run covers; interior gaps are filled linearly. Each run is
read as a stream, in two passes (three where its feed must be measured), so memory does not
grow with a run; a trace in memory is a stream of one chunk and gives the same map.

:func:`check_friction` refuses a map made for another method or lag setting,
:func:`select_friction` picks the map made for an estimator among several.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cutforce._version import __version__
from cutforce.estimation.design import DEFAULT_SETTINGS, DISCARD_RUNS, EstimatorSettings
from cutforce.estimation.motion import (
    FEED_TOLERANCE,
    FeedTracker,
    SpeedHistogram,
    check_feed_motions,
    check_sample_periods,
)
from cutforce.friction.map import FrictionMap
from cutforce.friction.provenance import FrictionProvenance
from cutforce.observers import ForceObserver, ObserverOutput, make_observer
from cutforce.observers._kernel import OK
from cutforce.stage import StageParameters
from cutforce.trace import Trace, TraceMeta

__all__ = [
    "FrictionChoice", "RunSource", "build_friction_map", "check_friction", "friction_maps",
    "select_friction", "stage_fingerprint",
]  # fmt: skip


def stage_fingerprint(stage: StageParameters) -> str:
    """Short hash of the stage values (``source`` left out), to recognise a stage again."""
    values = {k: v for k, v in stage.to_dict().items() if k != "source"}
    text = json.dumps(values, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


RunSource = Trace | Callable[[], Iterable[Trace]]
"""An idling run: a trace in memory, or a callable that opens it anew as a stream of chunks
(e.g. :class:`~cutforce.estimation.reading.TraceFile`), so that it can be read more than
once."""


def build_friction_map(
    traces: Sequence[RunSource],
    stage: StageParameters,
    settings: EstimatorSettings = DEFAULT_SETTINGS,
    *,
    discard: int = DISCARD_RUNS,
    stage_label: str = "",
    progress: Callable[[float], None] | None = None,
    **observer_options: Any,
) -> FrictionMap:
    """Build the friction map for ``settings`` from idling runs of the cutting trajectory.

    Each run is read as a stream of chunks, in memory that does not grow with it: a first
    pass gives its feed motion (the trajectory check), its feed (``|meta.feed_rate|``,
    else the slowest feed the run holds: the :data:`HELD_PERCENTILE` of the observer's
    smoothed speed where valid and at least ``apply_fraction`` of its 99th percentile, from
    a :class:`~cutforce.estimation.motion.SpeedHistogram`) and the range of the positions it
    keeps; runs without ``meta.feed_rate`` need a second pass for that range, once their
    feed is known; the last pass bins the kept samples on the grid all runs share. Every
    pass runs the same observer anew, so the map is the same for any chunking and for a
    trace in memory.

    Parameters
    ----------
    traces : sequence of Trace or callable
        Idling runs (no cutting) in the order they were made (:data:`RunSource`); they
        must repeat one trajectory
        (:func:`~cutforce.estimation.motion.check_feed_motions`).
    stage : StageParameters
        The stage the estimate will use.
    settings : EstimatorSettings
        Method, lag setting and design of the estimate the map will serve; the design
        gives bin width, speed thresholds and velocity cutoff.
    discard : int
        Leading (warm-up) runs left out of the mean (paper: 2 of 5).
    stage_label : str
        Name of the stage (its file) for the provenance; default ``stage.source``.
    progress : callable, optional
        Called with the share of the passes done (0..1) after each pass over a run.
    **observer_options
        Further options of the observer (e.g. a ``chain`` for ``"kalman"``), on top of
        ``settings.observer_options()``.

    Returns
    -------
    FrictionMap
        With its provenance: method, lag setting, LPF, each run's feed motion, inputs,
        resampling, stage and its fingerprint.

    Raises
    ------
    ValueError
        If the runs do not share one trajectory, do not move, or too few remain.
    """
    runs = [_IdleRun(source) for source in traces]
    design = settings.design
    if discard < 0:
        raise ValueError(f"discard must be >= 0, got {discard}")
    if not runs:
        raise ValueError("no idle runs given")
    if len(runs) <= discard:
        raise ValueError(f"{len(runs)} idling runs given but {discard} are to be"
                         " discarded: at least one must remain")
    for bad in ("friction", "sample_period", "velocity_cutoff"):
        if bad in observer_options:
            raise ValueError(f"observer option {bad!r} is set by build_friction_map")
    options = {**settings.observer_options(), **observer_options}

    def observer_of(period: float) -> ForceObserver:
        return make_observer(settings.method, stage, sample_period=period,
                             velocity_cutoff=design.velocity_cutoff, **options)

    passes = 3 * len(runs)  # at most; known after the first pass over every run
    done = 0

    def step() -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done / passes)

    for run in runs:
        run.survey(observer_of, design.velocity_cutoff, design.speed_fraction,
                   design.apply_fraction)
        step()
    passes = done + len(runs) + sum(not r.feed_known for r in runs)
    labels = [run.meta.source or f"run {i + 1}" for i, run in enumerate(runs)]
    check_sample_periods(labels, [r.period for r in runs])
    motions = check_feed_motions(labels, [r.tracker.result() for r in runs])
    for k, run in enumerate(runs, start=1):
        if not run.feed > 0:
            raise ValueError(f"idling run {k} does not move")
        if not run.feed_known:
            run.kept_range(observer_of, design.speed_fraction)
            step()
    low = min(r.low for r in runs)
    if not math.isfinite(low):
        raise ValueError("no idling sample moves at the feed speed")
    x0 = math.floor(low / design.bin_width) * design.bin_width
    n_bins = math.floor((max(r.high for r in runs) - x0) / design.bin_width) + 1
    curves = np.full((len(runs), 2, n_bins), np.nan)
    for r, run in enumerate(runs):
        curves[r] = run.curve(observer_of, design.speed_fraction, x0, design.bin_width,
                              n_bins, design.min_samples)
        step()
    mean, filled = _mean_curve(curves[discard:])
    diff = curves - mean[None]
    deviation = np.array([
        float(np.sqrt(np.nanmean(d ** 2))) if np.isfinite(d).any() else math.nan
        for d in diff
    ])
    run_ids = tuple(
        int(r.meta.run) if r.meta.run is not None else i + 1 for i, r in enumerate(runs)
    )
    feeds = [r.feed for r in runs]
    thresholds = [design.speed_fraction * f for f in feeds]
    provenance = FrictionProvenance(
        method=settings.method,
        lag_compensation=bool(options.get("lag_compensation", True)),
        cutoff=options.get("cutoff"),
        order=options.get("order"),
        motor_resolution=options.get("motor_resolution"),
        table_resolution=options.get("table_resolution"),
        speed_fraction=design.speed_fraction,
        apply_fraction=design.apply_fraction,
        min_samples=design.min_samples,
        feed_speeds=tuple(feeds),
        motions=tuple(motions),
        inputs=tuple(r.meta.source or "" for r in runs),
        stage=stage_label or stage.source,
        stage_fingerprint=stage_fingerprint(stage),
        sample_period=runs[0].period,
        filled_bins=filled,
        version=__version__,
        resample=tuple(r.resample for r in runs),
    )
    return FrictionMap(
        position_start=x0,
        bin_width=design.bin_width,
        positive=mean[0],
        negative=mean[1],
        min_speed=design.apply_fraction * min(feeds[discard:]),
        velocity_cutoff=design.velocity_cutoff,
        provenance=provenance,
        cover_speed=min(thresholds[discard:]),
        runs=run_ids,
        discarded=run_ids[:discard],
        per_run_deviation=deviation,
        run_curves=curves,
    )


class _IdleRun:
    """One idling run read pass by pass: its feed, the range it keeps, its binned curve.

    Each pass runs a new observer over the run's chunks and pairs every output with the
    position and smoothed velocity the observer used for it, delayed by the LPF's
    low-frequency group delay (whole samples, across chunk boundaries) so that the
    filtered force is binned where it acted.
    """

    def __init__(self, source: RunSource) -> None:
        self.source = source
        self.meta = TraceMeta(sample_period=1.0)
        self.period = math.nan
        self.tracker = FeedTracker()
        self.feed = math.nan
        self.feed_known = False  # from meta.feed_rate: the first pass keeps the range
        self.low, self.high = math.inf, -math.inf
        self.resample = ""

    def _chunks(self) -> Iterator[Trace]:
        return iter((self.source,)) if isinstance(self.source, Trace) else iter(self.source())

    def _outputs(
        self, observer_of: Callable[[float], ForceObserver]
    ) -> Iterator[tuple[Trace, ObserverOutput, np.ndarray, np.ndarray]]:
        """Yield each chunk, the observer's output, the lag-delayed position and speed."""
        observer = None
        lag = 0
        held: np.ndarray | None = None  # the last `lag` positions and velocities
        for chunk in self._chunks():
            if not len(chunk):
                continue
            if observer is None:
                observer = observer_of(chunk.sample_period)
                lag = round(observer.lpf_group_delay / chunk.sample_period)
            out = observer.process_detailed(chunk.current, chunk.motor_angle,
                                            chunk.table_position, motion=True)
            assert out.position is not None
            assert out.velocity is not None
            motion = np.stack([out.position, out.velocity])
            if lag:
                if held is None:
                    held = np.repeat(motion[:, :1], lag, axis=1)
                joined = np.concatenate([held, motion], axis=1)
                motion, held = joined[:, : len(chunk)], joined[:, len(chunk):]
            yield chunk, out, motion[0], motion[1]

    def survey(
        self, observer_of: Callable[[float], ForceObserver], velocity_cutoff: float,
        speed_fraction: float, moving_fraction: float,
    ) -> None:
        """First pass: feed motion, sample period, metadata, feed and (feed known) range."""
        tracker = FeedTracker(velocity_cutoff=velocity_cutoff, speed_fraction=speed_fraction)
        self.tracker = tracker
        histogram = SpeedHistogram()
        first = True
        for chunk, out, position, velocity in self._outputs(observer_of):
            if first:
                self.meta, self.period, first = chunk.meta, chunk.sample_period, False
                method = chunk.meta.extra.get("resample", {})
                self.resample = method.get("method", "") if isinstance(method, dict) else ""
                if chunk.meta.feed_rate:
                    self.feed = abs(float(chunk.meta.feed_rate))
            tracker.add(chunk)
            speed = np.abs(velocity)
            if math.isfinite(self.feed):
                self._extend(position, out.status == OK, speed, speed_fraction)
            else:
                histogram.add(speed[out.status == OK])
        if first:
            tracker.label = "idling run"
            return
        self.feed_known = math.isfinite(self.feed)
        if not self.feed_known:
            self.feed = _held_feed(histogram, moving_fraction)

    def _extend(self, position: np.ndarray, valid: np.ndarray, speed: np.ndarray,
                speed_fraction: float) -> None:
        kept = position[valid & (speed >= speed_fraction * self.feed)]
        if kept.size:
            self.low = min(self.low, float(kept.min()))
            self.high = max(self.high, float(kept.max()))

    def kept_range(
        self, observer_of: Callable[[float], ForceObserver], speed_fraction: float
    ) -> None:
        """Find the range of the kept positions (a second pass where the feed was not known)."""
        for _, out, position, velocity in self._outputs(observer_of):
            self._extend(position, out.status == OK, np.abs(velocity), speed_fraction)

    def curve(
        self, observer_of: Callable[[float], ForceObserver], speed_fraction: float,
        x0: float, bin_width: float, n_bins: int, min_samples: int,
    ) -> np.ndarray:
        """Last pass: the run's mean force per bin, shape (2, n_bins), NaN where too few.

        Sums are added in sample order (``np.add.at``), as one ``np.bincount`` over the
        whole run adds them, so the result does not depend on the chunking.
        """
        counts = np.zeros((2, n_bins), dtype=np.int64)
        sums = np.zeros((2, n_bins))
        for _, out, position, velocity in self._outputs(observer_of):
            keep = (out.status == OK) & (np.abs(velocity) >= speed_fraction * self.feed)
            pos, force, sign = position[keep], out.force[keep], np.sign(velocity[keep])
            idx = np.clip(((pos - x0) / bin_width).astype(np.int64), 0, n_bins - 1)
            for row, s in ((0, 1.0), (1, -1.0)):
                sel = sign == s
                counts[row] += np.bincount(idx[sel], minlength=n_bins)
                np.add.at(sums[row], idx[sel], force[sel])
        curve = np.full((2, n_bins), np.nan)
        ok = counts >= min_samples
        curve[ok] = sums[ok] / counts[ok]
        return curve


#: Percentile of a run's moving speeds taken as its feed where the trace does not state it:
#: the slowest feed the run holds (a program with feed overrides holds several, each for
#: far more than a tenth of its moving time; ramps between them are short).
HELD_PERCENTILE = 10.0


def _held_feed(histogram: SpeedHistogram, moving_fraction: float) -> float:
    """Return the slowest feed a run holds [m/s] (0 if it does not move).

    The :data:`HELD_PERCENTILE` of the speeds from ``moving_fraction`` of the fastest
    (its 99th percentile) on: rests and creeping left out.
    """
    top = histogram.percentile(99.0)
    if not (math.isfinite(top) and top > 0.0):
        return 0.0
    start = int(SpeedHistogram.bins(np.array([moving_fraction * top]))[0])
    return histogram.percentile(HELD_PERCENTILE, start)


def _mean_curve(kept: np.ndarray) -> tuple[np.ndarray, int]:
    """Mean of the kept runs' curves where all cover a bin, interior gaps filled linearly."""
    everywhere = np.all(np.isfinite(kept), axis=0)
    mean = np.where(everywhere, np.mean(np.where(everywhere, kept, 0.0), axis=0), np.nan)
    filled = 0
    for row in range(2):
        defined = np.flatnonzero(np.isfinite(mean[row]))
        if defined.size:
            inner = np.arange(defined[0], defined[-1] + 1)
            gaps = inner[~np.isfinite(mean[row, inner])]
            filled += int(gaps.size)
            mean[row, gaps] = np.interp(gaps, defined, mean[row, defined])
    if not np.isfinite(mean).any():
        raise ValueError("the kept idling runs share no position bin")
    return mean, filled


def friction_maps(
    idle: Sequence[Trace],
    stage: StageParameters,
    settings: EstimatorSettings,
    methods: Sequence[str],
    lag_settings: Sequence[bool],
    *,
    discard: int = DISCARD_RUNS,
    stage_label: str = "",
) -> dict[tuple[str, bool], FrictionMap]:
    """One map per (method, lag setting) from the same idling runs.

    Parameters
    ----------
    idle : sequence of Trace
        Idling runs in the order they were made.
    stage : StageParameters
        The stage.
    settings : EstimatorSettings
        Design and catalog encoder resolutions; method and lag setting are replaced by
        each of ``methods`` × ``lag_settings``.
    methods, lag_settings : sequence
        The estimators the maps are for.
    discard : int
        Leading (warm-up) runs left out.
    stage_label : str
        Name of the stage for the provenance.

    Returns
    -------
    dict of (str, bool) to FrictionMap
        Ordered by lag setting, then method.
    """
    return {
        (method, lag): build_friction_map(idle, stage, settings.with_method(method, lag),
                                          discard=discard, stage_label=stage_label)
        for lag in lag_settings
        for method in methods
    }


def check_friction(
    fmap: FrictionMap,
    settings: EstimatorSettings,
    stage: StageParameters,
    label: str = "friction map",
) -> list[str]:
    """Refuse a friction map made for another estimator; return warnings for lesser mismatches.

    A map holds what *its* observer outputs while idling (T̂_fric/R + F̂_fric through that
    method, lag setting and LPF), so a ``ValueError`` refuses another method or
    lag-compensation setting. Another LPF or another ``stage`` only warns: at constant feed
    they change the friction level little. ``label`` names the map file.
    """
    if fmap.method != settings.method:
        raise ValueError(
            f"{label}: the friction map was made with method {fmap.method!r}, the estimate uses"
            f" {settings.method!r}: build a map for it (cutforce friction --method"
            f" {settings.method}) or estimate with --method {fmap.method}"
        )
    lag = settings.lag_compensation
    if fmap.lag_compensation != lag:
        if lag:
            fix = ("estimate with --no-lag-compensation as well, or build the map again"
                   " without --no-lag-compensation")
        else:
            fix = ("estimate without --no-lag-compensation, or build the map again with"
                   " --no-lag-compensation")
        raise ValueError(
            f"{label}: the friction map was made {'without' if lag else 'with'} phase-lag"
            f" compensation but the estimate runs {'with' if lag else 'without'} it: {fix}"
        )
    warnings = []
    made, used = fmap.provenance, settings.design
    for key, recorded, wanted in (("cutoff", made.cutoff, used.cutoff),
                                  ("order", made.order, used.order)):
        if recorded is not None and recorded != wanted:
            warnings.append(f"{label}: made with observer {key} {recorded!r}, the"
                            f" estimate uses {wanted!r}")
    if made.stage_fingerprint and made.stage_fingerprint != stage_fingerprint(stage):
        warnings.append(f"{label}: made with other stage parameters"
                        f" ({made.stage or 'another stage'}); build it again with this stage"
                        " file if the stage was identified anew")
    return warnings


@dataclass(frozen=True)
class FrictionChoice:
    """A friction map and how it was chosen for one estimator.

    Parameters
    ----------
    friction : FrictionMap
        The map subtracted by the observer.
    label : str
        Where it came from (file name or description).
    note : str
        Lesser mismatches (another LPF or stage, :func:`check_friction`); "" when none.
    """

    friction: FrictionMap
    label: str
    note: str = ""


def select_friction(
    maps: Mapping[str, FrictionMap],
    method: str,
    lag_compensation: bool,
    feed: float | None,
) -> FrictionChoice | None:
    """Return the map made for this estimator, lag setting and feed speed, if there is one.

    A map serves only its own method and lag setting (:func:`check_friction`); friction
    changes with speed, so its feed must lie within
    :data:`~cutforce.estimation.motion.FEED_TOLERANCE` of the trace's, and of several such
    maps the one nearest in feed is taken (maps of neighbouring spindle speeds, e.g. 10 000
    and 12 000 min⁻¹, are both within the tolerance). A map or trace that does not record
    its feed matches any, after those that do.

    Parameters
    ----------
    maps : mapping of str to FrictionMap
        Label (file name) → map.
    method : str
        Estimator.
    lag_compensation : bool
        Its lag setting.
    feed : float or None
        The trace's feed speed [m/s].

    Returns
    -------
    FrictionChoice or None
        The nearest matching map; among equally near ones the first in the order given.
    """
    best: tuple[float, str, FrictionMap] | None = None
    for label, fm in maps.items():
        if fm.method != method or fm.lag_compensation != lag_compensation:
            continue
        mf = fm.feed_speed
        distance = math.inf if feed is None or mf is None else abs(mf - feed)
        if math.isfinite(distance) and distance > FEED_TOLERANCE * feed:
            continue
        if best is None or distance < best[0]:
            best = (distance, label, fm)
    return None if best is None else FrictionChoice(best[2], best[1])
