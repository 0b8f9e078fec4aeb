"""Overload: the magnitude of the force, averaged over a short window, above an absolute limit.

The estimate carries wide-band noise (tens of newtons above 1 kHz for MEDOB), so the limit
applies to the moving average over ``overload_window`` (1 ms by default: the cut's own
tooth-pass content up to a few hundred hertz passes). One event per excursion; the monitor
re-arms once the average has stayed below 80 % of the limit for ``REARM_TIME`` (the force of
an overloaded cut dips with every tooth). The event time is the middle of the window that
first crossed.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from cutforce.monitoring.events import MonitorEvent

__all__ = ["OverloadMonitor"]

_SUM, _COUNT, _PTR, _ARMED, _FILLED, _QUIET = range(6)
REARM = 0.8
#: Time below the re-arm level before the next overload can be reported [s].
REARM_TIME = 0.1


@numba.njit(cache=True, error_model="numpy")
def overload_kernel(
    time: NDArray, force: NDArray, valid: NDArray, limit: float, rearm_samples: float,
    state: NDArray, ring: NDArray, ring_ok: NDArray, hits: NDArray,
) -> int:  # fmt: skip
    """Check the moving average against the limit; write (index, average) per crossing.

    ``ring`` holds the running sum of valid forces, ``ring_ok`` the running count of valid
    samples, both one window long: the window mean is a difference of two entries.
    """
    n_ring = ring.shape[0]
    n_hits = 0
    p = int(state[_PTR])
    total, count, armed = state[_SUM], state[_COUNT], state[_ARMED]
    filled, quiet = state[_FILLED], state[_QUIET]
    rearm = REARM * limit
    for i in range(force.shape[0]):
        if valid[i]:
            total += force[i]
            count += 1.0
        old_total, old_count = ring[p], ring_ok[p]  # the sums one window ago
        ring[p] = total
        ring_ok[p] = count
        p = p + 1 if p + 1 < n_ring else 0
        filled += 1.0
        if filled <= n_ring or count - old_count < n_ring:
            continue  # judge full windows of valid samples only
        mean = abs(total - old_total) / n_ring
        if armed > 0.0:
            if mean > limit:
                hits[n_hits, 0] = i
                hits[n_hits, 1] = mean
                n_hits += 1
                armed = 0.0
                quiet = 0.0
        elif mean < rearm:
            quiet += 1.0
            if quiet >= rearm_samples:
                armed = 1.0
        else:
            quiet = 0.0
    state[_PTR], state[_SUM], state[_COUNT], state[_ARMED] = p, total, count, armed
    state[_FILLED], state[_QUIET] = filled, quiet
    return n_hits


class OverloadMonitor:
    """Streaming overload check (see the module docstring).

    Parameters
    ----------
    limit : float
        [N].
    window : float
        Moving-average length [s].
    sample_period : float
        [s].
    """

    def __init__(self, limit: float, window: float, sample_period: float) -> None:
        self.limit = float(limit)
        self.window = max(1, round(window / sample_period))
        self.sample_period = float(sample_period)
        self.reset()

    def reset(self) -> None:
        """Forget all history."""
        self._state = np.zeros(6)
        self._state[_ARMED] = 1.0
        self._ring = np.zeros(self.window)
        self._ok = np.zeros(self.window)

    def process(self, time: NDArray, force: NDArray, valid: NDArray) -> list[MonitorEvent]:
        """Consume one chunk; ``detected_at`` is on the estimate's clock."""
        hits = np.empty((force.shape[0], 2))
        n = overload_kernel(time, force, valid, self.limit, REARM_TIME / self.sample_period,
                            self._state, self._ring, self._ok, hits)  # fmt: skip
        half = 0.5 * (self.window - 1) * self.sample_period
        window_ms = self.window * self.sample_period * 1e3
        out = []
        for i, mean in hits[:n]:
            t = float(time[int(i)])
            out.append(MonitorEvent(
                time=t - half, kind="overload", severity="alarm", value=float(mean),
                threshold=self.limit,
                detail=(f"force {mean:.0f} N (mean over {window_ms:.1f} ms) above the limit"
                        f" {self.limit:.0f} N"),
                detected_at=t, data={"unit": "N"},
            ))  # fmt: skip
        return out
