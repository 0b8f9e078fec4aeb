"""Streaming cutting-force observers: motor thrust, single-inertia DOB, MEDOB (Eq. 7), Kalman.

Build one with :func:`make_observer` (``make_observer("medob", stage, friction=fmap)``);
``observer.estimate(trace)`` runs a whole trace, ``observer.process(current, motor_angle,
table_position)`` the next chunk of a stream with the state carried (``reset()`` starts
over); any chunking gives the batch result bit for bit.
"""

from __future__ import annotations

from typing import Any

from cutforce.methods import METHODS, get_method
from cutforce.observers.base import ForceEstimate, ForceObserver, ObserverOutput, shift_signal
from cutforce.observers.dob import DOBObserver
from cutforce.observers.kalman import KalmanObserver
from cutforce.observers.lag import Alignment, CurrentModel, alignment, current_response_model
from cutforce.observers.medob import MEDOBObserver
from cutforce.observers.thrust import ThrustObserver
from cutforce.stage import StageParameters

OBSERVERS: dict[str, type[ForceObserver]] = {
    name: method.observer_class() for name, method in METHODS.items()
}
"""Observer class of every registered method (:data:`cutforce.methods.METHODS`)."""


def make_observer(method: str, stage: StageParameters, **options: Any) -> ForceObserver:
    """Build an observer by name.

    Parameters
    ----------
    method : str
        A registered method (:data:`cutforce.methods.METHODS`: ``"thrust"``, ``"dob"``,
        ``"medob"``, ``"kalman"``).
    stage : StageParameters
        What the estimator knows about the stage.
    **options
        Keyword options of :class:`ForceObserver` (``cutoff``, ``order``,
        ``lag_compensation``, ``friction``, ``sample_period``, ``viscous``); for
        ``"kalman"`` those of :class:`KalmanObserver` (``chain``, ``cutoff`` as the design
        bandwidth, encoder resolutions, ...).

    Returns
    -------
    ForceObserver
    """
    return OBSERVERS[get_method(method).name](stage, **options)


__all__ = [
    "OBSERVERS",
    "Alignment",
    "CurrentModel",
    "DOBObserver",
    "ForceEstimate",
    "ForceObserver",
    "KalmanObserver",
    "MEDOBObserver",
    "ObserverOutput",
    "ThrustObserver",
    "alignment",
    "current_response_model",
    "make_observer",
    "shift_signal",
]
