"""The servo trace: the signals a full-closed ball-screw drive logs, in SI units.

A :class:`Trace` is what every part of cutforce exchanges: the simulator writes one, the
readers produce one from a CNC export, identification and the observers consume one.
Channels (all 1-D float64 arrays of equal length, sampled every ``meta.sample_period``):

``time`` [s]
    sample instants on the logger's clock.
``current`` [A]
    the motor current *command* (what the CNC logs; the actual current lags it).
``motor_angle`` [rad]
    the rotary-encoder angle; positive drives the table towards positive x.
``table_position`` [m]
    the linear-encoder position of the table.
``force_measured`` [N], optional
    a reference force (dynamometer), in the sign convention of the load force F_l:
    positive when it pushes the table towards negative x.
``force_true`` [N], optional
    simulated traces only: the true cutting force. Estimators must never read it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

REQUIRED_CHANNELS: tuple[str, ...] = ("time", "current", "motor_angle", "table_position")
OPTIONAL_CHANNELS: tuple[str, ...] = ("force_measured", "force_true")
CHANNELS: tuple[str, ...] = REQUIRED_CHANNELS + OPTIONAL_CHANNELS
UNITS: dict[str, str] = {
    "time": "s",
    "current": "A",
    "motor_angle": "rad",
    "table_position": "m",
    "force_measured": "N",
    "force_true": "N",
}
TRUTH_EXTRA: frozenset[str] = frozenset({"events", "chatter"})
"""Keys of ``meta.extra`` that only a simulator knows: its tool events and chatter onset."""


@dataclass(frozen=True)
class TraceMeta:
    """Metadata carried with a trace.

    Parameters
    ----------
    sample_period : float
        Logging period [s].
    preset : str or None
        Simulator preset name (simulated traces) or None.
    scenario : str or None
        ``"sweep"``, ``"idle"``, ``"cut"``, ``"sine-load"`` or None for a measured trace.
    spindle_speed : float or None
        Spindle speed [min^-1] of a cutting test.
    feed_rate : float or None
        Table feed rate [m/s] of the constant-feed segment (signed).
    seed : int or None
        Random seed of a simulated trace.
    run : int or None
        Run index in a series of tests (1-based; idling runs warm the machine up).
    source : str or None
        File the trace was read from, if any.
    extra : dict
        Further JSON-serialisable facts (for example the sine-load frequency).
    """

    sample_period: float
    preset: str | None = None
    scenario: str | None = None
    spindle_speed: float | None = None
    feed_rate: float | None = None
    seed: int | None = None
    run: int | None = None
    source: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Return the metadata as a JSON-serialisable dictionary."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TraceMeta:
        """Build metadata from :meth:`to_dict` output, ignoring unknown keys."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})


@dataclass(frozen=True)
class Trace:
    """Logged servo signals of one test, in SI units (see the module docstring).

    Parameters
    ----------
    time, current, motor_angle, table_position : ndarray, shape (n,)
        Required channels [s, A, rad, m].
    meta : TraceMeta
        Sample period and provenance.
    force_measured, force_true : ndarray, shape (n,), optional
        Reference force and (simulation only) true cutting force [N].
    """

    time: np.ndarray
    current: np.ndarray
    motor_angle: np.ndarray
    table_position: np.ndarray
    meta: TraceMeta
    force_measured: np.ndarray | None = None
    force_true: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = None
        for name in CHANNELS:
            value = getattr(self, name)
            if value is None:
                if name in REQUIRED_CHANNELS:
                    raise ValueError(f"trace channel {name!r} is required")
                continue
            arr = np.ascontiguousarray(value, dtype=np.float64)
            if arr.ndim != 1:
                raise ValueError(f"trace channel {name!r} must be 1-D, got shape {arr.shape}")
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise ValueError(
                    f"trace channel {name!r} has {arr.shape[0]} samples, expected {n}"
                )
            object.__setattr__(self, name, arr)
        if not self.meta.sample_period > 0:
            raise ValueError(f"sample_period must be positive, got {self.meta.sample_period}")

    def __len__(self) -> int:
        return int(self.time.shape[0])

    @property
    def sample_period(self) -> float:
        """Logging period [s]."""
        return float(self.meta.sample_period)

    @property
    def duration(self) -> float:
        """Time span covered by the trace [s]."""
        return float(self.time[-1] - self.time[0]) if len(self) else 0.0

    def channels(self) -> dict[str, np.ndarray]:
        """Return the present channels by canonical name, in canonical order."""
        return {n: getattr(self, n) for n in CHANNELS if getattr(self, n) is not None}

    def slice(self, start: int, stop: int) -> Trace:
        """Return samples ``start:stop`` as a new trace with the same metadata."""
        return dataclasses.replace(
            self, **{n: a[start:stop] for n, a in self.channels().items()}
        )

    def without_truth(self) -> Trace:
        """Return a copy without the simulator's truth: what a real machine would have logged.

        ``force_true`` goes, and so do the records of simulated tool events and chatter in
        ``meta.extra`` (:data:`TRUTH_EXTRA`).
        """
        extra = {k: v for k, v in self.meta.extra.items() if k not in TRUTH_EXTRA}
        meta = self.meta if len(extra) == len(self.meta.extra) else dataclasses.replace(
            self.meta, extra=extra)  # fmt: skip
        return dataclasses.replace(self, force_true=None, meta=meta)
