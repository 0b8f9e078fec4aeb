"""One trace through the estimator: :func:`estimate_force`.

The observer is built from the settings (:class:`~cutforce.estimation.design.EstimatorSettings`:
method, lag compensation, the design's LPF, catalog encoder resolutions), the stage and the
friction map, and sees only ``trace.without_truth()``.
"""

from __future__ import annotations

from cutforce.estimation.design import DEFAULT_SETTINGS, EstimatorSettings
from cutforce.friction.map import FrictionMap
from cutforce.observers import ForceEstimate, make_observer
from cutforce.stage import StageParameters
from cutforce.trace import Trace

__all__ = ["estimate_force"]


def estimate_force(
    trace: Trace,
    stage: StageParameters,
    friction: FrictionMap | None = None,
    settings: EstimatorSettings = DEFAULT_SETTINGS,
) -> ForceEstimate:
    """Estimate the cutting force of one trace (``force_true`` is never read).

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
    label = trace.meta.source or "trace"
    try:
        observer = make_observer(settings.method, stage, friction=friction,
                                 sample_period=trace.sample_period,
                                 **settings.observer_options())
        return observer.estimate(trace.without_truth())
    except ValueError as exc:
        raise ValueError(f"{label}: {' '.join(str(exc).split())}") from None
