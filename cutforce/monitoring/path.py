"""Position along the tool path, from the linear encoder (numba, streaming).

Parts of one program are compared where the tool was on its path, not when: a feed override
or a pause moves everything in time but nothing along the path. On a single axis the path
coordinate is the distance travelled, ``s = Σ |Δx|``, with a hysteresis of ``HYSTERESIS`` so
that encoder steps, vibration at standstill and the speed ripple a heavy cut makes at low feed
(the table can stop and step back with every tooth) add nothing; the coordinate lags the
position by that band, the same for every part. Where the travel turns, the
turning point is a *reversal*; the start, the reversals and the length make the
:class:`PathProfile` that tells whether two traces ran the same program.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["HYSTERESIS", "PathProfile", "PathTracker"]

#: Dead band of the path follower [m].
HYSTERESIS = 50e-6

_X, _S, _DIR, _STARTED, _START_X, _N_REV = range(6)


@numba.njit(cache=True, error_model="numpy")
def path_kernel(
    position: NDArray, state: NDArray, hysteresis: float, out: NDArray, turns: NDArray
) -> int:
    """Write the path coordinate per sample into ``out``, turning points into ``turns``.

    Returns the number of turning points.
    """
    n_turns = 0
    xh, s, d = state[_X], state[_S], state[_DIR]  # in locals for the loop
    for i in range(position.shape[0]):
        x = position[i]
        if state[_STARTED] == 0.0:
            xh = x
            state[_START_X] = x
            state[_STARTED] = 1.0
        moved = 0.0
        direction = 0.0
        if x > xh + hysteresis:
            moved = x - hysteresis - xh
            direction = 1.0
        elif x < xh - hysteresis:
            moved = xh - (x + hysteresis)
            direction = -1.0
        if direction != 0.0:
            if d != 0.0 and direction != d:
                turns[n_turns] = xh + d * hysteresis  # the follower lags by the band
                n_turns += 1
                state[_N_REV] += 1.0
            d = direction
            xh = xh + direction * moved
            s += moved
        out[i] = s
    state[_X], state[_S], state[_DIR] = xh, s, d
    return n_turns


@dataclass(frozen=True)
class PathProfile:
    """Where a trace's tool path starts, turns and ends.

    Parameters
    ----------
    start, end : float
        Table position at the first and the last sample [m].
    length : float
        Path length [m].
    reversals : tuple of float
        Table positions where the travel turned [m].
    """

    start: float
    end: float
    length: float
    reversals: tuple[float, ...]

    def differences(self, other: PathProfile, tolerance: float = 0.5e-3) -> list[str]:
        """Reasons why ``other`` is not the same path (empty if it is).

        Parameters
        ----------
        other : PathProfile
        tolerance : float
            Position tolerance [m]; lengths may also differ by 2 %.

        Returns
        -------
        list of str
        """
        out = []
        mm = 1e3
        if abs(self.start - other.start) > tolerance:
            out.append(f"it starts at {other.start * mm:.3f} mm, the reference at"
                       f" {self.start * mm:.3f} mm")  # fmt: skip
        if abs(self.length - other.length) > max(tolerance, 0.02 * self.length):
            out.append(f"its path is {other.length * mm:.3f} mm long, the reference's"
                       f" {self.length * mm:.3f} mm")  # fmt: skip
        if len(self.reversals) != len(other.reversals):
            out.append(f"it reverses {len(other.reversals)} times, the reference"
                       f" {len(self.reversals)} times")  # fmt: skip
        else:
            for k, (a, b) in enumerate(zip(self.reversals, other.reversals, strict=True)):
                if abs(a - b) > tolerance:
                    out.append(f"its reversal {k + 1} is at {b * mm:.3f} mm, the reference's at"
                               f" {a * mm:.3f} mm")  # fmt: skip
        return out

    def to_dict(self) -> dict[str, object]:
        """Return a JSON-serialisable dictionary."""
        return {"start": self.start, "end": self.end, "length": self.length,
                "reversals": list(self.reversals)}  # fmt: skip

    @classmethod
    def from_dict(cls, data: dict) -> PathProfile:
        """Inverse of :meth:`to_dict`."""
        return cls(float(data["start"]), float(data["end"]), float(data["length"]),
                   tuple(float(r) for r in data["reversals"]))  # fmt: skip


class PathTracker:
    """Streaming path coordinate (see the module docstring).

    Parameters
    ----------
    hysteresis : float
        Dead band [m].
    """

    def __init__(self, hysteresis: float = HYSTERESIS) -> None:
        if not hysteresis > 0:
            raise ValueError(f"hysteresis must be positive [m], got {hysteresis!r}")
        self.hysteresis = float(hysteresis)
        self.reset()

    def reset(self) -> None:
        """Start a new path."""
        self._state = np.zeros(6)
        self._turns: list[float] = []
        self._last = math.nan

    def process(self, position: NDArray) -> NDArray:
        """Path coordinate [m] of each sample of a chunk."""
        pos = np.ascontiguousarray(position, dtype=np.float64)
        out = np.empty(pos.shape[0])
        turns = np.empty(pos.shape[0])
        n = path_kernel(pos, self._state, self.hysteresis, out, turns)
        self._turns.extend(float(t) for t in turns[:n])
        if pos.shape[0]:
            self._last = float(pos[-1])
        return out

    @property
    def started(self) -> bool:
        """Whether any sample was seen."""
        return self._state[_STARTED] > 0

    def profile(self) -> PathProfile:
        """Return the path so far."""
        return PathProfile(
            start=float(self._state[_START_X]),
            end=self._last,
            length=float(self._state[_S]),
            reversals=tuple(self._turns),
        )
