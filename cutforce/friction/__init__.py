"""The friction map from idling tests (paper Section 4.2): the data, its provenance, its files.

Building one runs an observer over idling runs, so that lives beside the estimator:
:func:`cutforce.estimation.build_friction_map`.
"""

from cutforce.friction.files import load_friction, load_friction_maps, save_friction
from cutforce.friction.map import FrictionMap
from cutforce.friction.provenance import DIRECTION_LABEL, FeedMotion, FrictionProvenance

__all__ = [
    "DIRECTION_LABEL", "FeedMotion", "FrictionMap", "FrictionProvenance", "load_friction",
    "load_friction_maps", "save_friction",
]  # fmt: skip
