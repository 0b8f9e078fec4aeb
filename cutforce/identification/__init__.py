"""Identification of the stage from a swept-sine trace: FRFs, automatic fit, stage files.

The steps, each a function here: ``frf = estimate_frf(sweep, machine)`` (H1 FRFs,
coherence, usable band), ``fit = fit_frf(frf, machine)`` (or ``model="chain"``,
``n_masses=4``), ``save_stage(fit, "stage.toml")`` and
``load_stage("stage.toml", machine)`` (the :class:`~cutforce.stage.StageParameters` the
observers use). ``identify(sweep, machine)`` does the first two in one call; with
``model="auto"`` it chooses the model by held-out validation
(:func:`~cutforce.identification.select.identify_stage`), as ``cutforce identify`` on the
command line does before writing the stage file.
"""

from cutforce.identification.fit import COHERENCE_CAP, fit_frf
from cutforce.identification.frf import DEFAULT_COHERENCE_THRESHOLD, FRF, estimate_frf, usable_band
from cutforce.identification.result import FitResult, ResidualBand
from cutforce.identification.select import identify
from cutforce.identification.stage_file import StageFile, load_stage, read_stage_file, save_stage

__all__ = [
    "COHERENCE_CAP",
    "DEFAULT_COHERENCE_THRESHOLD",
    "FRF",
    "FitResult",
    "ResidualBand",
    "StageFile",
    "estimate_frf",
    "fit_frf",
    "identify",
    "load_stage",
    "read_stage_file",
    "save_stage",
    "usable_band",
]
