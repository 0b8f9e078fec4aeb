"""What the commands share: one-line errors, warnings, progress, parsing, JSON output.

Exit codes of every command: 0 on success, 1 when the command fails (a ``ValueError`` or
``OSError`` reported as one red ``error: ...`` line on stderr, naming the file and the column
or row), 2 on usage errors (click's convention).
"""

from __future__ import annotations

import contextlib
import json
import math
import re
import shlex
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import click
from rich.console import Console
from rich.text import Text

from cutforce.methods import METHODS  # light: the registry loads no observer

if TYPE_CHECKING:
    from rich.progress import Progress, TaskID

    from cutforce.estimation import EstimatorSettings
    from cutforce.friction import FrictionMap
    from cutforce.identification.stage_file import StageFile
    from cutforce.machine import Machine
    from cutforce.stage import StageParameters

__all__ = [
    "MACHINE_HELP",
    "RESAMPLE_HELP",
    "TRACE_SUFFIXES",
    "EstimatorFiles",
    "TraceProgress",
    "check_trace_suffix",
    "command_line",
    "dump_json",
    "dump_records",
    "error_line",
    "fail_on_error",
    "fmt",
    "kalman_doubts",
    "load_estimator",
    "machine_option",
    "method_option",
    "numbers_option",
    "parse_numbers",
    "resample_option",
    "stage_option",
    "stderr",
    "warn",
]

TRACE_SUFFIXES: tuple[str, ...] = (".parquet", ".csv")
"""Suffixes of the trace files cutforce writes."""
MACHINE_HELP = "Machine file (TOML): catalog values and the [signals] column mapping."
"""Help of ``--machine`` on the commands that read traces with it."""


def machine_option(help: str = MACHINE_HELP) -> Any:
    """Return the ``--machine FILE`` option (required), passed as ``machine_path``."""
    return click.option("--machine", "machine_path", required=True,
                        type=click.Path(dir_okay=False, path_type=Path), help=help)


def stage_option(help: str = "Stage file written by cutforce identify.") -> Any:
    """Return the ``--stage FILE`` option (required), passed as ``stage_path``."""
    return click.option("--stage", "stage_path", required=True,
                        type=click.Path(dir_okay=False, path_type=Path), help=help)


def method_option(help: str, default: str = "medob") -> Any:
    """Return the ``--method NAME`` option: a registered method, default ``medob``."""
    return click.option("--method", type=click.Choice(tuple(METHODS)), default=default,
                        show_default=True, help=help)


RESAMPLE_HELP = (
    "Bring mapped channels of different sample periods onto the finest one: hold (last"
    " sample) or linear (interpolated); recorded in the output's provenance. Without it"
    " such a mapping is refused."
)
"""Help of ``--resample`` on the commands that read traces."""


def resample_option(help: str = RESAMPLE_HELP) -> Any:
    """Return the ``--resample hold|linear`` option (default: none), passed as ``resample``.

    The choices are :data:`cutforce.io.RESAMPLE_METHODS`, written out so that ``--help``
    loads no numerics.
    """
    return click.option("--resample", type=click.Choice(("hold", "linear")), default=None,
                        help=help)


@dataclass(frozen=True)
class EstimatorFiles:
    """What an estimating command read from its files (:func:`load_estimator`).

    Parameters
    ----------
    machine : Machine
    stage : StageParameters
    settings : EstimatorSettings
    friction : FrictionMap or None
    """

    machine: Machine
    stage: StageParameters
    settings: EstimatorSettings
    friction: FrictionMap | None


