"""Write a :class:`~cutforce.simulation.config.StageConfig` back to preset TOML.

The inverse of :func:`~cutforce.simulation.loader.load_preset`: every section as a table,
the chain's elements and springs as arrays of inline tables, each key followed by the
field's description (its unit) as a comment, so a generated preset reads like a shipped one.
``load_preset`` of the written text gives back an equal configuration (floats are written
with ``repr``, which round-trips exactly).
"""

from __future__ import annotations

import json
import math
from typing import Any

from pydantic import BaseModel

from cutforce.simulation.config import StageConfig

__all__ = ["preset_toml", "toml_value"]

_SECTIONS = ("plant", "drive", "encoders", "timing", "controller", "friction", "cutting",
             "trajectory", "sweep", "dynamometer", "nominal")


def toml_value(value: Any) -> str:
    """Format one value as TOML: floats round-trip (``inf``, ``nan`` included).

    Parameters
    ----------
    value : bool, int, float, str, list, tuple or dict
        A dict becomes an inline table.

    Returns
    -------
    str
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _section(name: str, model: BaseModel) -> list[str]:
    lines = ["", f"[{name}]"]
    fields = type(model).model_fields
    for key, value in model.model_dump().items():
        if value is None:
            continue  # an optional value left out
        if key in ("elements", "springs"):
            lines.append(f"{key} = [")
            lines += [f"  {toml_value(item)}," for item in value]
            lines.append("]")
            continue
        text = f"{key} = {toml_value(value)}"
        note = fields[key].description
        lines.append(f"{text:<44s} # {note}" if note else text)
    return lines


def preset_toml(config: StageConfig, header: tuple[str, ...] = ()) -> str:
    """Return the preset TOML of ``config``, with ``header`` lines as leading comments.

    Parameters
    ----------
    config : StageConfig
        The virtual machine.
    header : tuple of str
        Comment lines (without ``#``) that explain where the values come from.

    Returns
    -------
    str
    """
    lines = [f"# {line}".rstrip() for line in header]
    lines.append(f"name = {toml_value(config.name)}")
    lines.append(f"description = {toml_value(config.description)}")
    for name in _SECTIONS:
        lines += _section(name, getattr(config, name))
    return "\n".join(lines) + "\n"
