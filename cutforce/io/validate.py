"""Checks on servo traces read from files: located, one-line errors.

Every reader runs these checks before it hands out a :class:`~cutforce.trace.Trace`, and every
command can run :func:`validate_trace` on a trace it got elsewhere. A failed check raises a
:class:`TraceFormatError` (a ``ValueError``) whose message is one line naming the file, the
column and the row (:mod:`cutforce.io.errors`); time axes are checked by
:mod:`cutforce.io.timebase`.

Plausibility limits catch a wrong ``scale`` in the machine file's ``[signals]`` table (mA read
as A, nm as µm) and encoder wrap-around: a current above :data:`MAX_CURRENT`, a table that
travels further than :data:`MAX_STROKE`, or a motor angle step that implies more than
:data:`MAX_MOTOR_SPEED`. Given the screw lead, the two encoders must also agree: a
full-closed ball-screw axis moves the table by the motor angle times ``lead/2π``, to within
its elastic deflection (micrometres), so that once the table has travelled
:data:`AGREEMENT_TRAVEL` the least-squares slope of table position on that motor travel must
lie within :data:`AGREEMENT_TOLERANCE` of 1 — a scale off by a factor (a unit typo, counts
per revolution for per-millimetre), a wrong lead or a reversed encoder does not (simulated
stages: 1.000 on idling runs and cuts, 1.002–1.009 on sweeps, whose table moves by its
resonances too).
"""

from __future__ import annotations

import math

import numpy as np

from cutforce.io.errors import (
    BadValueError,
    ImplausibleSignalError,
    MissingColumnError,
    TimeBaseError,
    TraceFormatError,
    Where,
    check_finite,
    format_duration,
    parse_column,
)
from cutforce.io.timebase import (
    PERIOD_TOLERANCE,
    PERIOD_WINDOW,
    STEP_TOLERANCE,
    Gap,
    TimeBase,
    TimeChecker,
    check_time,
)
from cutforce.trace import Trace

__all__ = [
    "AGREEMENT_TOLERANCE",
    "AGREEMENT_TRAVEL",
    "MAX_CURRENT",
    "MAX_MOTOR_SPEED",
    "MAX_STROKE",
    "PERIOD_TOLERANCE",
    "PERIOD_WINDOW",
    "STEP_TOLERANCE",
    "BadValueError",
    "Gap",
    "ImplausibleSignalError",
    "MissingColumnError",
    "PlausibilityChecker",
    "TimeBase",
    "TimeBaseError",
    "TimeChecker",
    "TraceFormatError",
    "Where",
    "check_finite",
    "check_plausible",
    "check_time",
    "format_duration",
    "parse_column",
    "validate_trace",
]

MAX_CURRENT = 1000.0
"""Largest plausible motor current command [A] (1 kA)."""
MAX_STROKE = 2.0
"""Largest plausible table travel within one trace [m]."""
MAX_MOTOR_SPEED = 20_000.0
"""Largest plausible motor speed [min^-1]."""
AGREEMENT_TRAVEL = 0.1e-3
"""Table travel [m] from which the encoders' agreement is judged."""
AGREEMENT_TOLERANCE = 0.05
"""Largest relative deviation of the table-on-motor travel slope from 1."""


# ---------------------------------------------------------------------------------------------
# Physical plausibility


