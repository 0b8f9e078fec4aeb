"""Write a :class:`~cutforce.simulation.config.StageConfig` back to preset TOML.

The inverse of :func:`~cutforce.simulation.loader.load_preset`: every section as a table,
the chain's elements and springs as arrays of inline tables, each key followed by the
field's description (its unit) as a comment, so a generated preset reads like a shipped one.
``load_preset`` of the written text gives back an equal configuration (floats are written
with ``repr``, which round-trips exactly).
"""

from __future__ import annotations

from pydantic import BaseModel

from cutforce.io.toml_text import toml_value
from cutforce.simulation.config import StageConfig

__all__ = ["preset_toml"]

_SECTIONS = ("plant", "drive", "encoders", "timing", "controller", "friction", "cutting",
             "trajectory", "sweep", "dynamometer", "nominal")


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
