"""The friction map: total friction by table position and direction (paper Section 4.2).

At constant feed and without cutting, the observer output of Eq. (7) is the total friction
T̂_fric/R + F̂_fric. A :class:`FrictionMap` holds it per position bin and direction of
motion, with each idling run's curve and the facts of how it was made
(:class:`~cutforce.friction.provenance.FrictionProvenance`); the observers subtract it by
position during cutting. It is built from idling runs by
:func:`cutforce.estimation.build_friction_map` (which runs an observer), written and read by
:func:`~cutforce.friction.files.save_friction` and
:func:`~cutforce.friction.files.load_friction`.

Lookup interpolates linearly between bin centres and holds the edge value over the outer
half bins; it covers, per direction, the edges of its first and last defined bins, with a
tolerance of one bin beyond them (:data:`EDGE_TOLERANCE`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cutforce.friction._lookup import friction_lookup_kernel
from cutforce.friction.provenance import DIRECTION_LABEL, FrictionProvenance

__all__ = ["EDGE_TOLERANCE", "FrictionMap"]

#: Bins beyond the covered range where the edge value is still used without complaint: the
#: smoothed speed crosses the keep threshold a few µm differently from run to run.
EDGE_TOLERANCE = 1.0


@dataclass(frozen=True)
class FrictionMap:
    """Total friction T̂_fric/R + F̂_fric [N] by table position and direction of motion.

    Parameters
    ----------
    position_start : float
        Left edge of bin 0 [m].
    bin_width : float
        Bin width [m].
    positive, negative : ndarray, shape (n_bins,)
        Mean friction for motion towards +x and −x [N] (sign of F_l: positive opposes +x
        motion, so ``positive`` > 0 and ``negative`` < 0 for ordinary friction); NaN where
        not covered.
    min_speed : float
        Slowest table speed at which the map is applied [m/s]; slower motion is not
        compensated (estimates flagged invalid).
    velocity_cutoff : float
        Cutoff of the direction velocity's low-pass [Hz]; observers use the same.
    cover_speed : float
        Table speed [m/s] from which a position outside the map is an error (the trace's
        feed motion must be covered); slower uncovered motion (ramps at the stroke ends)
        is only flagged invalid. 0 means every uncovered moving sample is an error.
    runs : tuple of int
        Run ids in the order given (``meta.run`` or the 1-based position).
    discarded : tuple of int
        Ids of the discarded (warm-up) runs.
    per_run_deviation : ndarray, shape (n_runs,)
        RMS over bins of (run curve − map), both directions; the paper's "standard
        deviation with respect to the mean" (3.9–4.3 N). Discarded runs included.
    run_curves : ndarray, shape (n_runs, 2, n_bins)
        Each run's binned curve (``[:, 0]`` towards +x, ``[:, 1]`` towards −x).
    provenance : FrictionProvenance
        How the map was made: method, lag setting, observer LPF, per-run feed motion,
        inputs, stage (:attr:`method` is ``provenance.method``).
    """

    position_start: float
    bin_width: float
    positive: np.ndarray
    negative: np.ndarray
    min_speed: float
    velocity_cutoff: float
    provenance: FrictionProvenance
    cover_speed: float = 0.0
    runs: tuple[int, ...] = ()
    discarded: tuple[int, ...] = ()
    per_run_deviation: np.ndarray = field(default_factory=lambda: np.zeros(0))
    run_curves: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 0)))

    def __post_init__(self) -> None:
        pos = np.ascontiguousarray(self.positive, dtype=np.float64)
        neg = np.ascontiguousarray(self.negative, dtype=np.float64)
        if pos.ndim != 1 or pos.shape != neg.shape or pos.size == 0:
            raise ValueError(
                f"positive and negative must be 1-D of equal non-zero length, got {pos.shape}"
                f" and {neg.shape}"
            )
        if not self.bin_width > 0:
            raise ValueError(f"bin_width must be positive, got {self.bin_width}")
        if not self.min_speed > 0:
            raise ValueError(f"min_speed must be positive, got {self.min_speed}")
        object.__setattr__(self, "positive", pos)
        object.__setattr__(self, "negative", neg)
        object.__setattr__(self, "runs", tuple(int(r) for r in self.runs))
        object.__setattr__(self, "discarded", tuple(int(r) for r in self.discarded))
        object.__setattr__(
            self, "per_run_deviation", np.asarray(self.per_run_deviation, dtype=float)
        )
        object.__setattr__(self, "run_curves", np.asarray(self.run_curves, dtype=float))

    @property
    def method(self) -> str:
        """Observer the map was made with (and is for)."""
        return self.provenance.method

    @property
    def lag_compensation(self) -> bool:
        """Phase-lag compensation setting the map was made with (and is for)."""
        return self.provenance.lag_compensation

    @property
    def feed_speed(self) -> float | None:
        """Mean feed speed of the kept idling runs [m/s], None if not recorded."""
        return self.provenance.feed_speed(len(self.discarded))

    # -- geometry ----------------------------------------------------------------------
    @property
    def n_bins(self) -> int:
        """Number of bins."""
        return int(self.positive.shape[0])

    @property
    def bin_centres(self) -> np.ndarray:
        """Bin centres [m], shape (n_bins,)."""
        return self.position_start + (np.arange(self.n_bins) + 0.5) * self.bin_width

    def _defined(self, direction: int) -> tuple[int, int] | None:
        curve = self.positive if direction > 0 else self.negative
        idx = np.flatnonzero(np.isfinite(curve))
        return None if idx.size == 0 else (int(idx[0]), int(idx[-1]))

    def coverage(self, direction: int) -> tuple[float, float] | None:
        """Covered position range [m] for motion towards sign(``direction``), or None."""
        span = self._defined(direction)
        if span is None:
            return None
        lo, hi = span
        return (self.position_start + lo * self.bin_width,
                self.position_start + (hi + 1) * self.bin_width)

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Grid ``[x0, 1/Δx, lo+, hi+, lo−, hi−, tol]`` and values (2, n_bins) for the kernel.

        ``tol`` is :data:`EDGE_TOLERANCE` in bins.
        """
        grid = np.zeros(7)
        grid[6] = EDGE_TOLERANCE
        grid[0] = self.position_start
        grid[1] = 1.0 / self.bin_width
        for row, direction in ((0, 1), (1, -1)):
            span = self._defined(direction)
            lo, hi = (1, 0) if span is None else span  # hi < lo: nothing covered
            grid[2 + 2 * row] = lo
            grid[3 + 2 * row] = hi
        values = np.nan_to_num(np.vstack([self.positive, self.negative]), nan=0.0)
        return grid, np.ascontiguousarray(values)

    # -- use ---------------------------------------------------------------------------
    def lookup(self, table_position: np.ndarray, direction: np.ndarray | int) -> np.ndarray:
        """Total friction [N] at positions and directions, as the observers subtract it.

        Parameters
        ----------
        table_position : array_like, shape (n,)
            Table positions [m].
        direction : array_like of int or int
            Sign of the table velocity (+1 or −1), broadcast to ``table_position``.

        Returns
        -------
        ndarray, shape (n,)

        Raises
        ------
        ValueError
            If a position lies outside the map's range for its direction.
        """
        x = np.ascontiguousarray(np.atleast_1d(table_position), dtype=np.float64).ravel()
        d = np.broadcast_to(np.asarray(direction), x.shape).astype(np.float64)
        if np.any(d == 0) or not np.all(np.isfinite(d)):
            raise ValueError("direction must be +1 or -1 (sign of the table velocity)")
        d = np.ascontiguousarray(d)
        out = np.empty_like(x)
        grid, values = self.kernel_arrays()
        bad = friction_lookup_kernel(grid, values, x, d, out)
        if bad:
            msgs = []
            for sign, name in DIRECTION_LABEL.items():
                sel = (np.sign(d) == sign)
                cov = self.coverage(sign)
                tol = EDGE_TOLERANCE * self.bin_width
                lo_hi = (cov[0] - tol, cov[1] + tol) if cov is not None else (np.inf, -np.inf)
                outside = sel & ((x < lo_hi[0]) | (x > lo_hi[1]))
                if outside.any():
                    have = ("nothing" if cov is None
                            else f"[{cov[0] * 1e3:.3f}, {cov[1] * 1e3:.3f}] mm")
                    msgs.append(
                        f"towards {name} needed [{x[outside].min() * 1e3:.3f},"
                        f" {x[outside].max() * 1e3:.3f}] mm, covered {have}"
                    )
            raise ValueError("friction map does not cover the positions: " + "; ".join(msgs))
        return out
