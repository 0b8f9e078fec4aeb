"""Friction maps from idling runs (paper Section 4.2), and which map serves which estimate.

:func:`build_friction_map` runs the estimate's own observer, without friction compensation,
over idling runs of the cutting trajectory: at constant feed and without cutting its output
is the total friction T̂_fric/R + F̂_fric. Binning: each output is paired with the position
and smoothed velocity the observer used for it, delayed by the LPF's low-frequency group
delay (whole samples) so that the filtered force is binned where it acted. Kept samples are
those the observer marks valid and where the smoothed table velocity (first-order low-pass,
``velocity_cutoff``) is at least ``speed_fraction`` of the run's feed speed; its sign is
the direction. Positions are binned on one uniform grid (``position_start + i·bin_width``);
a run's curve is the mean force per bin (bins with fewer than ``min_samples`` samples are
empty). The map is the mean of the kept runs' curves over the bins every kept run covers;
interior gaps are filled linearly.

:func:`check_friction` refuses a map made for another method or lag setting,
:func:`select_friction` picks the map made for an estimator among several.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cutforce._version import __version__
from cutforce.estimation.design import DEFAULT_SETTINGS, DISCARD_RUNS, EstimatorSettings
from cutforce.estimation.motion import FEED_TOLERANCE, check_idle_trajectory
from cutforce.friction.map import FrictionMap
from cutforce.friction.provenance import FrictionProvenance
from cutforce.observers import make_observer
from cutforce.stage import StageParameters
from cutforce.trace import Trace

__all__ = [
    "FrictionChoice", "build_friction_map", "check_friction", "friction_maps",
    "select_friction", "stage_fingerprint",
]  # fmt: skip


def stage_fingerprint(stage: StageParameters) -> str:
    """Short hash of the stage values (``source`` left out), to recognise a stage again."""
    values = {k: v for k, v in stage.to_dict().items() if k != "source"}
    text = json.dumps(values, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def build_friction_map(
    traces: Sequence[Trace],
    stage: StageParameters,
    settings: EstimatorSettings = DEFAULT_SETTINGS,
    *,
    discard: int = DISCARD_RUNS,
    stage_label: str = "",
    **observer_options: Any,
) -> FrictionMap:
    """Build the friction map for ``settings`` from idling runs of the cutting trajectory.

    Parameters
    ----------
    traces : sequence of Trace
        Idling runs (no cutting) in the order they were made; they must repeat one
        trajectory (:func:`~cutforce.estimation.motion.check_idle_trajectory`).
    stage : StageParameters
        The stage the estimate will use.
    settings : EstimatorSettings
        Method, lag setting and design of the estimate the map will serve; the design
        gives bin width, speed thresholds and velocity cutoff.
    discard : int
        Leading (warm-up) runs left out of the mean (paper: 2 of 5).
    stage_label : str
        Name of the stage (its file) for the provenance; default ``stage.source``.
    **observer_options
        Further options of the observer (e.g. a ``chain`` for ``"kalman"``), on top of
        ``settings.observer_options()``.

    Returns
    -------
    FrictionMap
        With its provenance: method, lag setting, LPF, each run's feed motion, inputs,
        stage and its fingerprint.

    Raises
    ------
    ValueError
        If the runs do not share one trajectory, do not move, or too few remain.
    """
    traces = list(traces)
    design = settings.design
    if discard < 0:
        raise ValueError(f"discard must be >= 0, got {discard}")
    if len(traces) <= discard:
        raise ValueError(f"{len(traces)} idling runs given but {discard} are to be"
                         " discarded: at least one must remain")
    for bad in ("friction", "sample_period", "velocity_cutoff"):
        if bad in observer_options:
            raise ValueError(f"observer option {bad!r} is set by build_friction_map")
    motions = check_idle_trajectory(traces)
    options = {**settings.observer_options(), **observer_options}

    samples, thresholds, feeds = [], [], []
    for trace in traces:
        obs = make_observer(settings.method, stage, sample_period=trace.sample_period,
                            velocity_cutoff=design.velocity_cutoff, **options)
        est, position, velocity = obs._estimate_with_motion(trace)
        # the LPF output lags its input: bin it at the position it describes
        lag = round(obs.lpf_group_delay / trace.sample_period)
        if lag:
            position = np.concatenate([np.full(lag, position[0]), position[:-lag]])
            velocity = np.concatenate([np.full(lag, velocity[0]), velocity[:-lag]])
        speed = np.abs(velocity)
        if trace.meta.feed_rate:
            feed = abs(float(trace.meta.feed_rate))
        else:
            feed = float(np.percentile(speed[est.valid], 99)) if est.valid.any() else 0.0
        if not feed > 0:
            raise ValueError(f"idling run {len(samples) + 1} does not move")
        keep = est.valid & (speed >= design.speed_fraction * feed)
        samples.append((position[keep], est.force[keep], np.sign(velocity[keep])))
        thresholds.append(design.speed_fraction * feed)
        feeds.append(feed)

    x0, curves = _binned(samples, design.bin_width, design.min_samples)
    mean, filled = _mean_curve(curves[discard:])
    diff = curves - mean[None]
    deviation = np.array([
        float(np.sqrt(np.nanmean(d ** 2))) if np.isfinite(d).any() else math.nan
        for d in diff
    ])
    run_ids = tuple(
        int(t.meta.run) if t.meta.run is not None else i + 1 for i, t in enumerate(traces)
    )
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
        inputs=tuple(t.meta.source or "" for t in traces),
        stage=stage_label or stage.source,
        stage_fingerprint=stage_fingerprint(stage),
        sample_period=traces[0].sample_period,
        filled_bins=filled,
        version=__version__,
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


def _binned(
    samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]], bin_width: float, min_samples: int
) -> tuple[float, np.ndarray]:
    """Left edge of bin 0 and each run's mean force per bin, shape (n_runs, 2, n_bins)."""
    all_pos = np.concatenate([s[0] for s in samples])
    if all_pos.size == 0:
        raise ValueError("no idling sample moves at the feed speed")
    x0 = math.floor(all_pos.min() / bin_width) * bin_width
    n_bins = math.floor((all_pos.max() - x0) / bin_width) + 1
    curves = np.full((len(samples), 2, n_bins), np.nan)
    for r, (pos, force, sign) in enumerate(samples):
        idx = np.clip(((pos - x0) / bin_width).astype(np.int64), 0, n_bins - 1)
        for row, s in ((0, 1.0), (1, -1.0)):
            sel = sign == s
            counts = np.bincount(idx[sel], minlength=n_bins)
            sums = np.bincount(idx[sel], weights=force[sel], minlength=n_bins)
            ok = counts >= min_samples
            curves[r, row, ok] = sums[ok] / counts[ok]
    return x0, curves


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
