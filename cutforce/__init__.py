"""cutforce: sensorless cutting-force estimation for full-closed ball-screw-driven stages.

What a notebook needs for the whole chain on a machine's files is importable from here:
read a trace with a machine file (:func:`load_machine`, :func:`read_trace`), identify the
stage from a swept-sine log (:func:`identify`), build the friction map from idling runs
(:func:`build_friction_map`), estimate the force of a cut (:func:`estimate_force`) and score
it against a reference (:func:`score`, :func:`error_std`); :func:`compare_cut` runs and
scores every method on one cut. The README shows the chain on the files of
``cutforce demo``.

The names load on first use, so that ``import cutforce`` (and the command line) stays quick.
They are listed once, in the type stub ``__init__.pyi`` that type checkers read and that this
module reads at import (as SPEC 1's lazy loading does). The layers below are importable on
their own (``cutforce.io``, ``cutforce.observers``, ``cutforce.simulation``, ...).
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path
from typing import Any

from cutforce._version import __version__ as __version__


def _public_names() -> dict[str, str]:
    """Return public name → module, read from the type stub ``__init__.pyi``."""
    tree = ast.parse((Path(__file__).parent / "__init__.pyi").read_text(encoding="utf-8"))
    return {
        alias.asname or alias.name: node.module
        for node in tree.body
        if isinstance(node, ast.ImportFrom) and node.module and node.module != "cutforce._version"
        for alias in node.names
    }


_API = _public_names()
__all__ = sorted([*_API, "__version__"])


def __getattr__(name: str) -> Any:
    """Import a public name on first use (PEP 562)."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'cutforce' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
