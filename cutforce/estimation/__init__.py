"""From logged traces to force estimates: the estimator's design, friction maps, files, jobs.

The layer between the observers and the applications (commands, studies, demo, report),
one module per step:

* :mod:`~cutforce.estimation.design`: the designer's fixed choices (:class:`EstimatorDesign`,
  :data:`DEFAULT_DESIGN`: observer LPF, friction bins, speed thresholds) and the settings
  of one estimate (:class:`EstimatorSettings`: method, lag compensation, catalog encoder
  resolutions).
* :mod:`~cutforce.estimation.reading`: traces read with the machine file's ``[signals]``
  mapping (:func:`read_trace`; as a stream, anew at each call: :class:`TraceFile`).
* :mod:`~cutforce.estimation.motion`: where and how fast a trace moves at feed
  (:func:`feed_motion`, streamed: :class:`FeedTracker`, percentiles from a
  :class:`SpeedHistogram`); idle runs must repeat one trajectory
  (:func:`check_idle_trajectory`).
* :mod:`~cutforce.estimation.friction`: friction maps from idling runs
  (:func:`build_friction_map`, which runs the estimate's observer), the check that a map
  serves an estimate (:func:`check_friction`) and the choice among several
  (:func:`select_friction`).
* :mod:`~cutforce.estimation.estimator`: traces through the observer, chunk by chunk
  (:class:`StreamingEstimator`) or whole (:func:`estimate_force`).
* :mod:`~cutforce.estimation.compare`: one cut with every method and lag setting, scored
  (:func:`compare_cut`); :mod:`~cutforce.estimation.sweep`: the error over spindle speed.
* :mod:`~cutforce.estimation.estimates`: estimate files (:func:`write_estimate`,
  streamed :class:`EstimateWriter`, :func:`load_estimate`; the layout is documented there).
* :mod:`~cutforce.estimation.jobs`: one input, one output file per batch task
  (:func:`run_estimate`, for :mod:`cutforce.batch`; in memory with its trace:
  :func:`estimate_file`).
* :mod:`~cutforce.estimation.calibration`: the observer's model chosen among the
  identification's equivalent ones by its output on the force-free sweep
  (:func:`~cutforce.estimation.calibration.calibrate_observer`), and the Kalman observer's
  fall-back to MEDOB (:func:`~cutforce.estimation.calibration.choose_observer`); imported
  from its module (it loads the identification's model selection).

Every other public name is importable from here.
"""

from cutforce.estimation.compare import CROP_MARGIN, CutComparison, EstimateRun, compare_cut
from cutforce.estimation.design import (
    DEFAULT_DESIGN,
    DEFAULT_SETTINGS,
    DISCARD_RUNS,
    EstimatorDesign,
    EstimatorSettings,
)
from cutforce.estimation.estimates import (
    ESTIMATE_METADATA_KEY,
    OUTPUT_SUFFIXES,
    EstimateFile,
    EstimateWriter,
    load_estimate,
    write_estimate,
)
from cutforce.estimation.estimator import StreamingEstimator, estimate_force
from cutforce.estimation.friction import (
    FrictionChoice,
    RunSource,
    build_friction_map,
    check_friction,
    friction_maps,
    select_friction,
    stage_fingerprint,
)
from cutforce.estimation.jobs import (
    EstimateJob,
    EstimateSummary,
    TraceEstimate,
    estimate_file,
    feed_speed_warning,
    output_paths,
    run_estimate,
)
from cutforce.estimation.motion import (
    FEED_TOLERANCE,
    TRAJECTORY_OVERLAP,
    FeedTracker,
    SpeedHistogram,
    check_feed_motions,
    check_idle_trajectory,
    check_sample_periods,
    feed_motion,
)
from cutforce.estimation.reading import TraceFile, read_trace, read_traces
from cutforce.estimation.sweep import SpindleSweepRecord, SpindleSweepResult

__all__ = [
    "CROP_MARGIN", "DEFAULT_DESIGN", "DEFAULT_SETTINGS", "DISCARD_RUNS",
    "ESTIMATE_METADATA_KEY", "FEED_TOLERANCE", "OUTPUT_SUFFIXES", "TRAJECTORY_OVERLAP",
    "CutComparison", "EstimateFile", "EstimateJob", "EstimateRun", "EstimateSummary",
    "EstimateWriter", "EstimatorDesign", "EstimatorSettings", "FeedTracker", "FrictionChoice",
    "RunSource", "SpeedHistogram", "SpindleSweepRecord", "SpindleSweepResult",
    "StreamingEstimator", "TraceEstimate", "TraceFile", "build_friction_map",
    "check_feed_motions", "check_friction", "check_idle_trajectory", "check_sample_periods",
    "compare_cut", "estimate_file", "estimate_force", "feed_motion", "feed_speed_warning",
    "friction_maps", "load_estimate", "output_paths", "read_trace", "read_traces",
    "run_estimate", "select_friction", "stage_fingerprint", "write_estimate",
]  # fmt: skip
