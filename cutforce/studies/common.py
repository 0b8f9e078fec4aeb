"""What the studies share: presets, the stage the estimators get, run counts and seeds.

Every study runs the whole chain a user of a real machine would run (method.md, "the
information barrier"): simulate → take ``trace.without_truth()`` → estimate with a
:class:`~cutforce.stage.StageParameters` (identified from a simulated sweep, or the
preset's documented ``[nominal]`` table) and a friction map identified from idling runs →
score against the simulated dynamometer (``force_measured``). Nothing here reads the
simulator's plant. The estimator's own design lives with it (:mod:`cutforce.estimation`).
"""

from __future__ import annotations

from cutforce.estimation import DISCARD_RUNS
from cutforce.identification import identify
from cutforce.simulation import StageConfig, catalog_machine, load_preset, nominal_stage, simulate
from cutforce.stage import StageParameters

__all__ = [
    "DISCARD_RUNS",
    "IDLE_RUNS",
    "identified_stage",
    "resolve_preset",
    "resolve_stage",
    "run_seed",
]

IDLE_RUNS = 5
"""Idling runs simulated per friction map (paper Section 4.2: five runs, of which the
first :data:`~cutforce.estimation.DISCARD_RUNS` are discarded)."""


def resolve_preset(preset: StageConfig | str) -> StageConfig:
    """Return a loaded preset (a name or path is loaded with :func:`load_preset`)."""
    return load_preset(preset) if isinstance(preset, str) else preset


def resolve_stage(config: StageConfig, stage: StageParameters | None) -> StageParameters:
    """Return ``stage``, or the preset's documented nominal stage when it is None.

    Parameters
    ----------
    config : StageConfig
        The simulator preset (only its ``[nominal]`` table is read).
    stage : StageParameters or None
        Identified parameters, if any.

    Returns
    -------
    StageParameters
    """
    return nominal_stage(config) if stage is None else stage


def identified_stage(
    config: StageConfig, seed: int = 0, model: str = "auto", n_masses: int | None = None
) -> StageParameters:
    """Identify the stage as a user would: simulate a sweep, fit it with the catalog data.

    With ``model="auto"`` (the default) the model is chosen by held-out validation, as
    ``cutforce identify`` does (:func:`~cutforce.identification.select.identify_stage`).

    Parameters
    ----------
    config : StageConfig
        Simulator preset; only its sweep scenario and catalog values are used.
    seed : int
        Seed of the simulated sweep.
    model, n_masses
        Passed to :func:`cutforce.identification.identify`.

    Returns
    -------
    StageParameters
        The identified parameters (``source`` says so).
    """
    sweep = simulate(config, "sweep", seed=seed).without_truth()
    return identify(sweep, catalog_machine(config), model=model, n_masses=n_masses).to_stage()


def run_seed(base_seed: int, spindle_speed: float, run: int) -> int:
    """Seed of one simulated run: distinct for every (speed, run) and stable under subsets.

    Parameters
    ----------
    base_seed : int
        Seed of the whole study (>= 0).
    spindle_speed : float
        Spindle speed [min⁻¹] (rounded to whole min⁻¹).
    run : int
        Run index 1..9 in the speed's series.

    Returns
    -------
    int
        ``base_seed·10⁷ + 10·round(spindle_speed) + run``.

    Examples
    --------
    >>> run_seed(0, 7000, 6)
    70006
    >>> run_seed(1, 12000.4, 1)
    10120001
    """
    if base_seed < 0:
        raise ValueError(f"seed must be >= 0, got {base_seed}")
    if not 1 <= run <= 9:
        raise ValueError(f"run must lie in 1..9, got {run}")
    if not 0 < spindle_speed < 1e6:
        raise ValueError(f"spindle_speed must lie in (0, 1e6) min^-1, got {spindle_speed}")
    return base_seed * 10**7 + 10 * round(spindle_speed) + run
