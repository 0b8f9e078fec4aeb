"""The virtual full-closed ball-screw stage: presets, friction, milling force and the simulator."""

from cutforce.simulation.config import (
    StageConfig,
    catalog_machine,
    load_preset,
    nominal_stage,
    preset_names,
)
from cutforce.simulation.simulator import SCENARIOS, feed_rate, plant_state_space, simulate

__all__ = [
    "SCENARIOS",
    "StageConfig",
    "catalog_machine",
    "feed_rate",
    "load_preset",
    "nominal_stage",
    "plant_state_space",
    "preset_names",
    "simulate",
]
