"""What an estimator may know about a stage: catalog data and values identified from logs.

This is the information barrier in code. A :class:`StageParameters` is built from a machine
file and an identification (or, before identification, from documented nominal values); it is
never built from a simulator preset's hidden plant.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from cutforce.models.chain import MultiMassChain
from cutforce.models.dual_inertia import DualInertiaModel


@dataclass(frozen=True)
class StageParameters:
    """Stage parameters the observers use.

    Parameters
    ----------
    torque_constant : float
        K_t [N·m/A] (catalog).
    screw_lead : float
        Ball-screw lead [m/rev] (catalog).
    motor_inertia : float
        J_r, motor-side inertia [kg·m²] (identified).
    table_mass : float
        M_t, table mass [kg] (identified).
    stiffness : float or None
        K_r, screw-nut stiffness [N/m] (identified; MEDOB does not need it).
    motor_damping : float
        D_r [N·m·s/rad].
    table_damping : float
        C_t [N·s/m].
    omega_cc : float
        Current-loop bandwidth [rad/s] the observers model: the catalog's design value, or
        identified when identification fits the loop's own bandwidth.
    omega_comp : float
        Identified extra current-response lag [rad/s]; ``inf`` for none.
    comp_order : {1, 2}
        Order of the extra lag: ``ω/(s+ω)`` (the paper's Eq. 8) or
        ``ω²/(s² + 2ζωs + ω²)`` with ω = ``omega_comp`` and ζ = ``comp_damping``.
    comp_damping : float
        ζ of a second-order extra lag (unused for order 1).
    current_dead_time, motor_dead_time, table_dead_time : float
        Identified dead times of the logged current command, motor angle and table
        position [s] (paper: 0, 0.7 ms and 0.3 ms).
    source : str
        Where the values came from (for reports).
    chain : MultiMassChain or None
        The identified N-mass mechanics, when identification fitted one (the model-based
        observer uses it; the lumped values above stay what MEDOB and DOB use).
    """

    torque_constant: float
    screw_lead: float
    motor_inertia: float
    table_mass: float
    stiffness: float | None = None
    motor_damping: float = 0.0
    table_damping: float = 0.0
    omega_cc: float = 4000.0
    omega_comp: float = math.inf
    comp_order: int = 1
    comp_damping: float = 1.0
    current_dead_time: float = 0.0
    motor_dead_time: float = 0.0
    table_dead_time: float = 0.0
    source: str = ""
    chain: MultiMassChain | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        for name in ("torque_constant", "screw_lead", "motor_inertia", "table_mass"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and value > 0 and math.isfinite(value)):
                raise ValueError(f"stage parameter {name!r} must be positive, got {value!r}")
        for name in ("current_dead_time", "motor_dead_time", "table_dead_time"):
            if getattr(self, name) < 0:
                raise ValueError(f"stage parameter {name!r} must be >= 0")
        if not self.omega_cc > 0 or not self.omega_comp > 0:
            raise ValueError("omega_cc and omega_comp must be positive (inf for no lag)")
        if self.comp_order not in (1, 2) or not self.comp_damping > 0:
            raise ValueError(
                f"comp_order must be 1 or 2 and comp_damping positive, got {self.comp_order!r},"
                f" {self.comp_damping!r}"
            )

    @property
    def R(self) -> float:
        """Screw transmission R = lead / 2π [m/rad]."""
        return self.screw_lead / (2.0 * math.pi)

    @property
    def rigid_mass(self) -> float:
        """Total mass referred to the table, M_t + J_r / R² [kg]."""
        return self.table_mass + self.motor_inertia / self.R**2

    @property
    def has_lags(self) -> bool:
        """Whether the stage knows of a phase lag to compensate.

        True if a current-response bandwidth is finite or a dead time is non-zero: then
        phase-lag compensation (paper Fig. 9) changes the estimate; without lags it is a
        no-op.
        """
        return (
            math.isfinite(self.omega_cc)
            or math.isfinite(self.omega_comp)
            or self.current_dead_time > 0
            or self.motor_dead_time > 0
            or self.table_dead_time > 0
        )

    def dual_inertia(self) -> DualInertiaModel:
        """Return the dual-inertia model these parameters describe (needs ``stiffness``)."""
        if self.stiffness is None:
            raise ValueError("stiffness is not known for this stage")
        return DualInertiaModel(
            Jr=self.motor_inertia,
            Mt=self.table_mass,
            Kr=self.stiffness,
            screw_lead=self.screw_lead,
            Dr=self.motor_damping,
            Ct=self.table_damping,
            Kt=self.torque_constant,
        )

    def to_dict(self) -> dict[str, Any]:
        """Return the scalar fields as a plain dictionary (without ``chain``)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name != "chain"}

    def replace(self, **changes: Any) -> StageParameters:
        """Return a copy with some fields changed."""
        return dataclasses.replace(self, **changes)
