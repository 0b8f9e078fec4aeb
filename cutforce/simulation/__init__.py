"""The virtual full-closed ball-screw stage: presets, friction, milling force and the simulator."""

from cutforce.simulation.config import StageConfig, catalog_machine, nominal_stage
from cutforce.simulation.loader import load_preset, preset_names
from cutforce.simulation.plant import plant_state_space
from cutforce.simulation.simulator import SCENARIOS, feed_rate, simulate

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