class PlausibilityChecker:
    """Refuse signals outside physical limits (a wrong scale, a wrapped encoder), piecewise.

    Holds the table's travel so far and the last motor angle, so that a streamed trace is
    judged as the whole would be (:func:`check_plausible` is one piece).

    Parameters
    ----------
    path : str
        The file, for messages.
    columns : dict, optional
        Source column of each channel, for messages.
    screw_lead : float, optional
        The machine's lead [m/rev]: the two encoders are compared (module docstring).
    """

    def __init__(
        self, path: str, columns: dict[str, str] | None = None, screw_lead: float | None = None
    ) -> None:
        self.path = path
        self.columns = columns or {}
        self.screw_lead = screw_lead
        self._low = math.inf
        self._high = -math.inf
        self._angle: float | None = None
        self._time: float | None = None
        # sums for the slope of table position on motor travel, about the first sample
        self._origin: tuple[float, float] | None = None
        self._sums = np.zeros(5)  # n, Σx, Σy, Σx², Σxy
        self._agreed = False

    def _source(self, name: str) -> str:
        return f"column {self.columns.get(name, name)!r}"

    def check(
        self,
        time: np.ndarray,
        current: np.ndarray,
        motor_angle: np.ndarray,
        table_position: np.ndarray,
        wheres: dict[str, Where],
    ) -> None:
        """Check the next piece of the three signals [s, A, rad, m].

        ``wheres`` gives each channel's rows (``current``, ``motor_angle``,
        ``table_position``).

        Raises
        ------
        ImplausibleSignalError
            For a current above :data:`MAX_CURRENT`, a table travel beyond
            :data:`MAX_STROKE` or a motor-angle step implying more than
            :data:`MAX_MOTOR_SPEED`; the message names the column, the row and the
            ``[signals]`` scale to check; or, given the screw lead, for encoders that
            disagree (naming both columns, their scales and the lead).
        """
        over = np.flatnonzero(np.abs(current) > MAX_CURRENT)
        if over.size:
            i = int(over[0])
            raise ImplausibleSignalError(
                f"{self.path}: current of {current[i]:.6g} A at {wheres['current'].row(i)} "
                f"({self._source('current')}) exceeds {MAX_CURRENT:g} A: "
                "check signals.current.scale"
            )
        if table_position.size:
            high = np.maximum.accumulate(np.maximum(table_position, self._high))
            low = np.minimum.accumulate(np.minimum(table_position, self._low))
            span = high - low
            beyond = np.flatnonzero(span > MAX_STROKE)
            if beyond.size:
                i = int(beyond[0])
                raise ImplausibleSignalError(
                    f"{self.path}: the table travels {span[i]:.6g} m by "
                    f"{wheres['table_position'].row(i)} ({self._source('table_position')}), "
                    f"more than a plausible stroke of {MAX_STROKE:g} m: "
                    "check signals.table_position.scale"
                )
            self._high, self._low = float(high[-1]), float(low[-1])
        if motor_angle.size:
            if self._angle is None:
                d_angle, d_time, first = np.diff(motor_angle), np.diff(time), 1
            else:
                d_angle = np.diff(motor_angle, prepend=self._angle)
                d_time, first = np.diff(time, prepend=self._time), 0
            limit = MAX_MOTOR_SPEED * 2.0 * math.pi / 60.0  # rad/s
            speed = np.abs(d_angle) / d_time
            fast = np.flatnonzero(speed > limit)
            if fast.size:
                j = int(fast[0])
                raise ImplausibleSignalError(
                    f"{self.path}: the motor angle steps {d_angle[j]:.6g} rad at "
                    f"{wheres['motor_angle'].row(j + first)} ({self._source('motor_angle')}), "
                    f"{speed[j] * 60.0 / (2.0 * math.pi):.3g} min^-1 > {MAX_MOTOR_SPEED:g} "
                    "min^-1: check signals.motor_angle.scale (or a wrapping encoder count)"
                )
            self._angle, self._time = float(motor_angle[-1]), float(time[-1])
        if self.screw_lead is not None and motor_angle.size and not self._agreed:
            self._agreement(motor_angle, table_position, wheres)

    def _agreement(
        self, motor_angle: np.ndarray, table_position: np.ndarray, wheres: dict[str, Where]
    ) -> None:
        """Accumulate the encoders' travel and judge their slope once the table moved."""
        assert self.screw_lead is not None
        if self._origin is None:
            self._origin = (float(motor_angle[0]), float(table_position[0]))
        x = (motor_angle - self._origin[0]) * (self.screw_lead / (2.0 * math.pi))
        y = table_position - self._origin[1]
        self._sums += (x.size, x.sum(), y.sum(), np.dot(x, x), np.dot(x, y))
        if self._high - self._low < AGREEMENT_TRAVEL:
            return
        n, sx, sy, sxx, sxy = self._sums
        var = sxx - sx * sx / n
        slope = (sxy - sx * sy / n) / var if var > 0 else math.nan
        self._agreed = True  # judged once, on the first stretch with enough travel
        if abs(slope - 1.0) <= AGREEMENT_TOLERANCE:
            return
        table = wheres["table_position"].row(table_position.size - 1)
        raise ImplausibleSignalError(
            f"{self.path}: the table ({self._source('table_position')}) moved {slope:.4g}"
            f" times what the motor angle ({self._source('motor_angle')}) times the screw lead"
            f" {self.screw_lead * 1e3:g} mm/rev says, up to {table}; a full-closed axis moves"
            f" within {AGREEMENT_TOLERANCE:.0%} of 1: check signals.motor_angle.scale,"
            " signals.table_position.scale (units, sign) and drive.screw_lead"
        )


def check_plausible(
    where: Where,
    time: np.ndarray,
    current: np.ndarray,
    motor_angle: np.ndarray,
    table_position: np.ndarray,
    columns: dict[str, str] | None = None,
) -> None:
    """Refuse signals outside physical limits (a wrong scale, a wrapped encoder).

    Parameters
    ----------
    where : Where
        File and rows, for error messages.
    time, current, motor_angle, table_position : ndarray, shape (n,)
        Channels in SI units [s, A, rad, m].
    columns : dict, optional
        Source column of each channel, for error messages.

    Raises
    ------
    ImplausibleSignalError
        See :meth:`PlausibilityChecker.check`.
    """
    wheres = dict.fromkeys(("current", "motor_angle", "table_position"), where)
    PlausibilityChecker(where.path, columns).check(
        time, current, motor_angle, table_position, wheres
    )


def validate_trace(
    trace: Trace,
    *,
    sample_period: float | None = None,
    allow_gaps: bool = False,
    where: Where | None = None,
) -> TimeBase:
    """Run every check on a trace: finite values, regular time, plausible signals.

    Parameters
    ----------
    trace : Trace
        The trace (errors name ``trace.meta.source``, or ``"trace"``).
    sample_period : float, optional
        The machine file's ``[signals] sample_period`` [s] to compare with.
    allow_gaps : bool
        Report gaps instead of raising.
    where : Where, optional
        File and rows for messages; by default the trace's source, naming samples.

    Returns
    -------
    TimeBase
        Sample period and gaps.

    Raises
    ------
    TraceFormatError
        The first failed check, as a one-line message.
    """
    where = where or Where(trace.meta.source or "trace")
    for name, values in trace.channels().items():
        check_finite(where, name, values)
    base = check_time(where, trace.time, sample_period=sample_period, allow_gaps=allow_gaps)
    check_plausible(where, trace.time, trace.current, trace.motor_angle, trace.table_position)
    return base


