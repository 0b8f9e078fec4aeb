"""Parameter vectors of the fitted models and their measured-FRF prediction.

Two models, both in table-equivalent coordinates (:mod:`.response`):

``dual`` — 9 parameters
    ``J`` (= J_r/R²), ``M_t``, ``K_r``, ``c`` (spring damper), ``D`` (= D_r/R²), ``C_t``,
    ``τ`` (= 1/ω_comp), ``T_a``, ``T_b``.
``chain`` with N masses — 3N + 3 parameters
    masses ``m_0`` (= J_r/R²) … ``m_{N−1}``, stiffnesses ``k_1 … k_{N−1}``, spring dampers
    ``c_1 … c_{N−1}``, ground dampers ``D`` on the motor side and ``C_t`` on the table
    element, ``τ``, ``T_a``, ``T_b``.

The dual-inertia model of the paper (Eqs. 1–2) has viscous damping to ground only; the
spring damper ``c`` is added because the modal damping of a ball screw sits in the screw,
nut and bearings (a ground damper large enough to damp the mode would bend the mass line
at low frequency). MEDOB does not use it (Eq. 6 holds without it).

Higher modes
    When the FRF shows more antiresonance/resonance pairs than the mechanics has modes
    (a dual inertia on a stage with four resonances, paper Section 5.2), each further pair
    k enters as a factor with unit gain at 0 Hz on both responses,
    ``R·α_m/F_m ×= q(s; f_ak, ζ_ak)/q(s; f_rk, ζ_rk)`` and
    ``a_t/F_m ×= q(s; f_tk, ζ_tk)/q(s; f_rk, ζ_rk)`` with ``q(s; f, ζ) = 1 + 2ζ s/ω + s²/ω²``
    (6 parameters each). For an undamped chain this is exact: both responses are
    ``1/M_tot · Π zeros / Π poles``, the motor side with the antiresonances as zeros, the
    table side with the modes of the elements beyond the table. The mechanics then
    describes the lowest modes as they are, instead of being bent to mimic the others;
    the factors are not used by the observers.

Extra current lag
    First order (``lag_order`` 1, the paper's Eq. 8): ``ω_comp/(s + ω_comp)`` with
    ``τ = 1/ω_comp``. Second order (``lag_order`` 2): ``ω²/(s² + 2ζωs + ω²)`` with
    ``τ = 1/ω`` and one more parameter ``lag_damping`` ζ, placed before τ. With
    ``free_current_loop`` the current loop's own bandwidth is fitted too (parameter
    ``current_loop_time_constant`` = 1/ω_cc, first of the lag parameters) instead of
    taking the catalog's design value: a real loop is seldom exactly as designed.

Masses, stiffnesses and mode frequencies are fitted on a log scale; dampers, damping
ratios, τ and dead times on a linear scale with lower bound 0. ``τ = 0`` means no extra
current lag (ω_comp = ∞).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cutforce.identification.response import (
    chain_accelerations,
    current_response,
    dead_time_response,
    dual_inertia_accelerations,
    logging_response,
)

__all__ = ["ModelSpec", "chain_spec", "dual_spec"]

#: Upper bounds of the lag parameters [s].
MAX_LAG_TIME_CONSTANT = 10e-3
MAX_DEAD_TIME = 10e-3


@dataclass(frozen=True)
class ModelSpec:
    """Layout of a parameter vector and the prediction of the measured FRFs.

    Parameters
    ----------
    kind : {"dual", "chain"}
        Model family.
    n_masses : int
        Number of masses (2 for ``dual``).
    table_index : int
        Element the linear encoder reads (1 for ``dual``).
    n_extra : int
        Number of higher-mode factors.
    names : tuple of str
        Parameter names, in vector order.
    log : ndarray of bool
        Which parameters are fitted on a log scale.
    lag_order : {1, 2}
        Order of the extra current lag (module docstring).
    free_current_loop : bool
        Whether ω_cc is fitted (module docstring).
    """

    kind: str
    n_masses: int
    table_index: int
    n_extra: int
    names: tuple[str, ...]
    log: np.ndarray
    lag_order: int = 1
    free_current_loop: bool = False

    @property
    def n_mechanics(self) -> int:
        """Number of mechanical parameters (they come first)."""
        return 6 if self.kind == "dual" else 3 * self.n_masses

    def extra_modes(self, p: np.ndarray) -> np.ndarray:
        """Higher-mode factors, shape (n_extra, 6): f_r, f_a, f_t [Hz], ζ_r, ζ_a, ζ_t."""
        start = self.n_mechanics
        return np.asarray(p[start : start + 6 * self.n_extra]).reshape(self.n_extra, 6)

    @property
    def size(self) -> int:
        """Number of parameters."""
        return len(self.names)

    def index(self, name: str) -> int:
        """Position of ``name`` in the vector."""
        return self.names.index(name)

    def mechanics(self, p: np.ndarray) -> dict[str, np.ndarray]:
        """Split a physical vector into masses, stiffnesses and dampers (arrays)."""
        n = self.n_masses
        if self.kind == "dual":
            return {
                "masses": p[0:2],
                "stiffnesses": p[2:3],
                "spring_damping": p[3:4],
                "motor_damping": p[4],
                "table_damping": p[5],
            }
        return {
            "masses": p[0:n],
            "stiffnesses": p[n : 2 * n - 1],
            "spring_damping": p[2 * n - 1 : 3 * n - 2],
            "motor_damping": p[3 * n - 2],
            "table_damping": p[3 * n - 1],
        }

    def lags(self, p: np.ndarray) -> tuple[float, float, float]:
        """Return (τ [s], T_a [s], T_b [s])."""
        return float(p[-3]), float(p[-2]), float(p[-1])

    def lag_damping(self, p: np.ndarray) -> float:
        """ζ of a second-order extra lag (1.0 for the first-order model)."""
        return float(p[-4]) if self.lag_order == 2 else 1.0

    def current_loop(self, p: np.ndarray, omega_cc: float) -> float:
        """Return the current loop's bandwidth [rad/s]: fitted, or the catalog's ``omega_cc``."""
        if not self.free_current_loop:
            return omega_cc
        tau = float(p[self.index("current_loop_time_constant")])
        return 1.0 / tau if tau > 0 else math.inf

    def label(self) -> str:
        """Short description: ``"dual"``, ``"chain 4 (table 2)"``, ``+2 factors``, lag order."""
        text = "dual" if self.kind == "dual" else (
            f"chain {self.n_masses} (table {self.table_index})")
        if self.n_extra:
            text += f" + {self.n_extra} factor{'s' if self.n_extra > 1 else ''}"
        if self.free_current_loop:
            text += ", fitted current loop"
        return text + (", 2nd-order lag" if self.lag_order == 2 else "")

    def mechanical_response(
        self, p: np.ndarray, frequency: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Accelerations per thrust of the mechanics alone: (a_t/F_m, R·α_m/F_m)."""
        mech = self.mechanics(p)
        if self.kind == "dual":
            m, k, c = mech["masses"], mech["stiffnesses"], mech["spring_damping"]
            return dual_inertia_accelerations(
                frequency, m[0], m[1], k[0], c[0], mech["motor_damping"], mech["table_damping"]
            )
        ground = np.zeros(self.n_masses)
        ground[0] += mech["motor_damping"]
        ground[self.table_index] += mech["table_damping"]
        return chain_accelerations(
            frequency,
            mech["masses"],
            mech["stiffnesses"],
            mech["spring_damping"],
            ground,
            self.table_index,
        )

    def measured_response(
        self,
        p: np.ndarray,
        frequency: np.ndarray,
        sample_period: float,
        omega_cc: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Predicted measured FRFs: mechanics × H(s) × logging chain × dead time.

        Parameters
        ----------
        p : ndarray
            Physical parameter vector (see the module docstring).
        frequency : ndarray
            [Hz].
        sample_period : float
            [s].
        omega_cc : float
            Catalog current-loop bandwidth [rad/s].

        Returns
        -------
        table, motor : ndarray of complex
            Predicted H1 of a_t/F_m and R·α_m/F_m.
        """
        table, motor = self.mechanical_response(p, frequency)
        s = 2j * math.pi * np.asarray(frequency, dtype=float)
        for f_r, f_a, f_t, z_r, z_a, z_t in self.extra_modes(p):
            pole = _quadratic(s, f_r, z_r)
            motor = motor * _quadratic(s, f_a, z_a) / pole
            table = table * _quadratic(s, f_t, z_t) / pole
        tau, t_a, t_b = self.lags(p)
        omega_comp = 1.0 / tau if tau > 0 else math.inf
        common = current_response(
            frequency, self.current_loop(p, omega_cc), omega_comp, self.lag_order,
            self.lag_damping(p),
        ) * logging_response(frequency, sample_period)
        return (
            table * common * dead_time_response(frequency, t_b),
            motor * common * dead_time_response(frequency, t_a),
        )

    def rigid_mass(self, p: np.ndarray) -> float:
        """Total mass at the table, Σ m_i [kg]."""
        return float(np.sum(self.mechanics(p)["masses"]))

    def modes(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Undamped (resonances, antiresonances of R·α_m/F_m) of the mechanics [Hz]."""
        mech = self.mechanics(p)
        m, k = mech["masses"], mech["stiffnesses"]
        n = m.size
        stiff = np.zeros((n, n))
        for i, ki in enumerate(k):
            stiff[i : i + 2, i : i + 2] += ki * np.array([[1.0, -1.0], [-1.0, 1.0]])
        inv_sqrt = 1.0 / np.sqrt(m)
        sym = stiff * inv_sqrt[:, None] * inv_sqrt[None, :]
        w2 = np.sort(np.linalg.eigvalsh(sym))[1:]
        w2_held = np.sort(np.linalg.eigvalsh(sym[1:, 1:]))
        to_hz = 1.0 / (2.0 * math.pi)
        return np.sqrt(np.clip(w2, 0, None)) * to_hz, np.sqrt(np.clip(w2_held, 0, None)) * to_hz


def _quadratic(s: np.ndarray, frequency: float, zeta: float) -> np.ndarray:
    """q(s) = 1 + 2ζ s/ω + s²/ω² with ω = 2π·frequency."""
    w = 2.0 * math.pi * frequency
    return 1.0 + 2.0 * zeta * s / w + (s / w) ** 2


_LAGS = ("lag_time_constant", "motor_dead_time", "table_dead_time")


def _lag_names(lag_order: int, free_current_loop: bool = False) -> tuple[str, ...]:
    if lag_order not in (1, 2):
        raise ValueError(f"lag_order must be 1 or 2, got {lag_order!r}")
    names = ("lag_damping", *_LAGS) if lag_order == 2 else _LAGS
    return ("current_loop_time_constant", *names) if free_current_loop else names
_EXTRA = ("resonance", "motor_zero", "table_zero",
          "resonance_damping", "motor_zero_damping", "table_zero_damping")


def _extra_names(first_mode: int, n_extra: int) -> tuple[str, ...]:
    return tuple(f"mode_{k}_{q}" for k in range(first_mode, first_mode + n_extra)
                 for q in _EXTRA)


def _extra_log(n_extra: int) -> list[bool]:
    return [True, True, True, False, False, False] * n_extra


def dual_spec(n_extra: int = 0, lag_order: int = 1, free_current_loop: bool = False
              ) -> ModelSpec:
    """Parameter layout of the dual-inertia model with ``n_extra`` higher-mode factors."""
    lags = _lag_names(lag_order, free_current_loop)
    names = (
        "motor_mass", "table_mass", "stiffness", "spring_damping", "motor_damping",
        "table_damping", *_extra_names(2, n_extra), *lags,
    )
    log = np.array([True, True, True, False, False, False] + _extra_log(n_extra)
                   + [False] * len(lags))
    return ModelSpec("dual", 2, 1, n_extra, names, log, lag_order, free_current_loop)


def chain_spec(
    n_masses: int,
    table_index: int = 1,
    n_extra: int = 0,
    lag_order: int = 1,
    free_current_loop: bool = False,
) -> ModelSpec:
    """Parameter layout of an N-mass chain (``n_masses`` ≥ 2) with higher-mode factors."""
    if n_masses < 2:
        raise ValueError(f"a chain needs at least 2 masses, got {n_masses}")
    if not 1 <= table_index < n_masses:
        raise ValueError(f"table_index must lie in [1, {n_masses - 1}], got {table_index}")
    n = n_masses
    names = (
        "motor_mass",
        *(f"mass_{i}" for i in range(1, n)),
        *(f"stiffness_{i}" for i in range(1, n)),
        *(f"spring_damping_{i}" for i in range(1, n)),
        "motor_damping",
        "table_damping",
        *_extra_names(n, n_extra),
        *_lag_names(lag_order, free_current_loop),
    )
    log = np.array([True] * (2 * n - 1) + [False] * (n + 1) + _extra_log(n_extra)
                   + [False] * len(_lag_names(lag_order, free_current_loop)))
    return ModelSpec("chain", n, table_index, n_extra, names, log, lag_order, free_current_loop)
