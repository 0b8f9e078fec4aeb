"""Batch jobs of ``cutforce estimate``: one input, one output file, one summary per task.

:func:`run_estimate` is the task :mod:`cutforce.batch` runs; it and its :class:`EstimateJob`
and :class:`EstimateSummary` are picklable by reference (top-level names of this module).
:func:`output_paths` names the output file of each input.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cutforce.estimation.design import EstimatorSettings
from cutforce.estimation.estimates import OUTPUT_SUFFIXES, EstimateWriter
from cutforce.estimation.estimator import StreamingEstimator
from cutforce.estimation.motion import FEED_TOLERANCE, FeedTracker
from cutforce.estimation.reading import read_trace
from cutforce.evaluation.streaming import StreamingScore
from cutforce.friction.map import FrictionMap
from cutforce.io import open_trace
from cutforce.io.prefetch import read_ahead
from cutforce.io.readers import DEFAULT_CHUNK_SIZE
from cutforce.machine import Machine
from cutforce.observers import ForceEstimate
from cutforce.stage import StageParameters
from cutforce.trace import Trace

__all__ = ["EstimateJob", "EstimateSummary", "TraceEstimate", "estimate_file",
           "feed_speed_warning", "output_paths", "run_estimate"]  # fmt: skip


@dataclass(frozen=True)
class EstimateJob:
    """One input of ``cutforce estimate``: everything a worker needs (picklable).

    Parameters
    ----------
    source, output : Path
        Input trace and output file (``.csv`` or ``.parquet``).
    machine : Machine
        For the ``[signals]`` mapping.
    stage : StageParameters
        The stage.
    settings : EstimatorSettings
        Method, lag compensation, design, catalog encoder resolutions.
    friction : FrictionMap, optional
        Friction map (checked with
        :func:`~cutforce.estimation.friction.check_friction` beforehand).
    provenance : dict
        JSON-serialisable facts for the Parquet metadata (stage and friction files).
    resample : {"hold", "linear"}, optional
        Bring mapped channels of different sample periods onto the finest one (recorded
        in the Parquet metadata); None refuses them.
    chunk_size : int
        About how many samples are read, estimated and written at a time.
    """

    source: Path
    output: Path
    machine: Machine
    stage: StageParameters
    settings: EstimatorSettings
    friction: FrictionMap | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    resample: str | None = None
    chunk_size: int = DEFAULT_CHUNK_SIZE


@dataclass(frozen=True)
class EstimateSummary:
    """What ``cutforce estimate`` reports per input.

    Parameters
    ----------
    source, output : str
        Input and output files.
    samples, valid : int
        Samples, and how many of them are valid.
    force_mean, force_peak : float
        Mean and peak |F| over valid samples [N] (NaN if none).
    error_std : float
        Against the reference [N], see
        :func:`~cutforce.evaluation.score` (NaN without reference).
    has_reference : bool
        The input has ``force_measured``.
    delay : float
        Removed delay [s].
    warnings : tuple of str
        For the user (e.g. a feed speed other than the friction map's).
    """

    source: str
    output: str
    samples: int
    valid: int
    force_mean: float
    force_peak: float
    error_std: float
    has_reference: bool
    delay: float
    warnings: tuple[str, ...] = ()


def run_estimate(job: EstimateJob) -> EstimateSummary:
    """Read one input, estimate its force, write the output, summarise (a batch task).

    Streamed: the input's chunks (:func:`~cutforce.io.open_trace`) go through a
    :class:`~cutforce.estimation.estimator.StreamingEstimator` into an
    :class:`~cutforce.estimation.estimates.EstimateWriter`, the summary is a
    :class:`~cutforce.evaluation.streaming.StreamingScore` and the feed a
    :class:`~cutforce.estimation.motion.FeedTracker`, so memory holds a few chunks whatever
    the input's length. The output is complete or absent: a failing input leaves neither
    the file nor a temporary one. Errors are ``ValueError`` or ``OSError`` with one line
    naming the input (or output) file.
    """
    made = None if job.friction is None else job.friction.feed_speed
    tracker = FeedTracker() if made is not None else None
    estimator = StreamingEstimator(job.stage, job.friction, job.settings)
    scores = StreamingScore()
    stream = open_trace(job.source, job.machine.signals, resample=job.resample,
                        chunk_size=job.chunk_size, screw_lead=job.machine.screw_lead)
    meta: dict[str, Any] = {"source": str(job.source),
                            "source_absolute": os.path.abspath(job.source), **job.provenance}
    with EstimateWriter(job.output, meta) as writer:
        for chunk in read_ahead(stream):  # the next chunk is parsed while this one works
            if not writer.rows and "resample" in chunk.meta.extra:
                writer.meta["resample"] = chunk.meta.extra["resample"]
            chunk = chunk.without_truth()
            if tracker is not None:
                tracker.add(chunk)
            estimate = estimator.process(chunk)
            scores.add(estimate)
            writer.write(estimate)
        if not scores.valid:
            raise ValueError(
                f"{job.source}: no valid estimate in {scores.samples} samples (too short for"
                " the observer's start-up, or never moving at the friction map's feed)"
            )
    warning = None if tracker is None else feed_speed_warning(tracker, job.friction, job.source)
    warnings = [] if warning is None else [warning]
    score = scores.result()
    return EstimateSummary(
        source=str(job.source), output=str(job.output), samples=scores.samples,
        valid=scores.valid, force_mean=score.force_mean, force_peak=score.force_peak,
        error_std=score.error_std, has_reference=bool(scores.has_reference),
        delay=estimator.delay, warnings=tuple(warnings),
    )


def feed_speed_warning(
    tracker: FeedTracker, friction: FrictionMap | None, source: str | os.PathLike[str]
) -> str | None:
    """Return the warning for a trace moving at another feed than its friction map's.

    Parameters
    ----------
    tracker : FeedTracker
        Fed the whole trace.
    friction : FrictionMap, optional
        The map (None, or one without a feed speed: no warning).
    source : path-like
        The trace's file, for the message.

    Returns
    -------
    str or None
        One line, if the feeds differ by more than
        :data:`~cutforce.estimation.motion.FEED_TOLERANCE`.
    """
    made = None if friction is None else friction.feed_speed
    if made is None:
        return None
    try:
        speed = tracker.result().feed_speed
    except ValueError:
        return None
    if math.isfinite(speed) and abs(speed / made - 1.0) > FEED_TOLERANCE:
        return (f"{source}: the table moves at {speed * 1e3:.3g} mm/s, the friction map was"
                f" made at {made * 1e3:.3g} mm/s (friction changes with speed)")
    return None


@dataclass(frozen=True)
class TraceEstimate:
    """One input estimated in memory (:func:`estimate_file`).

    Parameters
    ----------
    trace : Trace
        What was logged (read with the machine file, ``force_true`` dropped).
    estimate : ForceEstimate
        Its force estimate.
    warnings : tuple of str
        For the user (a feed other than the friction map's).
    """

    trace: Trace
    estimate: ForceEstimate
    warnings: tuple[str, ...] = ()


def estimate_file(
    source: str | os.PathLike[str],
    machine: Machine,
    stage: StageParameters,
    settings: EstimatorSettings,
    friction: FrictionMap | None = None,
    resample: str | None = None,
) -> TraceEstimate:
    """Read one input and estimate its force as :func:`run_estimate` does, in memory.

    The same reading (``machine.signals``, ``force_true`` dropped), estimator and feed check
    as ``cutforce estimate``, for callers that need the whole estimate with the logged
    trace (the monitors need the table position).

    Parameters
    ----------
    source : path-like
        A cutforce trace or a CNC export.
    machine, stage, settings, friction, resample
        As in :class:`EstimateJob`.

    Returns
    -------
    TraceEstimate

    Raises
    ------
    ValueError
        One line naming the file (and the column or row), also when no sample is valid.
    """
    trace = read_trace(source, machine, resample=resample)
    estimate = StreamingEstimator(stage, friction, settings).process(trace)
    if not estimate.valid.any():
        raise ValueError(
            f"{source}: no valid estimate in {len(estimate)} samples (too short for the"
            " observer's start-up, or never moving at the friction map's feed)"
        )
    tracker = FeedTracker()
    tracker.add(trace)
    warning = feed_speed_warning(tracker, friction, source)
    return TraceEstimate(trace, estimate, () if warning is None else (warning,))


def output_paths(
    inputs: Sequence[Path], output: Path, fmt: str = "parquet"
) -> tuple[list[Path], bool]:
    """Output file of each input: ``output`` itself, or ``output/<stem>.force.<fmt>``.

    ``output`` is a file for one input if it ends in ``.csv`` or ``.parquet`` (and is not
    an existing folder), else a folder. Returns the outputs and whether it is a folder.
    A ``ValueError`` refuses a file name for several inputs, any other suffix unless the
    folder exists (``-o force.txt`` is a typo, not a folder to create), two inputs that
    would write the same file, and an output that is its own input.
    """
    as_file = output.suffix.lower() in OUTPUT_SUFFIXES and not output.is_dir()
    if not as_file and output.suffix and not output.is_dir():
        raise ValueError(f"{output}: an estimate file must end in"
                         f" {' or '.join(sorted(OUTPUT_SUFFIXES))}; a folder for the outputs"
                         " must exist already if its name has a suffix")  # fmt: skip
    if as_file and len(inputs) > 1:
        raise ValueError(f"{output}: {len(inputs)} inputs need a folder for -o, not a file name")
    paths = [output] if as_file else [output / f"{p.stem}.force.{fmt}" for p in inputs]
    seen: dict[Path, Path] = {}
    for source, target in zip(inputs, paths, strict=True):
        key = Path(os.path.abspath(target))
        if key in seen:
            raise ValueError(f"{seen[key]} and {source} would both write {target}: rename one")
        seen[key] = source
        if key == Path(os.path.abspath(source)):
            raise ValueError(f"{target}: the output would overwrite its input")
    return paths, not as_file
