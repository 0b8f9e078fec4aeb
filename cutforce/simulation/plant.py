"""The virtual stage's plant: chain and true current response in state space, discretized.

Shared by the simulator (:mod:`~cutforce.simulation.simulator`) and the servo-loop model
(:mod:`~cutforce.simulation.servo`), which must see the same plant.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass

import numpy as np

from cutforce.models.current import lag_state_space
from cutforce.models.statespace import StateSpace
from cutforce.simulation.config import DriveConfig, PlantConfig, StageConfig

__all__ = ["PlantOnly", "discrete_plant", "plant_state_space"]


@dataclass(frozen=True)
class PlantOnly:
    """The two sections of a :class:`StageConfig` the plant is built from."""

    plant: PlantConfig
    drive: DriveConfig


def plant_state_space(config: StageConfig | PlantOnly) -> StateSpace:
    """Continuous plant with the current loop: inputs ``[i_cmd, f_0 .. f_{N-1}]``.

    The state is the chain state followed by the states of the true current response
    (:func:`~cutforce.models.current.lag_state_space` of the drive: ω_cc, then the extra lag
    of its order); the motor torque is K_t times the actual current.
    Outputs are ``[θ_m, x_t]``.
    """
    chain = config.plant.chain()
    mech = chain.state_space_all_inputs()
    n_mech, n_el = mech.B.shape
    drive = config.drive
    a_l, b_l, c_l = lag_state_space(
        drive.omega_cc, drive.omega_extra, drive.extra_order, drive.extra_damping
    )
    n = n_mech + a_l.shape[0]
    a = np.zeros((n, n))
    b = np.zeros((n, n_el + 1))
    a[:n_mech, :n_mech] = mech.A
    b[:n_mech, 1:] = mech.B
    kt = config.drive.torque_constant
    if a_l.shape[0]:
        a[n_mech:, n_mech:] = a_l
        b[n_mech:, 0] = b_l[:, 0]
        a[:n_mech, n_mech:] = kt * np.outer(mech.B[:, 0], c_l[0])
    else:
        b[:n_mech, 0] = kt * mech.B[:, 0]
    c = np.zeros((2, n))
    c[:, :n_mech] = mech.C
    return StateSpace(a, b, c, np.zeros((2, n_el + 1)))


@functools.lru_cache(maxsize=32)
def discrete_plant(plant_key: str, drive_key: str, plant_step: float) -> tuple:
    """Exact ZOH plant matrices, cached: a series of runs reuses one discretization.

    The keys are ``json.dumps`` of the model dumps (which, unlike pydantic's JSON, keeps
    ``inf`` for an ideal current loop).
    """
    cfg = PlantOnly(
        plant=PlantConfig.model_validate(json.loads(plant_key)),
        drive=DriveConfig.model_validate(json.loads(drive_key)),
    )
    disc = plant_state_space(cfg).discretize(plant_step)
    return disc.A, disc.B
