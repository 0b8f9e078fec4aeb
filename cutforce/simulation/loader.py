"""Presets by name or file: the shipped ones and the members of the stage family.

Kept apart from :mod:`~cutforce.simulation.config` (the schema) because a family member's
TOML is generated (:mod:`~cutforce.simulation.family`), which needs the schema itself.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from pydantic import ValidationError

from cutforce.simulation.config import StageConfig
from cutforce.simulation.family import FAMILY_PATTERN, family_toml

__all__ = ["PRESET_PACKAGE", "load_preset", "preset_names"]

PRESET_PACKAGE = "cutforce.simulation.presets"


def preset_names() -> list[str]:
    """Return the names of the presets shipped with cutforce."""
    files = resources.files(PRESET_PACKAGE)
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def load_preset(name_or_path: str | Path) -> StageConfig:
    """Load a preset by name (``"ideal"``, ``"paper2016"``, ``"family-<seed>-<index>"``) or file.

    A ``family-…`` name is a member of the seeded stage family
    (:mod:`cutforce.simulation.family`), generated on the fly from its TOML.

    Raises
    ------
    ValueError
        Unknown name, unreadable TOML, or a value that fails validation (the message names
        the file and the offending key).
    """
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        label = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"{label}: cannot read preset ({exc.strerror})") from exc
    else:
        name = str(name_or_path)
        member = FAMILY_PATTERN.fullmatch(name)
        label = f"preset {name}"
        if member is not None:
            text = family_toml(int(member.group(1)), int(member.group(2)))
        elif name in preset_names():
            text = resources.files(PRESET_PACKAGE).joinpath(f"{name}.toml").read_text("utf-8")
        else:
            raise ValueError(
                f"unknown preset {name!r} (available: {', '.join(preset_names())}, or a"
                " stage-family member family-<seed>-<index>)"
            )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{label}: invalid TOML: {exc}") from exc
    try:
        return StageConfig.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ValueError(f"{label}: {where}: {first['msg']}") from exc
