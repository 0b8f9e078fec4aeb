"""Traces through the observer: chunk by chunk (:class:`StreamingEstimator`) or whole.

The observer is built from the settings (:class:`~cutforce.estimation.design.EstimatorSettings`:
method, lag compensation, the design's LPF, catalog encoder resolutions), the stage and the
friction map, at the first chunk (its sample period), and sees only the logged signals
(``force_true`` is never read). :func:`estimate_force` is the streaming estimator fed the
whole trace as one chunk, so any chunking gives its result bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from cutforce.estimation.design import DEFAULT_SETTINGS, EstimatorSettings
from cutforce.friction.map import FrictionMap
from cutforce.observers import ForceEstimate, ForceObserver, make_observer
from cutforce.observers._kernel import OK
from cutforce.stage import StageParameters
from cutforce.trace import Trace

__all__ = ["StreamingEstimator", "estimate_force"]




class StreamingEstimator:
    """Estimate the cutting force of a stream of trace chunks, state carried between them.

    Each chunk's estimate has the chunk's length: its time stamps are ``chunk.time −
    delay`` (when the force acted), the reference ``force_measured`` is moved by the
    estimator's delay across chunk boundaries (NaN for the first ``delay`` samples of the
    stream), ``status`` and ``valid`` are per sample. Joined, the chunks' estimates equal
    :func:`estimate_force` of the joined trace bit for bit.

    Parameters
    ----------
    stage : StageParameters
        Catalog and identified values (the stage file).
    friction : FrictionMap, optional
        Friction map made for the same method and lag setting; without one the estimate
        includes the friction force.
    settings : EstimatorSettings
        Method, lag compensation, design (default: MEDOB with lag compensation).

    Attributes
    ----------
    observer_ : ForceObserver or None
        The observer, built at the first chunk.
    samples_ : int
        Samples estimated since the start (or :meth:`finish`).
    """

    def __init__(
        self,
        stage: StageParameters,
        friction: FrictionMap | None = None,
        settings: EstimatorSettings = DEFAULT_SETTINGS,
    ) -> None:
        self.stage = stage
        self.friction = friction
        self.settings = settings
        self.observer_: ForceObserver | None = None
        self.samples_ = 0
        self._tail: np.ndarray | None = None  # last `delay` reference samples
        self._has_reference: bool | None = None

    @property
    def delay(self) -> float:
        """Removed delay [s] (known after the first chunk)."""
        if self.observer_ is None:
            raise ValueError("the delay is known after the first chunk")
        return self.observer_.delay

    def process(self, chunk: Trace) -> ForceEstimate:
        """Estimate the force of the next chunk.

        Parameters
        ----------
        chunk : Trace
            The next samples of the stream (all chunks at one sample period, with or
            without ``force_measured`` alike).

        Returns
        -------
        ForceEstimate
            For the chunk's samples.

        Raises
        ------
        ValueError
            Naming the chunk's file (``meta.source``), e.g. when the table moves where the
            friction map has no value; the estimator is then left as before the call.
        """
        label = chunk.meta.source or "trace"
        try:
            return self._process(chunk)
        except ValueError as exc:
            raise ValueError(f"{label}: {' '.join(str(exc).split())}") from None

    def _process(self, chunk: Trace) -> ForceEstimate:
        observer = self.observer_
        if observer is None:
            observer = make_observer(self.settings.method, self.stage, friction=self.friction,
                                     sample_period=chunk.sample_period,
                                     **self.settings.observer_options())
        elif not math.isclose(chunk.sample_period, observer.sample_period, rel_tol=1e-9):
            raise ValueError(f"chunk sample_period {chunk.sample_period:g} s differs from the"
                             f" stream's {observer.sample_period:g} s")
        has_reference = chunk.force_measured is not None
        if self._has_reference is not None and has_reference != self._has_reference:
            raise ValueError("force_measured is in some chunks of the stream but not in others")
        out = observer.process_detailed(chunk.current, chunk.motor_angle, chunk.table_position)
        # only a chunk the observer took changes the stream's state
        self.observer_, self._has_reference = observer, has_reference
        measured = None
        if chunk.force_measured is not None:
            shift = observer.delay_samples
            if self._tail is None:
                self._tail = np.full(shift, np.nan)
            joined = np.concatenate([self._tail, chunk.force_measured])
            measured, self._tail = joined[: len(chunk)], joined[len(chunk):]
        self.samples_ += len(chunk)
        return ForceEstimate(
            time=chunk.time - observer.delay,
            force=out.force,
            method=observer.method,
            delay=observer.delay,
            valid=out.status == OK,
            force_measured=measured,
            sample_period=observer.sample_period,
            status=out.status,
            lpf_sos=observer.lpf_sos,
            friction_margin=out.margin,
        )

    def finish(self) -> int:
        """End the stream: return the samples estimated and start over at the next chunk."""
        samples = self.samples_
        self.observer_, self._tail, self._has_reference = None, None, None
        self.samples_ = 0
        return samples


def estimate_force(
    trace: Trace,
    stage: StageParameters,
    friction: FrictionMap | None = None,
    settings: EstimatorSettings = DEFAULT_SETTINGS,
) -> ForceEstimate:
    """Estimate the cutting force of one trace (``force_true`` is never read).

    The trace is one chunk through a :class:`StreamingEstimator`.

    Parameters
    ----------
    trace : Trace
        The logged signals (a reference ``force_measured`` is carried to the estimate).
    stage : StageParameters
        Catalog and identified values (the stage file).
    friction : FrictionMap, optional
        Friction map made for the same method and lag setting
        (:func:`~cutforce.estimation.friction.build_friction_map`); without one the
        estimate includes the friction force.
    settings : EstimatorSettings
        Method, lag compensation, design (default: MEDOB with lag compensation).

    Returns
    -------
    ForceEstimate

    Raises
    ------
    ValueError
        Naming the trace's file, e.g. when the table moves where (or in a direction) the
        friction map has no value.
    """
    return StreamingEstimator(stage, friction, settings).process(trace.without_truth())
