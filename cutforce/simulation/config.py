"""Simulator presets: TOML files validated with pydantic.

A preset describes a *virtual machine*: its true plant, drive, encoders, controller, friction,
cutting process and test scenarios. Everything in it except the ``[nominal]`` table is hidden
truth that an estimator must not read; ``[nominal]`` holds what the user of such a machine would
know from data sheets and commissioning (see :func:`nominal_stage`).
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from cutforce.machine import Machine, machine_from_dict
from cutforce.models.chain import Element, MultiMassChain, Spring
from cutforce.stage import StageParameters


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ElementConfig(_Strict):
    """One inertia of the plant chain (see :class:`cutforce.models.Element`)."""

    kind: Literal["rotary", "translational"]
    inertia: float = Field(gt=0)
    damping: float = Field(default=0.0, ge=0)
    name: str = ""


class SpringConfig(_Strict):
    """One spring of the plant chain (see :class:`cutforce.models.Spring`)."""

    stiffness: float = Field(gt=0)
    damping: float = Field(default=0.0, ge=0)


class PlantConfig(_Strict):
    """The true mechanics: an N-mass chain from the motor to the table and beyond."""

    screw_lead: float = Field(gt=0)
    elements: list[ElementConfig]
    springs: list[SpringConfig]
    table_index: int = -1
    load_index: int | None = None

    def chain(self) -> MultiMassChain:
        """Build the :class:`MultiMassChain` this table describes."""
        return MultiMassChain(
            elements=tuple(Element(e.kind, e.inertia, e.damping, e.name) for e in self.elements),
            springs=tuple(Spring(s.stiffness, s.damping) for s in self.springs),
            screw_lead=self.screw_lead,
            table_index=self.table_index,
            load_index=self.load_index,
        )


class DriveConfig(_Strict):
    """Servo amplifier and motor."""

    torque_constant: float = Field(gt=0, description="true K_t [N·m/A]")
    current_limit: float = Field(gt=0, description="current-command saturation [A]")
    omega_cc: float = Field(gt=0, description="true current-loop bandwidth [rad/s]; inf: none")
    omega_extra: float = Field(gt=0, description="hidden extra current lag [rad/s]; inf: none")
    current_noise_std: float = Field(default=0.0, ge=0, description="torque ripple as current [A]")
    extra_order: Literal[1, 2] = Field(
        default=1, description="order of the extra lag: ω/(s+ω) or ω²/(s²+2ζωs+ω²)"
    )
    extra_damping: float = Field(default=1.0, gt=0, description="ζ of a second-order extra lag")


class EncoderConfig(_Strict):
    """Encoders and the dead times of the logged (and fed-back) positions."""

    motor_counts_per_rev: int = Field(ge=0, description="0: no quantization")
    linear_resolution: float = Field(ge=0, description="[m]; 0: no quantization")
    motor_dead_time: float = Field(ge=0, description="[s]")
    table_dead_time: float = Field(ge=0, description="[s]")


class TimingConfig(_Strict):
    """Integration step, control interval and logging period [s]."""

    plant_step: float = Field(gt=0)
    control_period: float = Field(gt=0)
    sample_period: float = Field(gt=0)

    @model_validator(mode="after")
    def _multiples(self) -> TimingConfig:
        for name in ("control_period", "sample_period"):
            ratio = getattr(self, name) / self.plant_step
            if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
                raise ValueError(f"{name} must be a whole multiple of plant_step")
        return self


class ControllerConfig(_Strict):
    """Full-closed position P – velocity PI controller with a DOB, band-stop and notch filters.

    The filters act on the current command; both are switched off during a sweep unless
    ``[sweep] bsf`` is true.
    """

    position_gain: float = Field(ge=0, description="[1/s] on the linear encoder")
    velocity_gain: float = Field(gt=0, description="[A per rad/s] on the motor encoder")
    velocity_integral_gain: float = Field(default=0.0, ge=0, description="[A per rad]")
    dob_bandwidth: float = Field(default=0.0, ge=0, description="[rad/s]; 0: no DOB")
    dob_inertia: float = Field(default=0.0, ge=0, description="controller's rigid inertia [kg·m²]")
    bsf_low: float = Field(default=0.0, ge=0, description="band-stop lower edge [Hz]; 0: none")
    bsf_high: float = Field(default=0.0, ge=0, description="band-stop upper edge [Hz]")
    bsf_order: int = Field(default=2, ge=1)
    notch_frequency: float = Field(default=0.0, ge=0, description="notch centre [Hz]; 0: none")
    notch_quality: float = Field(default=2.0, gt=0, description="notch Q (centre / -3 dB width)")
    notch_depth: float = Field(default=0.0, ge=0, lt=1, description="gain at the centre; 0: zero")


class FrictionConfig(_Strict):
    """True friction on motor and table (all forces referred to the table [N])."""

    table_coulomb: float = Field(default=0.0, ge=0, description="[N]")
    table_viscous: float = Field(default=0.0, ge=0, description="[N·s/m]")
    motor_coulomb: float = Field(default=0.0, ge=0, description="[N·m]")
    motor_viscous: float = Field(default=0.0, ge=0, description="[N·m·s/rad]")
    smoothing_velocity: float = Field(default=1e-4, gt=0, description="Coulomb smoothing [m/s]")
    ripple_amplitudes: list[float] = Field(default_factory=list, description="[N] per harmonic")
    ripple_phases: list[float] = Field(default_factory=list, description="[rad] per harmonic")
    trend_slope: float = Field(default=0.0, description="Coulomb change per table travel [N/m]")
    warmup_drop: float = Field(default=0.0, ge=0, lt=1, description="run-1 Coulomb deficit")
    warmup_runs: float = Field(default=1.0, gt=0, description="warm-up time constant [runs]")
    run_scatter: float = Field(default=0.0, ge=0, description="run-to-run Coulomb std [-]")
    noise_std: float = Field(default=0.0, ge=0, description="random friction force std [N]")
    noise_bandwidth: float = Field(default=20.0, gt=0, description="[Hz]")
    drift_std: float = Field(default=0.0, ge=0, description="slow random friction drift std [N]")
    drift_bandwidth: float = Field(default=0.3, gt=0, description="[Hz]")

    @model_validator(mode="after")
    def _ripple(self) -> FrictionConfig:
        if len(self.ripple_amplitudes) != len(self.ripple_phases):
            raise ValueError("ripple_amplitudes and ripple_phases need equal lengths")
        return self


class CuttingConfig(_Strict):
    """End-milling process (paper Table 2 for ``paper2016``)."""

    flutes: int = Field(ge=1)
    diameter: float = Field(gt=0, description="[m]")
    helix_angle: float = Field(ge=0, lt=90, description="[deg]")
    axial_depth: float = Field(gt=0, description="[m]")
    feed_per_tooth: float = Field(gt=0, description="[m]")
    Ktc: float = Field(gt=0, description="tangential cutting coefficient [N/m²]")
    Krc: float = Field(ge=0, description="radial cutting coefficient [N/m²]")
    Kte: float = Field(ge=0, description="tangential edge coefficient [N/m]")
    Kre: float = Field(ge=0, description="radial edge coefficient [N/m]")
    immersion: Literal["slot", "up", "down"] = "slot"
    radial_depth: float | None = Field(default=None, gt=0, description="[m], up/down milling")
    runout: float = Field(default=0.0, ge=0, description="radial runout [m]")
    runout_angle: float = Field(default=0.0, description="[deg]")
    n_axial: int = Field(default=4, ge=1)
    spindle_speeds: list[float] = Field(default_factory=list, description="[min^-1]")


class TrajectoryConfig(_Strict):
    """Idling/cutting trajectory: rest, ramp to the feed rate, cross the workpiece, stop."""

    start_position: float = Field(description="[m]")
    dwell: float = Field(default=0.05, ge=0, description="rest before and after [s]")
    acceleration: float = Field(gt=0, description="[m/s²]")
    approach: float = Field(ge=0, description="travel at feed before first contact [m]")
    overrun: float = Field(ge=0, description="travel at feed after losing contact [m]")
    cut_duration: float = Field(gt=0, description="default full-engagement time [s]")


class SweepConfig(_Strict):
    """Swept-sine velocity command with the position loop open."""

    f_start: float = Field(gt=0, description="[Hz]")
    f_stop: float = Field(gt=0, description="[Hz]")
    duration: float = Field(gt=0, description="[s]")
    velocity_amplitude: float = Field(gt=0, description="[m/s] at the table")
    bsf: bool = Field(default=False, description="band-stop filter active during the sweep")
    gain_scale: float = Field(
        default=1.0, gt=0, le=1, description="velocity PI and DOB bandwidth scale in the sweep"
    )


class DynamometerConfig(_Strict):
    """Reference force sensor."""

    noise_std: float = Field(default=0.0, ge=0, description="[N]")


class NominalConfig(_Strict):
    """What a user of this machine knows before identification (data sheet, commissioning)."""

    torque_constant: float = Field(gt=0)
    screw_lead: float = Field(gt=0)
    motor_inertia: float = Field(gt=0)
    table_mass: float = Field(gt=0)
    stiffness: float | None = Field(default=None, gt=0)
    omega_cc: float = Field(gt=0)
    omega_comp: float = Field(default=math.inf, gt=0)
    current_dead_time: float = Field(default=0.0, ge=0)
    motor_dead_time: float = Field(default=0.0, ge=0)
    table_dead_time: float = Field(default=0.0, ge=0)
    motor_counts_per_rev: int | None = Field(default=None, gt=0, description="catalog")
    linear_resolution: float | None = Field(default=None, gt=0, description="catalog [m]")
    source: str = ""


class StageConfig(_Strict):
    """A complete virtual machine."""

    name: str
    description: str = ""
    plant: PlantConfig
    drive: DriveConfig
    encoders: EncoderConfig
    timing: TimingConfig
    controller: ControllerConfig
    friction: FrictionConfig = FrictionConfig()
    cutting: CuttingConfig
    trajectory: TrajectoryConfig
    sweep: SweepConfig
    dynamometer: DynamometerConfig = DynamometerConfig()
    nominal: NominalConfig


def nominal_stage(config: StageConfig) -> StageParameters:
    """Return the stage parameters a user of this virtual machine would start from.

    Built only from the preset's ``[nominal]`` table (data sheet and commissioning values,
    deliberately a few per cent off the hidden plant), never from the plant itself.
    """
    n = config.nominal
    return StageParameters(
        torque_constant=n.torque_constant,
        screw_lead=n.screw_lead,
        motor_inertia=n.motor_inertia,
        table_mass=n.table_mass,
        stiffness=n.stiffness,
        omega_cc=n.omega_cc,
        omega_comp=n.omega_comp,
        current_dead_time=n.current_dead_time,
        motor_dead_time=n.motor_dead_time,
        table_dead_time=n.table_dead_time,
        source=n.source or f"nominal values of preset {config.name}",
    )


def catalog_machine(config: StageConfig) -> Machine:
    """Return the machine file a user of this virtual machine would write: catalog data only.

    Torque constant, screw lead, designed current-loop bandwidth and encoder resolutions
    come from the preset's ``[nominal]`` table (its catalog part), the logging period from
    ``[timing]``.
    """
    n = config.nominal
    encoders = {
        k: v
        for k, v in (
            ("motor_counts_per_rev", n.motor_counts_per_rev),
            ("linear_resolution", n.linear_resolution),
        )
        if v is not None
    }
    return machine_from_dict(
        {
            "drive": {
                "torque_constant": n.torque_constant,
                "screw_lead": n.screw_lead,
                "current_loop_bandwidth": n.omega_cc,
            },
            "encoders": encoders,
            "signals": {"sample_period": config.timing.sample_period},
            "name": config.name,
        },
        source=f"catalog of preset {config.name}",
    )
