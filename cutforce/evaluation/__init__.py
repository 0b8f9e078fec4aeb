"""Evaluation of force estimates: comparison filter, scoring window and scores, spectra.

:mod:`~cutforce.evaluation.metrics` defines every score; :mod:`~cutforce.evaluation.streaming`
computes :func:`score` of an estimate fed chunk by chunk (:class:`StreamingScore`).
"""

from cutforce.evaluation.filters import comparison_filter, comparison_sos
from cutforce.evaluation.metrics import (
    SCORE_MARGIN,
    Score,
    Scores,
    compared_signals,
    error_std,
    score,
    score_estimate,
    scoring_window,
)
from cutforce.evaluation.spectra import Spectrum, plot_spectrum, spectrum, tooth_pass_harmonics
from cutforce.evaluation.streaming import StreamingScore

__all__ = [
    "SCORE_MARGIN",
    "Score",
    "Scores",
    "Spectrum",
    "StreamingScore",
    "compared_signals",
    "comparison_filter",
    "comparison_sos",
    "error_std",
    "plot_spectrum",
    "score",
    "score_estimate",
    "scoring_window",
    "spectrum",
    "tooth_pass_harmonics",
]
