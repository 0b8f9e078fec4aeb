"""The time axis of a channel: increasing, regular, gaps located; its sample period.

:class:`TimeChecker` judges a channel's time piece by piece, so a streamed file is judged
exactly as the whole file is (:func:`check_time` is the check on one piece).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cutforce.io.errors import TimeBaseError, Where, check_finite, format_duration

__all__ = [
    "PERIOD_TOLERANCE",
    "PERIOD_WINDOW",
    "STEP_TOLERANCE",
    "Gap",
    "TimeBase",
    "TimeChecker",
    "check_time",
]

STEP_TOLERANCE = 0.02
"""A time step counts as one sample period if within this fraction of it (plus the time
column's resolution); a step of k periods within the same tolerance is a gap of k-1 samples."""
PERIOD_TOLERANCE = 1e-3
"""Relative tolerance between the measured and the machine file's (or the file's) period."""
PERIOD_WINDOW = 4096
"""Steps at the start of a channel that measure its sample period (when neither the machine
file nor the file states it): a streamed file fixes its period before the first chunk."""


@dataclass(frozen=True)
class Gap:
    """Missing samples in a trace's time channel.

    Parameters
    ----------
    index : int
        0-based index of the first sample after the gap.
    row : str
        That sample's row, as :meth:`Where.row` names it.
    missing : int
        Number of samples missing.
    duration : float
        Time span of the hole, ``missing * sample_period`` [s] (approximately).
    """

    index: int
    row: str
    missing: int
    duration: float


@dataclass(frozen=True)
class TimeBase:
    """The result of :func:`check_time`.

    Parameters
    ----------
    sample_period : float
        The sample period [s]: the machine file's when given (and confirmed), else the mean
        step between consecutive samples.
    gaps : tuple of Gap
        Gaps found (empty unless gaps were allowed).
    """

    sample_period: float
    gaps: tuple[Gap, ...] = ()


class TimeChecker:
    """Check a channel's time axis piece by piece: increasing, regular steps, gaps located.

    The batch check (:func:`check_time`) is this check on one piece, so a streamed file is
    judged exactly as the whole file would be. The sample period is, in this order, the
    machine file's ``[signals] sample_period``, the period the file states (a Scope
    ``SampleTime[ms]``, a SINUMERIK ``interval``), or the mean single step of the first
    :data:`PERIOD_WINDOW` steps; the first two are checked against the measured steps.

    Parameters
    ----------
    path : str
        The file, for messages.
    column : str
        The time column's name, for messages.
    sample_period : float, optional
        The machine file's ``[signals] sample_period`` [s].
    stated_period : float, optional
        The sample period the file itself states [s].
    resolution : float
        Quantization of the time column [s] (the scale of an integer column), added to the
        step tolerance.
    allow_gaps : bool
        Record gaps instead of raising at the first one.
    """

    def __init__(
        self,
        path: str,
        column: str = "time",
        *,
        sample_period: float | None = None,
        stated_period: float | None = None,
        resolution: float = 0.0,
        allow_gaps: bool = False,
    ) -> None:
        self.path = path
        self.column = column
        self.sample_period = sample_period
        self.stated_period = stated_period
        self.resolution = float(resolution)
        self.allow_gaps = allow_gaps
        self.period: float | None = None
        self.gaps: list[Gap] = []
        self.count = 0
        self._last: float | None = None

    @property
    def needs(self) -> int:
        """Samples :meth:`estimate` wants before the period is fixed.

        A period the file states is checked against the first step (a wrong one shows there);
        otherwise the first :data:`PERIOD_WINDOW` steps measure it.
        """
        return 2 if self.stated_period is not None else PERIOD_WINDOW + 1

    def estimate(self, prefix: np.ndarray) -> float:
        """Fix the sample period from the channel's first samples (see the class docstring).

        Raises
        ------
        TimeBaseError
            If the measured period disagrees with the machine file's or the file's own, or
            there are fewer than 2 samples and no period is given.
        """
        dt = np.diff(np.asarray(prefix[: self.needs], dtype=np.float64))
        dt = dt[np.isfinite(dt) & (dt > 0)]
        measured, quantization = None, 0.0
        if dt.size:
            median = float(np.median(dt))
            single = np.abs(dt - median) <= STEP_TOLERANCE * median + self.resolution
            measured = float(np.mean(dt[single]))
            # Within each run of single steps the quantization telescopes: the mean is good
            # to 2 * resolution per run, shared among all single steps.
            runs = int(dt.size - np.count_nonzero(single)) + 1
            quantization = 2.0 * self.resolution * runs / np.count_nonzero(single)
        for given, label in (
            (self.sample_period, "signals.sample_period is"),
            (self.stated_period, "the file states a sample period of"),
        ):
            if given is None:
                continue
            if measured is not None and not math.isclose(
                measured, given, rel_tol=PERIOD_TOLERANCE, abs_tol=quantization
            ):
                raise TimeBaseError(
                    f"{self.path}: the trace is sampled every {format_duration(measured)} "
                    f"(column {self.column!r}) but {label} {format_duration(given)}"
                )
            self.period = float(given)
            return self.period
        if measured is None:
            if prefix.shape[0] >= 2:  # time never increases: check() names the row
                self.period = math.inf
                return self.period
            raise TimeBaseError(
                f"{self.path}: {prefix.shape[0]} sample(s): cannot tell the sample period "
                "(set signals.sample_period)"
            )
        self.period = measured
        return measured

    def check(self, time: np.ndarray, where: Where) -> None:
        """Check the next piece of the time axis (after :meth:`estimate`).

        Raises
        ------
        TimeBaseError
            Time that does not increase, an irregular step, or a gap (unless allowed),
            naming the row.
        BadValueError
            A NaN or infinite time.
        """
        if self.period is None:
            raise RuntimeError("TimeChecker.check before estimate")  # pragma: no cover
        time = np.asarray(time, dtype=np.float64)
        check_finite(where, self.column, time)
        if time.size == 0:
            return
        if self._last is None:
            dt, first = np.diff(time), 1
        else:
            dt, first = np.diff(time, prepend=self._last), 0
        period = self.period
        backwards = np.flatnonzero(dt <= 0)
        if backwards.size:
            i = int(backwards[0]) + first
            before = time[i - 1] if i > 0 else self._last
            raise TimeBaseError(
                f"{self.path}: time (column {self.column!r}) does not increase at "
                f"{where.row(i)}: {time[i]:.9g} s after {before:.9g} s"
            )
        steps = np.rint(dt / period)
        off = np.abs(dt - steps * period) > STEP_TOLERANCE * period + self.resolution
        irregular = np.flatnonzero(off | (steps < 1))
        if irregular.size:
            i = int(irregular[0]) + first
            raise TimeBaseError(
                f"{self.path}: irregular time step at {where.row(i)} (column {self.column!r}): "
                f"{format_duration(dt[i - first])} after a sample period of "
                f"{format_duration(period)}"
            )
        for j in np.flatnonzero(steps >= 2):
            i = int(j) + first
            gap = Gap(
                where.sample(i), where.row(i), int(steps[j]) - 1, float(dt[j] - period)
            )
            if not self.allow_gaps:
                raise TimeBaseError(
                    f"{self.path}: gap in time (column {self.column!r}) before {gap.row}: "
                    f"{gap.missing} sample(s) missing ({format_duration(gap.duration)})"
                )
            self.gaps.append(gap)
        self._last = float(time[-1])
        self.count += int(time.size)

    def time_base(self) -> TimeBase:
        """Sample period and the gaps found so far."""
        if self.period is None:
            raise RuntimeError("TimeChecker.time_base before estimate")  # pragma: no cover
        return TimeBase(self.period, tuple(self.gaps))


def check_time(
    where: Where,
    time: np.ndarray,
    *,
    column: str = "time",
    sample_period: float | None = None,
    resolution: float = 0.0,
    allow_gaps: bool = False,
) -> TimeBase:
    """Check that time increases in regular steps and find the sample period.

    Parameters
    ----------
    where : Where
        File and rows, for error messages.
    time : ndarray, shape (n,)
        Sample instants [s].
    column : str
        The time column's name, for error messages.
    sample_period : float, optional
        The machine file's ``[signals] sample_period`` [s]; the trace must agree with it
        (relative :data:`PERIOD_TOLERANCE`).
    resolution : float
        Quantization of the time column [s] (the scale of an integer column), added to the
        step tolerance.
    allow_gaps : bool
        Report gaps in the result instead of raising.

    Returns
    -------
    TimeBase
        Sample period and gaps.

    Raises
    ------
    TimeBaseError
        For time that does not increase, an irregular step, a gap (unless allowed), a sample
        period that disagrees with ``sample_period``, or fewer than 2 samples without a
        ``sample_period``; the message names the row.
    """
    time = np.asarray(time, dtype=np.float64)
    checker = TimeChecker(
        where.path, column, sample_period=sample_period, resolution=resolution,
        allow_gaps=allow_gaps,
    )  # fmt: skip
    check_finite(where, column, time)
    checker.estimate(time)
    checker.check(time, where)
    return checker.time_base()