def load_estimator(
    machine_path: Path,
    stage_path: Path,
    friction_path: Path | None,
    method: str,
    console: Console,
    lag_compensation: bool = True,
) -> EstimatorFiles:
    """Read the machine, stage and friction files of an estimate; warn about the friction map.

    What ``cutforce estimate``, ``monitor`` and ``live`` share: the settings for the
    machine, the friction map checked against them and the stage (each problem a
    ``warning: ...`` line on ``console``), or a warning that there is no map.

    Parameters
    ----------
    machine_path, stage_path : Path
        Machine file (TOML) and stage file (``cutforce identify``).
    friction_path : Path, optional
        Friction map (``cutforce friction``).
    method : str
        Estimator.
    console : rich.console.Console
        Where warnings go.
    lag_compensation : bool
        Current-response filter and dead-time alignment.

    Returns
    -------
    EstimatorFiles

    Raises
    ------
    ValueError, OSError
        A file that cannot be read, naming it.
    """
    from cutforce.estimation import EstimatorSettings, check_friction
    from cutforce.friction import load_friction
    from cutforce.identification.stage_file import read_stage_file
    from cutforce.machine import load_machine

    machine = load_machine(machine_path)
    stage_file = read_stage_file(stage_path, machine)
    stage = stage_file.observer_stage(method)
    if method == "kalman":
        for message in kalman_doubts(stage_file):
            warn(console, f"{stage_path}: {message}")
    settings = EstimatorSettings.for_machine(machine, method, lag_compensation)
    fmap = None
    if friction_path is not None:
        fmap = load_friction(friction_path)
        for message in check_friction(fmap, settings, stage, str(friction_path)):
            warn(console, message)
    else:
        warn(console, "no --friction map: the estimate includes the friction force")
    return EstimatorFiles(machine, stage, settings, fmap)


def kalman_doubts(stage_file: StageFile) -> list[str]:
    """Return what the stage file's identification said against the Kalman observer.

    Parameters
    ----------
    stage_file : StageFile
        From :func:`~cutforce.identification.stage_file.read_stage_file`.

    Returns
    -------
    list of str
        One sentence per recorded warning with a code in
        :data:`~cutforce.identification.verdict.KALMAN_DOUBTS`.
    """
    from cutforce.identification.verdict import KALMAN_DOUBTS

    out = []
    for line in stage_file.identification.get("warnings", []):
        code = line[1:line.index("]")] if line.startswith("[") and "]" in line else ""
        if code in KALMAN_DOUBTS:
            if code == "undetermined-lag":
                out.append(f"the identification warned {line}; consider --method medob")
            elif code == "workpiece-site":
                out.append(f"the identification warned {line}; MEDOB (--method medob) needs"
                           " no chain")
            else:
                out.append(f"the identification warned {line}; the Kalman observer needs"
                           " that chain, MEDOB (--method medob) does not")
    return out


def stderr() -> Console:
    """Return a console on stderr (made per call, so that click's CliRunner captures it)."""
    return Console(stderr=True)


def error_line(exc: BaseException) -> Text:
    """Return ``error: <message>`` in red, the message on one line."""
    message = " ".join(str(exc).split()) or type(exc).__name__
    return Text("error: ", style="bold red") + Text(message, style="red")


@contextlib.contextmanager
def fail_on_error() -> Iterator[None]:
    """Turn a ValueError or OSError into one red line on stderr and exit code 1."""
    try:
        yield
    except (ValueError, OSError) as exc:
        stderr().print(error_line(exc), soft_wrap=True)
        raise click.exceptions.Exit(1) from exc


def warn(console: Console, message: str) -> None:
    """Print ``warning: <message>`` in yellow, on one line."""
    console.print(Text("warning: ", style="bold yellow")
                  + Text(" ".join(message.split()), style="yellow"), soft_wrap=True)


def fmt(value: float, spec: str = ".4g") -> str:
    """Format a number for a table; ``-`` for NaN or inf."""
    return "-" if not math.isfinite(value) else format(value, spec)


def check_trace_suffix(ctx: click.Context, param: click.Parameter, value: Path) -> Path:
    """Click callback: a trace file name must end in .parquet or .csv."""
    if value.suffix.lower() not in TRACE_SUFFIXES:
        raise click.BadParameter(f"{value}: file name must end in .parquet or .csv")
    return value


