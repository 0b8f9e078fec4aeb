"""Writers of CNC exports laid out exactly as the controls' own software writes them.

Used by the tests to reproduce every exporter setting without the vendor software:

* :func:`write_scope_export`: a TwinCAT 3 Scope View CSV export as Beckhoff's exporter writes
  it (project lines with a FILETIME and a localized date, two blank lines, the 17-row channel
  header with ``SampleTime[ms]`` always written with a decimal comma, a blank line, the data,
  an optional ``EOF``); ``sorted`` groups the channels of one sample time behind one time
  column, the default gives every channel its own; a group that has ended is written as
  ``" "`` cells, and the cells after the last group still running are left out (as in the
  genuine exports of the pytcs test suite).
* :func:`write_sinumerik_trace`: a SINUMERIK Solution Line trace XML: every signal on its own
  interval, each ``<rec>`` carrying only the values that changed since the record before, no
  record where nothing changed.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FILETIME_EPOCH = dt.datetime(1601, 1, 1, tzinfo=dt.UTC)
START = dt.datetime(2022, 5, 2, 13, 56, 24, 376000, tzinfo=dt.UTC)  # pytcs sample export


def filetime(moment: dt.datetime) -> int:
    return (moment - FILETIME_EPOCH) // dt.timedelta(microseconds=1) * 10


@dataclass
class ScopeChannel:
    """One Scope channel: name, sample time [ms], values (its time is k * sample time)."""

    name: str
    sample_time_ms: float
    values: list[str]
    data_type: str = "REAL64"
    symbol: str = "MAIN.var_LREAL"
    comment: str = ""
    unit: str = "(None)"
    start_ms: float = 0.0
    meta: dict[str, str] = field(default_factory=dict)


def _ms(value: float) -> str:
    text = f"{value:.6f}".rstrip("0").rstrip(".")
    return "0" if text in ("", "-0") else text


def write_scope_export(
    path: Path,
    channels: list[ScopeChannel],
    *,
    delimiter: str = "\t",
    decimal: str = ".",
    layout: str = "sorted",
    eof: bool = False,
    full_timestamp: bool = False,
    newline: str = "\n",
    encoding: str = "utf-8",
) -> Path:
    d = delimiter
    groups: list[list[ScopeChannel]] = []
    if layout == "sorted":
        by_time: dict[float, list[ScopeChannel]] = {}
        for channel in channels:
            by_time.setdefault(channel.sample_time_ms, []).append(channel)
        groups = list(by_time.values())
    else:
        groups = [[c] for c in channels]
    start = filetime(START)
    duration_ms = max(c.start_ms + (len(c.values) - 1) * c.sample_time_ms for c in channels)
    end = start + round(duration_ms * 1e4)
    q = '"' if d == " " else ""  # the space export quotes texts holding spaces
    trailing = d if d in ";:," else ""
    key_start = f'{q}Starttime of export{q}' if q else "Starttime of export"
    key_end = f'{q}Endtime of export{q}' if q else "Endtime of export"
    lines = [
        f"Name{d}{q}tc3_scope_cutforce{q}{trailing}",
        f"File{d}{q}C:\\TwinCAT\\Scope\\cutforce_x.csv{q}{trailing}",
        f"{key_start}{d}{start}{d}{q}Montag, 2. Mai 2022{q}{d}15:56:24.376",
        f"{key_end}{d}{end}{d}{q}Montag, 2. Mai 2022{q}{d}15:56:25.375",
        "",
        "",
    ]
    keys = [
        ("Name", lambda c: c.name),
        ("SymbolComment", lambda c: c.comment),
        ("Data-Type", lambda c: c.data_type),
        ("SampleTime[ms]", lambda c: _ms(c.sample_time_ms).replace(".", ",")),
        ("VariableSize", lambda c: "8" if c.data_type.endswith("64") else "4"),
        ("SymbolBased", lambda c: "True"),
        ("IndexGroup", lambda c: "16448"),
        ("IndexOffset", lambda c: "385048"),
        ("SymbolName", lambda c: c.symbol),
        ("NetID", lambda c: "192.168.178.20.1.1"),
        ("Port", lambda c: "851"),
        ("Offset", lambda c: c.meta.get("Offset", "0")),
        ("ScaleFactor", lambda c: c.meta.get("ScaleFactor", "1")),
        ("BitMask", lambda c: "0xffffffffffffffff"),
        ("Unit", lambda c: c.unit),
        ("Unit ScaleFactor", lambda c: c.meta.get("Unit ScaleFactor", "1")),
        ("Unit Offset", lambda c: c.meta.get("Unit Offset", "0")),
    ]
    for key, value in keys:
        lines.append(d.join(cell for g in groups for cell in (key, *(value(c) for c in g))))
    lines.append("")
    rows = max(len(g[0].values) for g in groups)
    for k in range(rows):
        cells: list[str] = []
        running = 0
        for g in groups:
            n = len(g[0].values)
            if k < n:
                t_ms = g[0].start_ms + k * g[0].sample_time_ms
                if full_timestamp:
                    stamp = str(start + round(t_ms * 1e4))
                else:
                    stamp = _ms(t_ms).replace(".", decimal)
                cells += [stamp, *(c.values[k].replace(".", decimal) for c in g)]
                running = len(cells)
            else:
                cells += [" "] * (len(g) + 1)
        lines.append(d.join(cells[:running]))
    if eof:
        lines.append("EOF")
    path.write_bytes((newline.join(lines) + newline).encode(encoding))
    return path


# ---------------------------------------------------------------------------------------------
# SINUMERIK


@dataclass
class TraceSignal:
    """One SINUMERIK trace signal sampled every ``interval`` [s] (values on its grid)."""

    id: str
    name: str
    description: str
    interval: float
    values: np.ndarray
    units_type: str = ""


def write_sinumerik_trace(
    path: Path, signals: list[TraceSignal], *, t0: float = 0.0, encoding: str = "UTF-8"
) -> Path:
    """Write the sparse, sample-and-hold records of ``signals`` (first record complete)."""
    events: dict[int, dict[str, str]] = {}
    base = min(s.interval for s in signals)
    for s in signals:
        step = round(s.interval / base)
        last = None
        for k, value in enumerate(s.values):
            text = repr(float(value)) if not float(value).is_integer() else str(int(value))
            if text != last:
                events.setdefault(k * step, {})[s.id] = text
                last = text
    lines = [
        f'<?xml version="1.0" encoding="{encoding}"?>',
        "<!--XML file generated by SINUMERIK Solution Line Trace-->",
        '<traceSession version="1.0">',
        '  <traceCaptureSetup name="cut X1"/>',
        "  <traceData>",
        '    <dataFrame name="Session 1" startTime="2024-05-13T09:00:00.000">',
    ]
    for s in signals:
        lines.append(
            f'      <dataSignal id="{s.id}" interval="{s.interval:.6f}" '
            f'datapointCount="{len(s.values)}" name="{s.name}" description="{s.description}" '
            f'unitsType="{s.units_type}"/>'
        )
    for tick in sorted(events):
        values = " ".join(f'{k}="{v}"' for k, v in sorted(events[tick].items()))
        lines.append(f'      <rec time="{t0 + tick * base:.6f}" {values}/>')
    lines += ["    </dataFrame>", "  </traceData>", "</traceSession>"]
    path.write_bytes(("\n".join(lines) + "\n").encode(encoding))
    return path
