"""Signal mapping: which column of a CNC export is which channel, and how to make it SI.

The machine file's ``[signals]`` table says it::

    [signals]
    sample_period = 50e-6                                   # s; used when there is no time column
    time = { column = "t_us", scale = 1e-6 }
    current = { column = "iq_cmd_mA", scale = 1e-3 }
    motor_angle = { column = "motor_enc_cnt", scale = 5.992e-6 }
    table_position = { column = "scale_pos_nm", scale = 1e-9 }
    force = { column = "fx_dyn_N", scale = 1.0 }           # optional reference (dynamometer)

Each entry converts a column to SI (s, A, rad, m, N): ``SI = raw * scale + offset``
(``offset`` defaults to 0). ``current = "iq_cmd"`` is short for ``{ column = "iq_cmd" }``.
``force`` becomes the trace's ``force_measured``. A channel left out is looked for under its
canonical name (``time``, ``current``, ``motor_angle``, ``table_position``,
``force_measured``) with scale 1, so a file already in SI needs no mapping at all.

A ``column`` names a channel by its name in the file, or by another name the file gives it:
a description (SINUMERIK ``description``, Scope ``SymbolComment``, TDMS ``description``), a
PLC symbol (Scope ``SymbolName``), a signal id (SINUMERIK ``f7``), ``group/channel`` (TDMS).

Time comes from, in this order: the ``time`` entry; each channel's own time axis (Scope,
SINUMERIK and TDMS exports carry one: leave ``time`` out for those); a canonical ``time``
column; or ``sample_period`` (samples numbered from t = 0). When both a time column and
``sample_period`` are there, they must agree.

Values are read as float64 and converted with one multiplication, so integer encoder counts
up to 2^53 keep their last count.

:class:`SignalMapping` is a pydantic model with the same strictness as the machine file
(unknown keys refused, frozen); the machine file's ``[signals]`` table can hold it as is.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from cutforce.io.timebase import TimeBase
from cutforce.trace import Trace

__all__ = [
    "SIGNAL_KEYS",
    "ColumnMap",
    "ReadResult",
    "SignalMapping",
    "load_signal_mapping",
    "signal_mapping_from_dict",
]

SIGNAL_KEYS: dict[str, str] = {
    "time": "time",
    "current": "current",
    "motor_angle": "motor_angle",
    "table_position": "table_position",
    "force": "force_measured",
}
"""``[signals]`` key -> trace channel it fills."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ColumnMap(_Strict):
    """One ``[signals]`` entry: a column and its conversion ``SI = raw * scale + offset``."""

    column: str = Field(min_length=1, description="column (or channel, signal) name in the file")
    scale: float = Field(default=1.0, allow_inf_nan=False, description="SI units per raw unit")
    offset: float = Field(default=0.0, allow_inf_nan=False, description="added after scaling [SI]")

    @model_validator(mode="before")
    @classmethod
    def _column_shorthand(cls, data: Any) -> Any:
        return {"column": data} if isinstance(data, str) else data

    @field_validator("scale")
    @classmethod
    def _nonzero(cls, value: float) -> float:
        if value == 0.0:
            raise ValueError("scale must not be zero")
        return value

    def to_si(self, raw: np.ndarray) -> np.ndarray:
        """Convert raw values (int64 or float64) to float64 SI values."""
        # int64 -> float64 is exact below 2^53; one multiplication then rounds once.
        si = raw.astype(np.float64) * self.scale
        return si + self.offset if self.offset else si


class SignalMapping(_Strict):
    """The ``[signals]`` table of a machine file (all keys optional; see the module docstring).

    Parameters
    ----------
    sample_period : float, optional
        Logging period [s]: used when there is no time column, checked when there is one.
    time, current, motor_angle, table_position, force : ColumnMap, optional
        Column and conversion to s, A, rad, m and N.
    """

    sample_period: float | None = Field(
        default=None, gt=0, allow_inf_nan=False, description="logging period [s]"
    )
    time: ColumnMap | None = None
    current: ColumnMap | None = None
    motor_angle: ColumnMap | None = None
    table_position: ColumnMap | None = None
    force: ColumnMap | None = None

    @property
    def maps_columns(self) -> bool:
        """True if any channel is mapped to a column."""
        return any(getattr(self, key) is not None for key in SIGNAL_KEYS)


def signal_mapping_from_dict(data: dict[str, Any], source: str = "machine") -> SignalMapping:
    """Validate a ``[signals]`` table.

    Parameters
    ----------
    data : dict
        The table's contents.
    source : str
        Name for error messages (normally the machine file).

    Returns
    -------
    SignalMapping

    Raises
    ------
    ValueError
        ``"<source>: signals.<key>: <reason>"`` for the first invalid or unknown key.
    """
    try:
        return SignalMapping.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(["signals", *(str(p) for p in first["loc"])])
        raise ValueError(f"{source}: {where}: {_reason(first)}") from None


def load_signal_mapping(path: str | os.PathLike[str]) -> SignalMapping:
    """Read just the ``[signals]`` table of a machine file.

    Parameters
    ----------
    path : str or path-like
        TOML file. Other tables are ignored; without ``[signals]`` the mapping is empty.

    Returns
    -------
    SignalMapping

    Raises
    ------
    ValueError
        If the file is missing, unreadable or not TOML, or a ``[signals]`` key is invalid;
        the message names the file and the key.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"{path}: machine file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read machine file ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from None
    signals = data.get("signals", {})
    if not isinstance(signals, dict):
        raise ValueError(f"{path}: signals: must be a table")
    return signal_mapping_from_dict(signals, str(path))


# ---------------------------------------------------------------------------------------------
# What a read gives


@dataclass(frozen=True)
class ReadResult:
    """A trace read from a file, with what was learned on the way.

    Parameters
    ----------
    trace : Trace
        The trace in SI units, ``meta.source`` set to the file.
    format : str
        The detected format.
    time_base : TimeBase
        Sample period and gaps.
    columns : dict
        Channel -> the file's column it came from (or how it was made).
    units : dict
        Channel -> unit the file states for that column, where it does.
    channels : dict
        Channel -> :class:`~cutforce.io.formats.base.ChannelInfo` of its column: description,
        data type, the sample period the file states, the vendor's metadata as written.
    provenance : dict
        How the trace was made beyond a plain read: ``"resample"`` (method, sample period,
        the reference channel and each channel's own period) and ``"trimmed"`` (samples cut
        per channel to the span all channels cover).
    """

    trace: Trace
    format: str
    time_base: TimeBase
    columns: dict[str, str] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    channels: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)


def _reason(error: Any) -> str:
    kind = error.get("type", "")
    if kind == "missing":
        return "required key is missing"
    if kind == "extra_forbidden":
        return "unknown key"
    message = str(error.get("msg", "invalid value")).removeprefix("Value error, ")
    if "input" in error and not isinstance(error["input"], dict):
        message += f" (got {error['input']!r})"
    return message