def command_line(ctx: click.Context) -> str:
    """Return the command as typed, rebuilt from the context (non-default options)."""
    # the program is ``cutforce`` however it was invoked (python -m, a test runner)
    words = ["cutforce", *ctx.command_path.split()[1:]]
    for param in ctx.command.params:
        value = ctx.params.get(param.name or "")
        if value is None or value == param.default or value == () or value is False:
            continue
        if isinstance(param, click.Argument):
            words += [str(v) for v in (value if isinstance(value, tuple) else (value,))]
            continue
        flag = param.opts[-1] if isinstance(param, click.Option) else str(param.name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            words += [flag] if v is True else [flag, ",".join(map(str, v))
                                               if isinstance(v, list | tuple) else str(v)]
    return shlex.join(words)


def parse_numbers(text: str, name: str = "value") -> list[float]:
    """Parse ``"1000,2000 4000"`` (commas and/or spaces) into positive finite floats.

    Parameters
    ----------
    text : str
        The option value.
    name : str
        What the numbers are, for the error message.

    Returns
    -------
    list of float

    Raises
    ------
    click.BadParameter
        If a token is not a positive finite number or nothing is given.
    """
    tokens = [t for t in re.split(r"[,\s]+", text.strip()) if t]
    out = []
    for token in tokens:
        try:
            value = float(token)
        except ValueError:
            raise click.BadParameter(f"{token!r} is not a number") from None
        if not (value > 0 and math.isfinite(value)):
            raise click.BadParameter(f"{name} must be positive, got {token}")
        out.append(value)
    if not out:
        raise click.BadParameter(f"give at least one {name}")
    return out


def numbers_option(name: str) -> Any:
    """Click callback parsing a list of positive numbers (see :func:`parse_numbers`)."""

    def convert(ctx: click.Context, param: click.Parameter, value: str | None) -> Any:
        return None if value is None else parse_numbers(value, name)

    return convert


def _jsonable(value: Any) -> Any:
    """Plain JSON values; NaN and inf (not JSON) become null."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dump_json(value: Any) -> str:
    """Return ``value`` as one line of JSON, NaN and inf as null (numpy scalars as numbers)."""
    return json.dumps(_jsonable(value), allow_nan=False)


def dump_records(records: list[dict[str, Any]]) -> str:
    """Return a JSON array with one record per line (parse it whole or line by line)."""
    lines = [json.dumps(_jsonable(r), allow_nan=False) for r in records]
    return "[\n" + ",\n".join(lines) + "\n]"


class TraceProgress:
    """Progress callback for long work: ``progress(fraction)`` with fraction in 0..1.

    On a terminal it drives a transient rich progress bar. Elsewhere (a pipe, a CI log) it
    stays silent unless the run is long, and then prints a plain line at every quarter.

    Parameters
    ----------
    console : rich.console.Console
        Where to draw; normally a console on stderr.
    description : str
        Label of the bar.
    long_after : float
        Seconds after which a run counts as long when the console is not a terminal.
    """

    def __init__(self, console: Console, description: str, long_after: float = 5.0) -> None:
        self.console = console
        self.description = description
        self.long_after = long_after
        self._progress: Progress | None = None
        self._task: TaskID | None = None
        self._start = 0.0
        self._next_milestone = 0.25

    def __enter__(self) -> TraceProgress:
        self._start = time.monotonic()
        if self.console.is_terminal:
            from rich.progress import (  # deferred: only a terminal draws a bar
                BarColumn,
                Progress,
                TaskProgressColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                TaskProgressColumn(),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=self.console,
                transient=True,
            )
            self._progress.start()
            self._task = self._progress.add_task(self.description, total=1.0)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None

    def __call__(self, fraction: float) -> None:
        """Report that ``fraction`` (0..1) of the work is done; out-of-range values are clipped."""
        fraction = float(fraction)
        if math.isnan(fraction):
            return
        fraction = min(max(fraction, 0.0), 1.0)
        if self._progress is not None and self._task is not None:
            self._progress.update(self._task, completed=fraction)
            return
        if fraction < self._next_milestone:
            return
        while self._next_milestone <= fraction:
            self._next_milestone += 0.25
        if time.monotonic() - self._start >= self.long_after:
            self.console.print(f"{self.description}: {fraction:.0%}", highlight=False)
