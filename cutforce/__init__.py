"""cutforce: sensorless cutting-force estimation for full-closed ball-screw-driven stages."""

from cutforce._version import __version__
from cutforce.trace import Trace, TraceMeta

__all__ = ["Trace", "TraceMeta", "__version__"]
