"""One fit's data: the FRF bins of the band, their weights and the parameter scaling.

When the responses carry a held encoder skew (:func:`~.frf.encoder_skew`), the residual
ends with one more element, ``skew_weight · (T_b − T_a − skew)``: it holds the fit to the
measured ``T_b − T_a`` (:data:`SKEW_HOLD`), so that the dead times cannot buy back a
misfit of the mechanics near the top of the band.

:func:`~cutforce.identification.fit.fit_frf` builds a :class:`FitProblem` and solves it;
:func:`~cutforce.identification.result.build_result` reads the solution's residuals from it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.optimize

from cutforce.identification.model import ModelSpec

__all__ = ["SKEW_HOLD", "FitProblem"]

#: A 1 µs departure from the measured encoder skew costs as much as a 1 % misfit of every
#: bin (the skew's own uncertainty is carried separately, :mod:`.select`).
SKEW_HOLD = 0.01


@dataclass
class FitProblem:
    """Band data, weights and the parameter scaling of one fit."""

    spec: ModelSpec
    frequency: np.ndarray
    table: np.ndarray
    motor: np.ndarray
    w_table: np.ndarray
    w_motor: np.ndarray
    sample_period: float
    omega_cc: float
    scale: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    skew: float | None = None

    def to_internal(self, p: np.ndarray) -> np.ndarray:
        """Map physical parameters to the solver's variables (log, or divided by ``scale``)."""
        log = self.spec.log
        return np.where(log, np.log(np.where(log, p, 1.0)), p / self.scale)

    def to_physical(self, x: np.ndarray) -> np.ndarray:
        """Map the solver's variables back to physical parameters (see :meth:`to_internal`)."""
        return np.where(self.spec.log, np.exp(np.where(self.spec.log, x, 0.0)), x * self.scale)

    def residual_parts(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Complex log-ratios model/measured of (table, motor), unweighted."""
        mt, mm = self.spec.measured_response(p, self.frequency, self.sample_period, self.omega_cc)
        return np.log(mt / self.table), np.log(mm / self.motor)

    def weights(self, magnitude_only: bool = False) -> np.ndarray:
        """Weights of the residual vector [table mag, table phase, motor mag, motor phase]."""
        if magnitude_only:
            return np.concatenate([self.w_table, self.w_motor])
        return np.concatenate([self.w_table, self.w_table, self.w_motor, self.w_motor])

    def residual(self, p: np.ndarray, magnitude_only: bool = False) -> np.ndarray:
        """Weighted residual vector at parameters ``p``.

        :meth:`weights`' layout, then (not with ``magnitude_only``) the skew element of the
        module docstring when :attr:`skew` is set.
        """
        et, em = self.residual_parts(p)
        if magnitude_only:
            return self.weights(True) * np.concatenate([et.real, em.real])
        data = self.weights() * np.concatenate([et.real, et.imag, em.real, em.imag])
        if self.skew is None:
            return data
        spec = self.spec
        gap = p[spec.index("table_dead_time")] - p[spec.index("motor_dead_time")] - self.skew
        return np.append(data, self._skew_weight * gap)

    @cached_property
    def _skew_weight(self) -> float:
        """Weight of the skew element per second of ``T_b − T_a`` off (:data:`SKEW_HOLD`)."""
        return SKEW_HOLD * float(np.sqrt(np.sum(self.weights() ** 2))) / 1e-6

    def solve(
        self, p0: np.ndarray, free: np.ndarray, max_nfev: int | None = None
    ) -> tuple[np.ndarray, scipy.optimize.OptimizeResult]:
        """Least squares over the ``free`` parameters from ``p0``; returns (p, result).

        ``max_nfev`` caps the model evaluations (default 100 per free parameter and one).
        """
        x_all = self.to_internal(p0)
        lo, hi = self.lower[free], self.upper[free]
        x0 = np.clip(x_all[free], lo, hi)

        def fun(xf: np.ndarray) -> np.ndarray:
            x = x_all.copy()
            x[free] = xf
            return self.residual(self.to_physical(x))

        res = scipy.optimize.least_squares(
            fun, x0, bounds=(lo, hi), method="trf", x_scale=1.0,
            ftol=1e-12, xtol=1e-12, gtol=1e-12,
            max_nfev=100 * (1 + int(free.sum())) if max_nfev is None else max_nfev,
        )
        x = x_all.copy()
        # TRF keeps iterates strictly inside the bounds; a parameter the solver reports on
        # a bound is put exactly on it (τ = 0 means ω_comp = ∞, not 1e29 rad/s)
        xf = np.where(res.active_mask < 0, lo, np.where(res.active_mask > 0, hi, res.x))
        x[free] = xf
        return self.to_physical(x), res
