"""The force-estimation methods: one registry for the observers, the commands and the studies.

Each :class:`Method` names its observer class by import path, so this module loads nothing
(no numpy, no numba): the command line builds its ``--method`` choices from it without
loading the observers, and :func:`cutforce.observers.make_observer` imports the class when
one is built. A new estimator is a :class:`~cutforce.observers.ForceObserver` subclass in
``cutforce/observers/`` plus one entry in :data:`METHODS`.

>>> tuple(METHODS)
('thrust', 'dob', 'medob', 'kalman')
>>> PAPER_METHODS
('thrust', 'dob', 'medob')
>>> get_method("kalman").catalog_encoders
True
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

__all__ = ["METHODS", "PAPER_METHODS", "Method", "get_method"]


@dataclass(frozen=True)
class Method:
    """One estimation method.

    Parameters
    ----------
    name : str
        Name on the command line and in files (``--method NAME``).
    observer : str
        Import path of its observer class, ``"module:Class"``.
    summary : str
        One line for help texts.
    paper : bool
        One of the 2016 paper's three estimators.
    catalog_encoders : bool
        The observer takes the catalog encoder resolutions (``motor_resolution`` [rad],
        ``table_resolution`` [m]) as options: a model-based filter sets its measurement
        noise from them.
    """

    name: str
    observer: str
    summary: str
    paper: bool = False
    catalog_encoders: bool = False

    def observer_class(self) -> Any:
        """Import and return the observer class."""
        module, _, attr = self.observer.partition(":")
        return getattr(importlib.import_module(module), attr)


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("thrust", "cutforce.observers.thrust:ThrustObserver",
               "motor thrust K_t·I/R minus friction (ignores inertia)", paper=True),
        Method("dob", "cutforce.observers.dob:DOBObserver",
               "rigid-body disturbance observer on the motor encoder", paper=True),
        Method("medob", "cutforce.observers.medob:MEDOBObserver",
               "multi-encoder DOB, paper Eq. 7 (motor and table encoders)", paper=True),
        Method("kalman", "cutforce.observers.kalman:KalmanObserver",
               "Kalman filter on the identified N-mass chain, force as a state",
               catalog_encoders=True),
    )
}
"""Every method, in the order tables and studies show them."""

PAPER_METHODS: tuple[str, ...] = tuple(name for name, m in METHODS.items() if m.paper)
"""The paper's three estimators (thrust, DOB, MEDOB)."""


def get_method(name: str) -> Method:
    """Return the registered method ``name``.

    Raises
    ------
    ValueError
        For an unknown name, listing the known ones.
    """
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(
            f"unknown observer method {name!r}; expected one of {sorted(METHODS)}"
        ) from None
