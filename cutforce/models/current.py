"""The current response from command to actual current, H(s) of the paper's Eq. (8).

The drive's current loop is a first-order lag ω_cc/(s+ω_cc) (the design value is catalog
data); a real motor adds an extra lag, first order (as the paper's ω_comp) or second order.
The simulator builds the true one from its preset, the observers the identified one; both
use this state-space form.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["lag_state_space"]


def lag_state_space(
    omega_cc: float, omega_comp: float, comp_order: int = 1, comp_damping: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return H(s) of Eq. (8) as ``(A, B, C)`` with unit DC gain.

    ω_cc/(s+ω_cc) then the extra lag: ω/(s+ω) (``comp_order`` 1) or
    ω²/(s²+2ζωs+ω²) (``comp_order`` 2, states: its output and the output's rate), with
    ω = ``omega_comp`` and ζ = ``comp_damping``. Infinite bandwidths leave their factor out
    (an ideal loop has no state).

    Parameters
    ----------
    omega_cc, omega_comp : float
        [rad/s]; ``inf`` for none.
    comp_order : {1, 2}
        Order of the extra lag.
    comp_damping : float
        ζ of a second-order extra lag.

    Returns
    -------
    A, B, C : ndarray, shapes (n, n), (n, 1), (1, n)
    """
    first = [w for w in (omega_cc, omega_comp) if math.isfinite(w)]
    second = comp_order == 2 and math.isfinite(omega_comp)
    if second:
        first = first[:-1]
    n = len(first) + (2 if second else 0)
    a = np.zeros((n, n))
    b = np.zeros((n, 1))
    for i, w in enumerate(first):
        a[i, i] = -w
        if i == 0:
            b[0, 0] = w
        else:
            a[i, i - 1] = w
    c = np.zeros((1, n))
    if second:
        i, w = len(first), omega_comp  # p' = q, q' = ω² (input − p) − 2ζω q
        a[i, i + 1] = 1.0
        a[i + 1, i] = -w * w
        a[i + 1, i + 1] = -2.0 * comp_damping * w
        if i == 0:
            b[i + 1, 0] = w * w
        else:
            a[i + 1, i - 1] = w * w
        c[0, i] = 1.0
    elif n:
        c[0, n - 1] = 1.0
    return a, b, c
