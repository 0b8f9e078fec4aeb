"""Overload: the magnitude of the force, averaged over a short window, above an absolute limit.

The estimate carries wide-band noise (tens of newtons above 1 kHz for MEDOB), so the limit
applies to the moving average over ``overload_window`` (1 ms by default: the cut's own
tooth-pass content up to a few hundred hertz passes). Where the estimator doubts the
direction of motion (into a stop, an overshoot and its return: the friction of the wrong
direction may have been subtracted, up to 2 F_c), the limit is raised by the window's mean
friction margin (:attr:`~cutforce.observers.ForceEstimate.friction_margin`; 0 almost
everywhere): an overload is a force the estimate shows beyond what its friction
compensation can explain. One event per excursion; the monitor re-arms once the average
less that margin has stayed below 80 % of the limit for ``REARM_TIME`` (the force of an
overloaded cut dips with every tooth). The event time is the middle of the window that first
crossed.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from cutforce.monitoring.events import MonitorEvent

__all__ = ["OverloadMonitor"]

_SUM, _COUNT, _PTR, _ARMED, _FILLED, _QUIET, _MARGIN = range(7)
REARM = 0.8
#: Time below the re-arm level before the next overload can be reported [s].
REARM_TIME = 0.1


@numba.njit(cache=True, error_model="numpy")
def overload_kernel(
    time: NDArray, force: NDArray, valid: NDArray, margin: NDArray, limit: float,
    rearm_samples: float, state: NDArray, ring: NDArray, hits: NDArray,
) -> int:  # fmt: skip
    """Check the moving average against the limit; write (index, average, margin) per crossing.

    ``ring`` rows hold the running sums of valid forces, of their friction margins and the
    running count of valid samples, one window long: a window's mean is a difference of two
    entries.
    """
    n_ring = ring.shape[1]
    n_hits = 0
    p = int(state[_PTR])
    total, count, armed = state[_SUM], state[_COUNT], state[_ARMED]
    filled, quiet, m_total = state[_FILLED], state[_QUIET], state[_MARGIN]
    rearm = REARM * limit
    for i in range(force.shape[0]):
        if valid[i]:
            total += force[i]
            m_total += margin[i]
            count += 1.0
        old_total, old_margin, old_count = ring[0, p], ring[1, p], ring[2, p]  # a window ago
        ring[0, p] = total
        ring[1, p] = m_total
        ring[2, p] = count
        p = p + 1 if p + 1 < n_ring else 0
        filled += 1.0
        if filled <= n_ring or count - old_count < n_ring:
            continue  # judge full windows of valid samples only
        mean = abs(total - old_total) / n_ring
        allow = (m_total - old_margin) / n_ring  # 0.0 exactly without a margin
        if armed > 0.0:
            if mean - allow > limit:
                hits[n_hits, 0] = i
                hits[n_hits, 1] = mean
                hits[n_hits, 2] = allow
                n_hits += 1
                armed = 0.0
                quiet = 0.0
        elif mean - allow < rearm:
            quiet += 1.0
            if quiet >= rearm_samples:
                armed = 1.0
        else:
            quiet = 0.0
    state[_PTR], state[_SUM], state[_COUNT], state[_ARMED] = p, total, count, armed
    state[_FILLED], state[_QUIET], state[_MARGIN] = filled, quiet, m_total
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
        self._state = np.zeros(7)
        self._state[_ARMED] = 1.0
        self._ring = np.zeros((3, self.window))

    def process(
        self, time: NDArray, force: NDArray, valid: NDArray, margin: NDArray | None = None
    ) -> list[MonitorEvent]:
        """Consume one chunk; ``detected_at`` is on the estimate's clock.

        Parameters
        ----------
        time, force, valid : ndarray, shape (n,)
        margin : ndarray, shape (n,), optional
            The estimate's friction margin [N] (default 0).

        Returns
        -------
        list of MonitorEvent
        """
        if margin is None:
            margin = np.zeros(force.shape[0])
        hits = np.empty((force.shape[0], 3))
        n = overload_kernel(time, force, valid, margin, self.limit,
                            REARM_TIME / self.sample_period, self._state, self._ring,
                            hits)  # fmt: skip
        half = 0.5 * (self.window - 1) * self.sample_period
        window_ms = self.window * self.sample_period * 1e3
        out = []
        for i, mean, allow in hits[:n]:
            t = float(time[int(i)])
            limit = self.limit + float(allow)
            extra = (f" + {allow:.0f} N friction margin (direction of motion in doubt)"
                     if allow > 0.0 else "")
            out.append(MonitorEvent(
                time=t - half, kind="overload", severity="alarm", value=float(mean),
                threshold=limit,
                detail=(f"force {mean:.0f} N (mean over {window_ms:.1f} ms) above the limit"
                        f" {self.limit:.0f} N{extra}"),
                detected_at=t, data={"unit": "N", "friction_margin": float(allow)},
            ))  # fmt: skip
        return out
