"""The friction map's lookup as the observer kernels do it (numba), one definition for both.

A map is handed to the kernels as a grid ``[x0, 1/Δx, lo+, hi+, lo−, hi−, tol]`` (left edge
of bin 0 [m], bins per metre, first and last defined bin for motion towards +x and −x, and
the tolerance in bins beyond them) and the values ``(2, n_bins)`` [N], row 0 towards +x
(:meth:`~cutforce.friction.FrictionMap.kernel_arrays`).
"""

from __future__ import annotations

import math

import numba

__all__ = ["friction_lookup_kernel", "interp_friction"]


@numba.njit(cache=True, inline="always")
def interp_friction(fgrid, fvals, row, x):
    """Linear interpolation between bin centres of row ``row``; returns (value, covered)."""
    lo = int(fgrid[2 + 2 * row])
    hi = int(fgrid[3 + 2 * row])
    if hi < lo:
        return 0.0, False
    u = (x - fgrid[0]) * fgrid[1] - 0.5  # in bin-centre units
    tol = fgrid[6]  # bins beyond the outer edges where the edge value is still accepted
    covered = (u >= lo - 0.5 - tol) and (u <= hi + 0.5 + tol)
    if u <= lo:
        return fvals[row, lo], covered
    if u >= hi:
        return fvals[row, hi], covered
    i = math.floor(u)
    frac = u - i
    return fvals[row, i] + frac * (fvals[row, i + 1] - fvals[row, i]), covered


@numba.njit(cache=True)
def friction_lookup_kernel(fgrid, fvals, position, direction, out):  # pragma: no cover
    """Vectorised friction lookup with the kernel's interpolation; returns #uncovered."""
    bad = 0
    for k in range(position.shape[0]):
        row = 0 if direction[k] > 0 else 1
        value, covered = interp_friction(fgrid, fvals, row, position[k])
        out[k] = value
        if not covered:
            bad += 1
    return bad
