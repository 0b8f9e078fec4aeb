"""The per-chunk force estimate of the live view: :class:`ChunkEstimator`.

Its interface is that of ``cutforce.estimation.StreamingEstimator`` (``process(chunk:
Trace) -> ForceEstimate`` with delay-shifted time stamps, ``delay`` known after the first
chunk, ``finish()`` to start over), so the live pipeline is written against it; until that
estimator is in the library, this class implements the interface over the observers'
streaming ``process()``. It is the one place to change when it is: its body becomes
``StreamingEstimator``'s (or the class an alias of it).
"""

from __future__ import annotations

import math

import numpy as np

from cutforce.estimation.design import DEFAULT_SETTINGS, EstimatorSettings
from cutforce.friction.map import FrictionMap
from cutforce.observers import ForceEstimate, ForceObserver, make_observer
from cutforce.stage import StageParameters
from cutforce.trace import Trace

__all__ = ["ChunkEstimator"]

_VALID, _INVALID = 0, 1


class ChunkEstimator:
    """Estimate the force of a stream of trace chunks, state carried between them.

    Parameters
    ----------
    stage : StageParameters
        Catalog and identified values (the stage file).
    friction : FrictionMap, optional
        Made for the same method and lag setting; without one the estimate includes the
        friction force.
    settings : EstimatorSettings
        Method, lag compensation, design.

    Attributes
    ----------
    observer_ : ForceObserver or None
        Built at the first chunk (its sample period).
    samples_ : int
        Samples estimated since the start (or :meth:`finish`).

    Notes
    -----
    ``status`` of the returned estimates is 0 where valid and 1 elsewhere (the observers'
    ``process`` reports validity only); ``force_measured`` is not carried (the live view
    shows no reference). Joined, the chunks' forces and validity equal the batch estimate
    of the joined trace bit for bit (the observers are chunk-exact).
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
            The next samples of the stream, all chunks at one sample period.

        Returns
        -------
        ForceEstimate
            For the chunk's samples; ``time`` is ``chunk.time − delay``.

        Raises
        ------
        ValueError
            Naming the chunk's source, e.g. when the table moves where the friction map has
            no value; the estimator is then left as before the call.
        """
        label = chunk.meta.source or "trace"
        observer = self.observer_
        try:
            if observer is None:
                observer = make_observer(self.settings.method, self.stage,
                                         friction=self.friction,
                                         sample_period=chunk.sample_period,
                                         **self.settings.observer_options())  # fmt: skip
            elif not math.isclose(chunk.sample_period, observer.sample_period, rel_tol=1e-9):
                raise ValueError(f"chunk sample_period {chunk.sample_period:g} s differs from"
                                 f" the stream's {observer.sample_period:g} s")  # fmt: skip
            force = observer.process(chunk.current, chunk.motor_angle, chunk.table_position)
        except ValueError as exc:
            raise ValueError(f"{label}: {' '.join(str(exc).split())}") from None
        self.observer_ = observer
        self.samples_ += len(chunk)
        valid = observer.valid_.copy()
        return ForceEstimate(
            time=chunk.time - observer.delay, force=force, method=observer.method,
            delay=observer.delay, valid=valid, force_measured=None,
            sample_period=observer.sample_period,
            status=np.where(valid, _VALID, _INVALID).astype(np.uint8),
            lpf_sos=observer.lpf_sos,
        )  # fmt: skip

    def finish(self) -> int:
        """End the stream: return the samples estimated; the next chunk starts over."""
        samples = self.samples_
        self.observer_ = None
        self.samples_ = 0
        return samples
