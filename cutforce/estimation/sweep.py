"""Error over spindle speed: one record per speed, method and lag setting (paper Fig. 19).

What the spindle-sweep study measures on the virtual stage and what ``cutforce report``
shows for scored cuts of a real machine at several speeds; records come from
:meth:`~cutforce.estimation.compare.CutComparison.sweep_records`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cutforce.estimation.design import DEFAULT_DESIGN, DISCARD_RUNS, EstimatorDesign

__all__ = ["SpindleSweepRecord", "SpindleSweepResult"]


@dataclass(frozen=True)
class SpindleSweepRecord:
    """Accuracy of one estimator configuration at one spindle speed.

    Parameters
    ----------
    spindle_speed : float
        [min⁻¹].
    method : str
        ``"thrust"``, ``"dob"``, ``"medob"`` or ``"kalman"``.
    lag_compensation : bool
        Phase-lag compensation on (paper Fig. 9).
    error_std : float
        Std of (estimate − dynamometer), both filtered, over the cut window [N] (Fig. 19).
    estimate_std : float
        Std of the filtered estimate over the same window [N].
    reference_std : float
        Std of the filtered dynamometer force over the same window [N].
    tooth_pass_frequency : float
        Spindle speed / 60 · flutes [Hz].
    friction_deviation : tuple of float
        The friction map's ``per_run_deviation`` [N], runs 1..5 (the paper's run-to-run
        repeatability; runs 1–2 are the discarded warm-up runs).
    cut_window : (float, float)
        Full-engagement window [s].
    """

    spindle_speed: float
    method: str
    lag_compensation: bool
    error_std: float
    estimate_std: float
    reference_std: float
    tooth_pass_frequency: float
    friction_deviation: tuple[float, ...]
    cut_window: tuple[float, float]

    @property
    def kept_friction_deviation(self) -> float:
        """Mean per-run friction deviation of the kept runs [N] (paper: 3.85–4.32 N)."""
        kept = self.friction_deviation[DISCARD_RUNS:]
        return float(np.mean(kept)) if kept else math.nan

    def to_dict(self) -> dict[str, Any]:
        """Return the record as a JSON-serialisable dictionary."""
        out = dataclasses.asdict(self)
        out["friction_deviation"] = list(self.friction_deviation)
        out["cut_window"] = list(self.cut_window)
        out["kept_friction_deviation"] = self.kept_friction_deviation
        return out


@dataclass(frozen=True)
class SpindleSweepResult:
    """All records of one spindle-speed sweep, ordered by speed, lag setting, method.

    Parameters
    ----------
    preset : str
        Simulator preset name.
    records : tuple of SpindleSweepRecord
        One per (speed, lag setting, method).
    cut_duration : float or None
        Full-engagement time of each run [s] (None: the preset's default).
    seed : int
        Base seed of a simulated study (per-run seeds from
        :func:`~cutforce.studies.common.run_seed`); −1 for cuts of a real machine.
    design : EstimatorDesign
        Observer LPF and friction-map choices.
    stage_source : str
        Where the stage parameters came from.
    elapsed : float
        Wall-clock time of the study [s] (informational).
    match_lpf : bool
        Whether the reference also passed the observer's low-pass
        (:func:`~cutforce.evaluation.score_estimate`).
    """

    preset: str
    records: tuple[SpindleSweepRecord, ...]
    cut_duration: float | None
    seed: int
    design: EstimatorDesign = DEFAULT_DESIGN
    stage_source: str = ""
    elapsed: float = field(default=0.0, compare=False)
    match_lpf: bool = True

    @property
    def spindle_speeds(self) -> tuple[float, ...]:
        """Speeds in record order [min⁻¹]."""
        return tuple(dict.fromkeys(r.spindle_speed for r in self.records))

    @property
    def methods(self) -> tuple[str, ...]:
        """Methods in record order."""
        return tuple(dict.fromkeys(r.method for r in self.records))

    def record(
        self, spindle_speed: float, method: str, lag_compensation: bool = True
    ) -> SpindleSweepRecord:
        """Return the record of one case.

        Parameters
        ----------
        spindle_speed : float
            [min⁻¹].
        method : str
            Estimator.
        lag_compensation : bool
            Lag-compensation setting.

        Returns
        -------
        SpindleSweepRecord
        """
        for r in self.records:
            if (
                math.isclose(r.spindle_speed, spindle_speed)
                and r.method == method
                and r.lag_compensation == lag_compensation
            ):
                return r
        raise KeyError(
            f"no record for {spindle_speed:g} min^-1, {method}, lag_compensation={lag_compensation}"
        )

    def error(self, spindle_speed: float, method: str, lag_compensation: bool = True) -> float:
        """Error std [N] of one case (see :meth:`record`)."""
        return self.record(spindle_speed, method, lag_compensation).error_std

    def to_records(self) -> list[dict[str, Any]]:
        """Return one JSON-serialisable dictionary per case (study facts included)."""
        common = {
            "study": "spindle-sweep",
            "preset": self.preset,
            "cut_duration": self.cut_duration,
            "seed": self.seed,
        }
        return [{**common, **r.to_dict()} for r in self.records]
