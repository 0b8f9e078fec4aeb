"""TOML text of single values, for the files cutforce writes (presets, stage files).

Floats are written with ``repr``, so that reading the file back gives the same number
(``inf`` and ``nan`` included); strings as JSON strings, which are TOML basic strings.
"""

from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["toml_value"]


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
