"""End-to-end studies on the virtual stage with measured targets (paper Figs. 4 and 19).

:func:`bandwidth_study` puts a sinusoidal load on a preset stage and compares each
observer's response with its design response; :func:`spindle_sweep_study` runs the paper's
cutting tests over spindle speed and scores every estimator against the simulated
dynamometer. Both take ``stage=None`` (the preset's nominal stage) or identified
:class:`~cutforce.stage.StageParameters` (:func:`identified_stage`), and return result
objects with one record per case.
"""

from cutforce.estimation import SpindleSweepRecord, SpindleSweepResult
from cutforce.studies.bandwidth import (
    BANDWIDTH_METHODS,
    BandwidthRecord,
    BandwidthResult,
    bandwidth_study,
    default_frequencies,
    sine_phasor,
)
from cutforce.studies.common import (
    DISCARD_RUNS,
    IDLE_RUNS,
    identified_stage,
    resolve_preset,
    resolve_stage,
    run_seed,
)
from cutforce.studies.spindle_sweep import (
    DEFAULT_SPINDLE_SPEEDS,
    LAG_SETTINGS,
    SWEEP_METHODS,
    spindle_sweep_study,
)

__all__ = [
    "BANDWIDTH_METHODS",
    "DEFAULT_SPINDLE_SPEEDS",
    "DISCARD_RUNS",
    "IDLE_RUNS",
    "LAG_SETTINGS",
    "SWEEP_METHODS",
    "BandwidthRecord",
    "BandwidthResult",
    "SpindleSweepRecord",
    "SpindleSweepResult",
    "bandwidth_study",
    "default_frequencies",
    "identified_stage",
    "resolve_preset",
    "resolve_stage",
    "run_seed",
    "sine_phasor",
    "spindle_sweep_study",
]
