r"""What a trace file holds, without a machine file: every channel, its clock, its bandwidth.

:func:`describe_file` reads any supported file once, in constant memory, and returns a
:class:`FileDescription`: per channel (:class:`ChannelDescription`) its name, description,
unit, data type, sample period, number of samples, range, gaps, the force bandwidth its sample
period allows, and whether it looks like a command or an actual value where the export says
so; with a machine file's ``[signals]`` mapping, also the mapped trace as
:func:`~cutforce.io.read_file` reads it (gaps allowed) and notes on the mapping.

Force bandwidth (:func:`force_bandwidth`)
    Nyquist: ``1 / (2 T)``. The usable limit is ``1 / (10 T)``: the estimators difference the
    encoder positions twice for the acceleration, whose gain at frequency f is
    ``sinc²(π f T)`` of the true one (0.968 at ``f = 1 / (10 T)``, 0.88 at ``1 / (5 T)``),
    and each difference adds half a sample of delay; ten samples per period keep the error of
    the inertia terms near 3 %. A tooth pass ``f = n z / 60`` (``n`` in min⁻¹, ``z`` flutes)
    needs ``T <= 1 / (10 f)``: 333 Hz (10 000 min⁻¹, two flutes) needs 0.3 ms; a 2 ms servo
    trace (usable 50 Hz, Nyquist 250 Hz) cannot see it.
Command or actual value (:func:`signal_kind`)
    From the words of a channel's name, description and symbol: ``setpoint``, ``Sollwert``,
    ``cmd``, ``command``, ``demand``, ``target`` for a command; ``act``, ``actual``,
    ``Istwert``, ``feedback``, ``measured`` for an actual value. cutforce models the current
    command; an actual current lags it by the current loop.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cutforce.io.assemble import TraceStream
from cutforce.io.errors import TraceFormatError, format_duration
from cutforce.io.formats import open_source
from cutforce.io.formats.base import ChannelInfo, Source
from cutforce.io.mapping import ReadResult, SignalMapping
from cutforce.io.readers import DEFAULT_CHUNK_SIZE, read_file
from cutforce.io.timebase import TimeChecker

__all__ = [
    "USABLE_SAMPLES_PER_PERIOD",
    "Bandwidth",
    "ChannelDescription",
    "FileDescription",
    "describe_file",
    "force_bandwidth",
    "mapping_notes",
    "required_sample_period",
    "signal_kind",
    "tooth_pass_frequency",
]

USABLE_SAMPLES_PER_PERIOD = 10
"""Samples per period of the highest force frequency an estimate should follow."""

_COMMAND = frozenset({"cmd", "command", "commanded", "demand", "target", "soll", "setpoint",
                      "setp", "desired", "reference"})  # fmt: skip
_ACTUAL = frozenset({"act", "actual", "ist", "feedback", "fbk", "measured", "meas"})
_COMMAND_PARTS = ("sollwert", "setpoint", "set point", "set-point")
_ACTUAL_PARTS = ("istwert", "actual value")
_QUANTITIES = (
    ("current", frozenset({"curr", "current", "strom", "iq", "i(q)"}), ("strom",)),
    ("torque", frozenset({"torque", "moment", "trq", "momenten"}), ("moment",)),
    ("force", frozenset({"force", "kraft", "fx", "fy", "fz"}), ("kraft",)),
    ("velocity", frozenset({"vel", "velocity", "speed", "drehzahl"}), ("drehzahl",)),
    ("position", frozenset({"pos", "position", "enc", "encoder", "lage", "meas"}), ("lage",)),
)
_TIME_NAME = re.compile(r"^(t|time|zeit|timestamp)(\b|_|\s|\[|\(|$)", re.IGNORECASE)
_TIME_UNITS = (("ns", 1e-9), ("us", 1e-6), ("µs", 1e-6), ("ms", 1e-3), ("s", 1.0))


@dataclass(frozen=True)
class Bandwidth:
    """The force bandwidth a sample period allows (see the module docstring).

    Parameters
    ----------
    sample_period : float
        [s].
    nyquist : float
        ``1 / (2 T)`` [Hz]: nothing above it can be seen.
    usable : float
        ``1 / (10 T)`` [Hz]: what an estimate follows within about 3 %.
    """

    sample_period: float
    nyquist: float
    usable: float

    def describe(self) -> str:
        """Return one line, e.g. ``usable to 50 Hz (Nyquist 250 Hz)``."""
        return f"usable to {self.usable:.4g} Hz (Nyquist {self.nyquist:.4g} Hz)"


def force_bandwidth(sample_period: float) -> Bandwidth:
    """Return the force bandwidth a sample period allows.

    Parameters
    ----------
    sample_period : float
        Logging period [s], positive.

    Returns
    -------
    Bandwidth
    """
    if not sample_period > 0:
        raise ValueError(f"sample_period must be positive, got {sample_period}")
    return Bandwidth(
        sample_period, 0.5 / sample_period, 1.0 / (USABLE_SAMPLES_PER_PERIOD * sample_period)
    )


def required_sample_period(frequency: float) -> float:
    """Return the longest sample period [s] whose usable bandwidth reaches ``frequency`` [Hz]."""
    if not frequency > 0:
        raise ValueError(f"frequency must be positive, got {frequency}")
    return 1.0 / (USABLE_SAMPLES_PER_PERIOD * frequency)


def tooth_pass_frequency(spindle_speed: float, flutes: int) -> float:
    """Return the tooth-pass frequency [Hz] of a spindle speed [min⁻¹] and a flute count."""
    return spindle_speed * flutes / 60.0


def _words(text: str) -> list[str]:
    """Lower-case words of a name: split at non-letters and at camelCase humps."""
    return [w.lower() for w in re.findall(r"[A-Z]?[a-z]+|[A-Z]+(?![a-z])|\d+", text)]


def signal_kind(info: ChannelInfo) -> tuple[str | None, str]:
    """Tell from the export's words whether a channel is a command or an actual value.

    Parameters
    ----------
    info : ChannelInfo
        The channel (name, description and the vendor's symbol name are read).

    Returns
    -------
    kind : {"command", "actual"} or None
        None when the export does not say (or says both).
    evidence : str
        The word that decided, and where it was found (empty when none).
    """
    found: dict[str, str] = {}
    sources = (("name", info.name), ("description", info.description),
               ("symbol", info.vendor.get("SymbolName", "")))  # fmt: skip
    for where, text in sources:
        lowered = text.lower()
        words = set(_words(text))
        for kind, tokens, parts in (("command", _COMMAND, _COMMAND_PARTS),
                                    ("actual", _ACTUAL, _ACTUAL_PARTS)):  # fmt: skip
            hit = next((w for w in words if w in tokens), None) or next(
                (p for p in parts if p in lowered), None
            )
            if hit and kind not in found:
                found[kind] = f"{hit!r} in its {where}"
    if len(found) == 1:
        kind, evidence = next(iter(found.items()))
        return kind, evidence
    if len(found) == 2:
        return None, f"both {found['command']} and {found['actual']}"
    return None, ""


def _quantity(info: ChannelInfo) -> str | None:
    units_type = info.vendor.get("unitsType", "").lower()
    text = f"{info.name} {info.description}"
    words, lowered = set(_words(text)), text.lower()
    for quantity, tokens, parts in _QUANTITIES:
        if units_type.startswith(quantity) or words & tokens or any(p in lowered for p in parts):
            return quantity
    unit = info.unit.strip()
    return {"A": "current", "mA": "current", "Nm": "torque", "N": "force"}.get(unit)


@dataclass(frozen=True)
class ChannelDescription:
    """One channel of a file, as :func:`describe_file` found it.

    Parameters
    ----------
    info : ChannelInfo
        Name, description, unit, data type, stated period, vendor metadata.
    samples : int
        Samples read.
    minimum, maximum : float or None
        Range of the raw values (file units); None without samples or for text.
    sample_period : float or None
        [s], from the channel's time (or stated); None when the file has no time for it.
    start, end : float or None
        First and last time [s].
    gaps : int
        Gaps in its time.
    missing : int
        Samples missing in those gaps.
    bandwidth : Bandwidth or None
        What the sample period allows.
    kind : str or None
        ``"command"`` or ``"actual"`` where the export says so.
    kind_evidence : str
        Why.
    quantity : str or None
        ``"current"``, ``"torque"``, ``"force"``, ``"velocity"``, ``"position"`` where the
        words or units say so.
    error : str or None
        Why the channel could not be read (text column, bad cell), else None.
    """

    info: ChannelInfo
    samples: int = 0
    minimum: float | None = None
    maximum: float | None = None
    sample_period: float | None = None
    start: float | None = None
    end: float | None = None
    gaps: int = 0
    missing: int = 0
    bandwidth: Bandwidth | None = None
    kind: str | None = None
    kind_evidence: str = ""
    quantity: str | None = None
    error: str | None = None

    @property
    def name(self) -> str:
        """The channel's name in the file."""
        return self.info.name


@dataclass(frozen=True)
class FileDescription:
    """A trace file as :func:`describe_file` found it.

    Parameters
    ----------
    path, format : str
        The file and its format.
    meta : dict
        File-level facts (start time, scope name, delimiter, ...).
    channels : tuple of ChannelDescription
        Every channel, in file order.
    time : str
        Where the channels' time comes from (own clocks, a column, none).
    warnings : tuple of str
        What the reader could not tell (names hidden by a space delimiter, ...).
    read : ReadResult or None
        With a mapping: the mapped trace (gaps allowed).
    notes : tuple of str
        With a mapping: what to know about it (a current that is an actual value, the force
        bandwidth of its sample period).
    """

    path: str
    format: str
    meta: dict[str, Any] = field(default_factory=dict)
    channels: tuple[ChannelDescription, ...] = ()
    time: str = ""
    warnings: tuple[str, ...] = ()
    read: ReadResult | None = None
    notes: tuple[str, ...] = ()


def describe_file(
    path: str | os.PathLike[str],
    mapping: SignalMapping | None = None,
    *,
    resample: str | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
) -> FileDescription:
    """Describe every channel of a trace file; with a mapping, read the mapped trace too.

    Parameters
    ----------
    path : str or path-like
        The file (any format of :mod:`cutforce.io.readers`).
    mapping : SignalMapping, optional
        A machine file's ``[signals]`` table: the trace it maps is read as
        :func:`~cutforce.io.read_file` reads it, gaps allowed.
    resample : {"hold", "linear"}, optional
        Passed to the read of the mapped trace.
    chunk_size : int
        Samples read at a time (memory does not grow with the file).

    Returns
    -------
    FileDescription

    Raises
    ------
    TraceFormatError
        If the file cannot be opened; with a mapping, if the mapped trace cannot be read.
    """
    source = open_source(path)
    time_column, time_scale, time_note = _file_time(source, mapping)
    file_period = mapping.sample_period if mapping is not None and not time_column else None
    stats = _scan(source, [n for n, i in source.channels.items() if i.numeric],
                  time_column, time_scale, chunk_size, file_period)  # fmt: skip
    channels = []
    for name, info in source.channels.items():
        kind, evidence = signal_kind(info)
        entry = stats.get(name, {"error": "text, not numbers"})
        period = entry.get("period")
        channels.append(ChannelDescription(
            info=info, samples=entry.get("samples", 0), minimum=entry.get("min"),
            maximum=entry.get("max"), sample_period=period, start=entry.get("start"),
            end=entry.get("end"), gaps=entry.get("gaps", 0), missing=entry.get("missing", 0),
            bandwidth=force_bandwidth(period) if period else None, kind=kind,
            kind_evidence=evidence, quantity=_quantity(info), error=entry.get("error"),
        ))  # fmt: skip
    read, notes = None, ()
    if mapping is not None:
        read = read_file(path, mapping, allow_gaps=True, resample=resample)
        notes = mapping_notes(read)
    return FileDescription(
        path=str(path), format=source.format, meta=dict(source.meta), channels=tuple(channels),
        time=time_note, warnings=tuple(source.warnings), read=read, notes=notes,
    )  # fmt: skip


def _file_time(source: Source, mapping: SignalMapping | None) -> tuple[str | None, float, str]:
    """Find the time column of channels without their own clock, its scale to s, a note."""
    if all(info.clock for info in source.channels.values()):
        return None, 1.0, "each channel's own time axis"
    if mapping is not None and mapping.time is not None:
        column = source.find(mapping.time.column)
        if column is not None:
            return column, mapping.time.scale, f"column {column!r} (signals.time)"
    if source.find("time") is not None:
        return source.find("time"), 1.0, "column 'time' [s]"
    for name, info in source.channels.items():
        if info.numeric and _TIME_NAME.match(name):
            lowered = name.lower()
            scale = next((s for u, s in _TIME_UNITS if re.search(rf"(^|[_\[\( ]){u}\b", lowered)),
                         1.0)  # fmt: skip
            unit = format_duration(scale).split()[-1] if scale != 1.0 else "s"
            return name, scale, f"column {name!r}, taken as time in {unit} from its name"
    period = mapping.sample_period if mapping is not None else None
    if period:
        return None, 1.0, f"signals.sample_period ({format_duration(period)})"
    return None, 1.0, "none found (name a time column, or set signals.sample_period)"


def _scan(
    source: Source, names: Sequence[str], time_column: str | None, time_scale: float,
    chunk_size: int, file_period: float | None = None,
) -> dict[str, dict[str, Any]]:
    """Count, range and time base of each channel, in one pass (per channel if one fails)."""
    try:
        return _scan_once(source, names, time_column, time_scale, chunk_size, file_period)
    except TraceFormatError:
        if len(names) == 1:
            raise
    stats: dict[str, dict[str, Any]] = {}
    for name in names:
        try:
            stats.update(
                _scan_once(source, [name], time_column, time_scale, chunk_size, file_period)
            )
        except TraceFormatError as exc:
            stats[name] = {"error": str(exc).removeprefix(f"{source.path}: ")}
    return stats


def _scan_once(
    source: Source, names: Sequence[str], time_column: str | None, time_scale: float,
    chunk_size: int, file_period: float | None = None,
) -> dict[str, dict[str, Any]]:
    wanted = list(dict.fromkeys([*names, *([time_column] if time_column else [])]))
    stats: dict[str, dict[str, Any]] = {n: {"samples": 0} for n in names}
    checkers: dict[str, TimeChecker] = {}
    pending: dict[str, list[tuple[np.ndarray, Any]]] = {}
    for piece in source.pieces(wanted, chunk_size):
        for name in names:
            part = piece.get(name)
            if part is None or part.values.size == 0:
                continue
            entry = stats[name]
            entry["samples"] += part.values.size
            finite = part.values[np.isfinite(part.values)]
            if finite.size:
                entry["min"] = min(entry.get("min", math.inf), float(finite.min()))
                entry["max"] = max(entry.get("max", -math.inf), float(finite.max()))
            time = part.time
            if time is None and time_column is not None:
                time = piece[time_column].values * time_scale
            if time is None:
                continue
            entry.setdefault("start", float(time[0]))
            entry["end"] = float(time[-1])
            clock = source.channels[name].clock or "file"
            if clock not in checkers:
                info = source.channels[name]
                checkers[clock] = TimeChecker(source.path, clock, allow_gaps=True,
                                              stated_period=info.stated_period,
                                              resolution=info.time_resolution)  # fmt: skip
            entry["clock"] = clock
            if name == next(n for n in names if (source.channels[n].clock or "file") == clock):
                _feed(checkers[clock], pending.setdefault(clock, []), time, part.where)
    for clock, checker in checkers.items():
        _feed(checker, pending.get(clock, []), None, None)
    for name, entry in stats.items():
        if "clock" not in entry and file_period and not source.channels[name].clock:
            entry["period"] = file_period
            continue
        checker = checkers.get(entry.get("clock", ""))
        if checker is not None and checker.period is not None and math.isfinite(checker.period):
            entry["period"] = checker.period
            entry["gaps"] = len(checker.gaps)
            entry["missing"] = sum(g.missing for g in checker.gaps)
    return stats


def _feed(checker: TimeChecker, pending: list, time: np.ndarray | None, where: Any) -> None:
    """Check a clock's next time piece (held back until the period is known)."""
    if time is not None:
        pending.append((time, where))
    held = sum(t.size for t, _ in pending)
    if checker.period is None and (held >= checker.needs or time is None) and held:
        checker.estimate(np.concatenate([t for t, _ in pending]))
    if checker.period is not None:
        for piece_time, piece_where in pending:
            checker.check(piece_time, piece_where)
        pending.clear()


def mapping_notes(read: ReadResult | TraceStream) -> tuple[str, ...]:
    """Return what to know about a mapped trace.

    A current that is an actual value, the force bandwidth of its sample period, resampling.

    Parameters
    ----------
    read : ReadResult or TraceStream
        A batch read, or a stream after its last chunk (its ``columns``, ``channels``,
        ``time_base`` and ``provenance``).

    Returns
    -------
    tuple of str
    """
    notes = []
    column = read.columns.get("current")
    info = read.channels.get("current")
    kind, evidence = signal_kind(info) if info is not None else (None, "")
    if kind == "actual":
        notes.append(
            f"current is mapped to {column!r}, an actual value ({evidence}): "
            "cutforce models the current command; the actual current lags it by the current "
            "loop (map the setpoint if the trace has it)"
        )
    elif kind == "command":
        notes.append(f"current {column!r} is a command ({evidence})")
    assert read.time_base is not None
    period = read.time_base.sample_period
    if period and math.isfinite(period):
        band = force_bandwidth(period)
        notes.append(
            f"sampled every {format_duration(period)}: force {band.describe()}; a tooth pass "
            f"of f Hz needs a sample period of at most 1/(10 f)"
        )
    if "resample" in read.provenance:
        r = read.provenance["resample"]
        notes.append(
            f"resampled ({r['method']}) onto {format_duration(r['sample_period'])}, the "
            f"period of {r['reference']}"
        )
    return tuple(notes)
