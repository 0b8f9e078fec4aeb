"""The simulator's truth, lumped the way an estimator uses it (studies only).

A study that rates identification needs the values the identified ones should be compared
with, and a reference estimator that knows them. Both are built here from a preset's hidden
plant, drive and encoders — the one place outside the simulator that reads them, and only
for scoring: the identified estimators never see these values.

* **Lumped inertias** — :meth:`~cutforce.models.MultiMassChain.dual_inertia_split` of the true
  chain (cut at its softest spring between motor and table), the same rule identification
  applies to an identified chain.
* **Lag** — the true current response ω_cc,true/(s+ω_cc,true) times the true extra lag (its
  order and damping); as one number, its extra low-frequency delay over the catalog
  ω_cc/(s+ω_cc): ``1/ω_cc,true − 1/ω_cc + τ_extra`` with τ_extra = 1/ω (first order) or 2ζ/ω
  (second order) — what identification's τ estimates.
* **Dead times** — the encoders' true dead times.
"""

from __future__ import annotations

import math

from cutforce.machine import Machine
from cutforce.simulation import StageConfig
from cutforce.stage import StageParameters

__all__ = ["reference_stage", "true_lumped"]


def reference_stage(config: StageConfig) -> StageParameters:
    """Return what an estimator knowing the plant would use: true lumped values, lags.

    The true chain rides along as ``chain`` (the reference Kalman observer's model).

    Parameters
    ----------
    config : StageConfig
        The virtual machine.

    Returns
    -------
    StageParameters
    """
    chain = config.plant.chain()
    motor_inertia, table_mass, cut = chain.dual_inertia_split()
    drive = config.drive
    return StageParameters(
        torque_constant=drive.torque_constant,
        screw_lead=config.plant.screw_lead,
        motor_inertia=motor_inertia,
        table_mass=table_mass,
        stiffness=float(chain.equivalent_stiffnesses()[cut]),
        omega_cc=drive.omega_cc,
        omega_comp=drive.omega_extra,
        comp_order=drive.extra_order,
        comp_damping=drive.extra_damping,
        motor_dead_time=config.encoders.motor_dead_time,
        table_dead_time=config.encoders.table_dead_time,
        source=f"true lumped values of preset {config.name} (reference)",
        chain=chain,
    )


def true_lumped(config: StageConfig, machine: Machine) -> dict[str, float]:
    """Return the true values of identification's lumped quantities (module docstring).

    Parameters
    ----------
    config : StageConfig
        The virtual machine.
    machine : Machine
        Its catalog (the designed ω_cc the identified lag is relative to).

    Returns
    -------
    dict of str to float
        ``motor_inertia``, ``table_mass``, ``rigid_mass``, ``lag_time_constant``,
        ``motor_dead_time``, ``table_dead_time``.
    """
    ref = reference_stage(config)
    drive = config.drive
    extra = 0.0
    if math.isfinite(drive.omega_extra):
        extra = (2.0 * drive.extra_damping if drive.extra_order == 2 else 1.0) / drive.omega_extra
    design = 1.0 / machine.omega_cc if math.isfinite(machine.omega_cc) else 0.0
    true_cc = 1.0 / drive.omega_cc if math.isfinite(drive.omega_cc) else 0.0
    return {
        "motor_inertia": ref.motor_inertia,
        "table_mass": ref.table_mass,
        "rigid_mass": ref.rigid_mass,
        "lag_time_constant": true_cc - design + extra,
        "motor_dead_time": ref.motor_dead_time,
        "table_dead_time": ref.table_dead_time,
    }
