"""The estimator's design: the designer's fixed choices and the settings of one estimate.

:class:`EstimatorDesign` holds what the estimator designer chose once for every speed and
method (observer low-pass, friction bins, speed thresholds); :class:`EstimatorSettings` what
one estimate runs with besides the stage and the friction map (method, lag compensation,
the design, and the catalog encoder resolutions a model-based method takes). The commands,
the studies, the demo and the report all use :data:`DEFAULT_DESIGN`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from cutforce.machine import Machine
from cutforce.methods import get_method

__all__ = [
    "DEFAULT_DESIGN", "DEFAULT_SETTINGS", "DISCARD_RUNS", "EstimatorDesign", "EstimatorSettings",
]  # fmt: skip

DISCARD_RUNS = 2
"""Leading (warm-up) idling runs left out of a friction map (paper Section 4.2: 2 of 5)."""


@dataclass(frozen=True)
class EstimatorDesign:
    """Choices that belong to the estimator designer, fixed for all speeds and methods.

    Parameters
    ----------
    cutoff : float
        Observer LPF cutoff g [Hz]. 2 kHz keeps ``(g/(s+g))²`` within 1 dB up to about
        1 kHz, above every tooth-pass harmonic the 400 Hz comparison filter lets through.
    order : {1, 2}
        Observer LPF order; 2 is the paper's Section 3 filter ``(g/(s+g))²``.
    bin_width : float
        Friction-map position bin [m]; 100 µm resolves the 5 mm lead ripple (50 bins per
        period) and still averages about 160 samples per bin and run at the fastest feed
        of the paper's sweep (12 mm/s at 12 000 min⁻¹).
    speed_fraction : float
        Idling samples are binned where the smoothed table speed is at least this fraction
        of the feed (0.8: the constant-feed part of each stroke).
    velocity_cutoff : float
        Cutoff [Hz] of the first-order low-pass on the table velocity that picks the
        friction direction.
    apply_fraction : float
        During estimation the map applies friction down to this fraction of the slowest
        kept feed (0.25), so the 33 Hz tooth-pass speed ripple at 1000 min⁻¹ (about ±20 %
        of the 1 mm/s feed) does not switch compensation off. At most ``speed_fraction``.
    min_samples : int
        Fewest samples for a position bin of one idling run to count.
    """

    cutoff: float = 2000.0
    order: int = 2
    bin_width: float = 100e-6
    speed_fraction: float = 0.8
    velocity_cutoff: float = 20.0
    apply_fraction: float = 0.25
    min_samples: int = 10

    def __post_init__(self) -> None:
        if not self.cutoff > 0:
            raise ValueError(f"cutoff must be positive, got {self.cutoff!r}")
        if self.order not in (1, 2):
            raise ValueError(f"order must be 1 or 2, got {self.order!r}")
        if not self.bin_width > 0:
            raise ValueError(f"bin_width must be positive, got {self.bin_width!r}")
        if not 0 < self.speed_fraction <= 1:
            raise ValueError(f"speed_fraction must lie in (0, 1], got {self.speed_fraction!r}")
        if not self.velocity_cutoff > 0:
            raise ValueError(f"velocity_cutoff must be positive, got {self.velocity_cutoff!r}")
        if not 0 < self.apply_fraction <= self.speed_fraction:
            raise ValueError(
                f"apply_fraction must lie in (0, speed_fraction], got {self.apply_fraction!r}"
            )
        if self.min_samples < 1:
            raise ValueError(f"min_samples must be >= 1, got {self.min_samples!r}")

    def observer_options(self) -> dict[str, Any]:
        """Return the LPF options shared by observers and friction identification."""
        return {"cutoff": self.cutoff, "order": self.order}

    def to_dict(self) -> dict[str, Any]:
        """Return all fields as a plain dictionary."""
        return asdict(self)


DEFAULT_DESIGN = EstimatorDesign()
"""The design every command, study, the demo and the report use."""


@dataclass(frozen=True)
class EstimatorSettings:
    """What one estimate runs with, besides the stage and the friction map.

    Parameters
    ----------
    method : str
        A registered method (:data:`cutforce.methods.METHODS`).
    lag_compensation : bool
        Phase-lag compensation (paper Fig. 9): the current through H(s), the signals
        aligned to the most delayed one.
    design : EstimatorDesign
        The designer's fixed choices.
    motor_resolution, table_resolution : float or None
        Catalog encoder resolutions [rad, m]; methods that take them
        (:attr:`cutforce.methods.Method.catalog_encoders`) set their measurement noise from
        them, None leaves the observer's defaults.
    """

    method: str = "medob"
    lag_compensation: bool = True
    design: EstimatorDesign = field(default=DEFAULT_DESIGN)
    motor_resolution: float | None = None
    table_resolution: float | None = None

    def __post_init__(self) -> None:
        get_method(self.method)  # refuses an unknown method with the known ones

    @classmethod
    def for_machine(
        cls,
        machine: Machine | None,
        method: str = "medob",
        lag_compensation: bool = True,
        design: EstimatorDesign = DEFAULT_DESIGN,
    ) -> EstimatorSettings:
        """Return settings with the machine file's catalog encoder resolutions.

        Parameters
        ----------
        machine : Machine or None
            Catalog data (``[encoders]``; missing values, or no machine, leave the
            observer's defaults).
        method : str
            Estimator.
        lag_compensation : bool
            Phase-lag compensation.
        design : EstimatorDesign
            The designer's choices.

        Returns
        -------
        EstimatorSettings
        """
        encoders = None if machine is None else machine.encoders
        counts = None if encoders is None else encoders.motor_counts_per_rev
        return cls(
            method=method,
            lag_compensation=bool(lag_compensation),
            design=design,
            motor_resolution=None if counts is None else 2.0 * math.pi / counts,
            table_resolution=None if encoders is None else encoders.linear_resolution,
        )

    def with_method(self, method: str, lag_compensation: bool) -> EstimatorSettings:
        """Return the same settings for another method and lag setting."""
        return replace(self, method=method, lag_compensation=bool(lag_compensation))

    def observer_options(self) -> dict[str, Any]:
        """Options of :func:`~cutforce.observers.make_observer` (besides friction and period).

        The design's LPF and the lag setting; the catalog encoder resolutions for methods
        that take them.
        """
        options: dict[str, Any] = {
            **self.design.observer_options(),
            "lag_compensation": self.lag_compensation,
        }
        if get_method(self.method).catalog_encoders:
            if self.motor_resolution is not None:
                options["motor_resolution"] = self.motor_resolution
            if self.table_resolution is not None:
                options["table_resolution"] = self.table_resolution
        return options


DEFAULT_SETTINGS = EstimatorSettings()
"""MEDOB with lag compensation, :data:`DEFAULT_DESIGN`, no catalog encoder resolutions."""
