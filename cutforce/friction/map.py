"""Friction map from idling tests (paper Section 4.2, Figs. 6–8).

At constant feed and without cutting, the observer output of Eq. (7) is the total friction
T̂_fric/R + F̂_fric. Several idling runs of the cutting trajectory give it as a function of
table position and direction; the first runs (machine warming up) are discarded and the
rest averaged. During cutting the observers subtract it by position (Eq. 7).

Binning
-------
Each output is paired with the position and smoothed velocity the observer used for it,
delayed by the LPF's low-frequency group delay (whole samples) so that the filtered force
is binned where it acted. Kept samples are those the observer marks valid and where the
smoothed table velocity
(first-order low-pass, ``velocity_cutoff``) is at least ``speed_fraction`` of the run's
feed speed; its sign is the direction. Positions are binned on one uniform grid
(``position_start + i·bin_width``); a run's curve is the mean force per bin (bins with
fewer than ``min_samples`` samples are empty). The map is the mean of the kept runs' curves
over the bins every kept run covers; interior gaps are filled linearly. Lookup interpolates
linearly between bin centres and holds the edge value over the outer half bins; it
covers, per direction, the edges of its first and last defined bins, with a tolerance of
one bin beyond them (:data:`EDGE_TOLERANCE`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from cutforce.friction._lookup import friction_lookup_kernel
from cutforce.io.atomic import atomic_write
from cutforce.stage import StageParameters
from cutforce.trace import Trace

FORMAT_VERSION = 1
METADATA_KEY = b"cutforce.friction_map"
#: Bins beyond the covered range where the edge value is still used without complaint: the
#: smoothed speed crosses the keep threshold a few µm differently from run to run.
EDGE_TOLERANCE = 1.0


def _json_safe(value: Any) -> Any:
    """Return ``value`` if JSON can hold it, else a short description (e.g. a chain)."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    n = getattr(value, "n_elements", None)
    return f"{type(value).__name__}({n} masses)" if n is not None else type(value).__name__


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
    method : str
        Observer used for identification.
    runs : tuple of int
        Run ids in the order given (``meta.run`` or the 1-based position).
    discarded : tuple of int
        Ids of the discarded (warm-up) runs.
    per_run_deviation : ndarray, shape (n_runs,)
        RMS over bins of (run curve − map), both directions; the paper's "standard
        deviation with respect to the mean" (3.9–4.3 N). Discarded runs included.
    run_curves : ndarray, shape (n_runs, 2, n_bins)
        Each run's binned curve (``[:, 0]`` towards +x, ``[:, 1]`` towards −x).
    info : dict
        Provenance (observer options, feed speeds, filled bins, stage source).
    """

    position_start: float
    bin_width: float
    positive: np.ndarray
    negative: np.ndarray
    min_speed: float
    velocity_cutoff: float
    method: str = "medob"
    cover_speed: float = 0.0
    runs: tuple[int, ...] = ()
    discarded: tuple[int, ...] = ()
    per_run_deviation: np.ndarray = field(default_factory=lambda: np.zeros(0))
    run_curves: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 0)))
    info: dict[str, Any] = field(default_factory=dict)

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
            for sign, name in ((1, "+x"), (-1, "-x")):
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

    # -- identification ----------------------------------------------------------------
    @classmethod
    def from_idle_runs(
        cls,
        traces: Sequence[Trace],
        stage: StageParameters,
        discard: int = 2,
        method: str = "medob",
        bin_width: float = 100e-6,
        *,
        speed_fraction: float = 0.8,
        apply_fraction: float = 0.25,
        velocity_cutoff: float = 20.0,
        min_samples: int = 10,
        **observer_options: Any,
    ) -> FrictionMap:
        """Identify the friction map from idling runs of the cutting trajectory.

        Parameters
        ----------
        traces : sequence of Trace
            Idling runs in the order they were made (no cutting).
        stage : StageParameters
            Identified stage.
        discard : int
            Number of leading (warm-up) runs to leave out of the mean (paper: 2 of 5).
        method : {"thrust", "dob", "medob", "kalman"}
            Observer run without friction compensation.
        bin_width : float
            Position bin [m] (50–100 µm resolves the 5 mm lead ripple).
        speed_fraction : float
            Keep samples with smoothed speed >= this fraction of the run's feed speed
            (``|meta.feed_rate|``, else the 99th percentile of the smoothed speed).
        apply_fraction : float
            During estimation, friction is subtracted while the smoothed speed is at least
            this fraction of the slowest kept feed speed (the map's ``min_speed``). Lower
            than ``speed_fraction``: at slow feeds the cutting force itself makes the table
            speed ripple, and compensation must not switch off with it.
        velocity_cutoff : float
            Low-pass cutoff of the direction velocity [Hz].
        min_samples : int
            Fewest samples for a bin of one run to count.
        **observer_options
            ``cutoff``, ``order``, ``lag_compensation``, ``viscous`` of the observer.

        Returns
        -------
        FrictionMap
        """
        from cutforce.observers import make_observer  # deferred: observers use this module

        traces = list(traces)
        if discard < 0:
            raise ValueError(f"discard must be >= 0, got {discard}")
        if len(traces) <= discard:
            raise ValueError(f"{len(traces)} idling runs given but {discard} are to be"
                             " discarded: at least one must remain")
        if not bin_width > 0:
            raise ValueError(f"bin_width must be positive, got {bin_width}")
        if not 0 < speed_fraction <= 1:
            raise ValueError(f"speed_fraction must lie in (0, 1], got {speed_fraction}")
        if not 0 < apply_fraction <= speed_fraction:
            raise ValueError(
                f"apply_fraction must lie in (0, speed_fraction], got {apply_fraction}"
            )
        for bad in ("friction", "sample_period", "velocity_cutoff"):
            if bad in observer_options:
                raise ValueError(f"observer option {bad!r} is set by from_idle_runs")

        samples, thresholds, feeds = [], [], []
        for trace in traces:
            obs = make_observer(method, stage, sample_period=trace.sample_period,
                                velocity_cutoff=velocity_cutoff, **observer_options)
            est, position, velocity = obs._estimate_with_motion(trace)
            # the LPF output lags its input: bin it at the position it describes
            lag = round(obs.lpf_group_delay / trace.sample_period)
            if lag:
                position = np.concatenate([np.full(lag, position[0]), position[:-lag]])
                velocity = np.concatenate([np.full(lag, velocity[0]), velocity[:-lag]])
            speed = np.abs(velocity)
            if trace.meta.feed_rate:
                feed = abs(float(trace.meta.feed_rate))
            else:
                feed = float(np.percentile(speed[est.valid], 99)) if est.valid.any() else 0.0
            if not feed > 0:
                raise ValueError(f"idling run {len(samples) + 1} does not move")
            keep = est.valid & (speed >= speed_fraction * feed)
            samples.append((position[keep], est.force[keep], np.sign(velocity[keep])))
            thresholds.append(speed_fraction * feed)
            feeds.append(feed)

        all_pos = np.concatenate([s[0] for s in samples])
        if all_pos.size == 0:
            raise ValueError("no idling sample moves at the feed speed")
        x0 = math.floor(all_pos.min() / bin_width) * bin_width
        n_bins = math.floor((all_pos.max() - x0) / bin_width) + 1
        curves = np.full((len(traces), 2, n_bins), np.nan)
        for r, (pos, force, sign) in enumerate(samples):
            idx = np.clip(((pos - x0) / bin_width).astype(np.int64), 0, n_bins - 1)
            for row, s in ((0, 1.0), (1, -1.0)):
                sel = sign == s
                counts = np.bincount(idx[sel], minlength=n_bins)
                sums = np.bincount(idx[sel], weights=force[sel], minlength=n_bins)
                ok = counts >= min_samples
                curves[r, row, ok] = sums[ok] / counts[ok]

        kept = curves[discard:]
        everywhere = np.all(np.isfinite(kept), axis=0)
        mean = np.where(everywhere, np.mean(np.where(everywhere, kept, 0.0), axis=0), np.nan)
        filled = 0
        for row in range(2):
            defined = np.flatnonzero(np.isfinite(mean[row]))
            if defined.size:
                inner = np.arange(defined[0], defined[-1] + 1)
                gaps = inner[~np.isfinite(mean[row, inner])]
                filled += int(gaps.size)
                mean[row, gaps] = np.interp(gaps, defined, mean[row, defined])
        if not np.isfinite(mean).any():
            raise ValueError("the kept idling runs share no position bin")

        diff = curves - mean[None]
        deviation = np.array([
            float(np.sqrt(np.nanmean(d ** 2))) if np.isfinite(d).any() else math.nan
            for d in diff
        ])
        run_ids = tuple(
            int(t.meta.run) if t.meta.run is not None else i + 1 for i, t in enumerate(traces)
        )
        info = {
            "observer": {k: _json_safe(v) for k, v in observer_options.items()},
            "speed_fraction": speed_fraction,
            "apply_fraction": apply_fraction,
            "feed_speeds": feeds,
            "min_samples": min_samples,
            "filled_bins": filled,
            "stage_source": stage.source,
        }
        return cls(
            position_start=x0,
            bin_width=bin_width,
            positive=mean[0],
            negative=mean[1],
            min_speed=apply_fraction * min(feeds[discard:]),
            cover_speed=min(thresholds[discard:]),
            velocity_cutoff=velocity_cutoff,
            method=method,
            runs=run_ids,
            discarded=run_ids[:discard],
            per_run_deviation=deviation,
            run_curves=curves,
            info=info,
        )

    # -- files -------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the map as Parquet (bins as rows, facts in the schema metadata), atomically.

        Parameters
        ----------
        path : path-like
            Target file; written to a temporary file beside it, then renamed.

        Returns
        -------
        Path
        """
        target = Path(path)
        columns: dict[str, np.ndarray] = {
            "position": self.bin_centres,
            "positive": self.positive,
            "negative": self.negative,
        }
        for i in range(self.run_curves.shape[0]):
            columns[f"run{i}_positive"] = self.run_curves[i, 0]
            columns[f"run{i}_negative"] = self.run_curves[i, 1]
        meta = {
            "format": FORMAT_VERSION,
            "position_start": self.position_start,
            "bin_width": self.bin_width,
            "min_speed": self.min_speed,
            "cover_speed": self.cover_speed,
            "velocity_cutoff": self.velocity_cutoff,
            "method": self.method,
            "runs": list(self.runs),
            "discarded": list(self.discarded),
            "per_run_deviation": [None if math.isnan(v) else v for v in self.per_run_deviation],
            "info": self.info,
            "units": {"position": "m", "positive": "N", "negative": "N"},
        }
        table = pa.table(columns).replace_schema_metadata(
            {METADATA_KEY: json.dumps(meta).encode()}
        )
        target.parent.mkdir(parents=True, exist_ok=True)
        return atomic_write(target, lambda fh: pq.write_table(table, fh))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> FrictionMap:
        """Read a map written by :meth:`save`.

        Parameters
        ----------
        path : path-like
            Parquet file.

        Returns
        -------
        FrictionMap
        """
        table = pq.read_table(path)
        raw = (table.schema.metadata or {}).get(METADATA_KEY)
        if raw is None:
            raise ValueError(f"{path}: not a cutforce friction map (no {METADATA_KEY!r} metadata)")
        meta = json.loads(raw)
        if meta.get("format") != FORMAT_VERSION:
            raise ValueError(f"{path}: friction map format {meta.get('format')!r}, expected"
                             f" {FORMAT_VERSION}")
        n_runs = len(meta["runs"])
        curves = np.array([
            [table.column(f"run{i}_positive").to_numpy(), table.column(f"run{i}_negative")
             .to_numpy()] for i in range(n_runs)
        ]).reshape(n_runs, 2, table.num_rows)
        return cls(
            position_start=float(meta["position_start"]),
            bin_width=float(meta["bin_width"]),
            positive=table.column("positive").to_numpy(),
            negative=table.column("negative").to_numpy(),
            min_speed=float(meta["min_speed"]),
            cover_speed=float(meta.get("cover_speed", 0.0)),
            velocity_cutoff=float(meta["velocity_cutoff"]),
            method=str(meta["method"]),
            runs=tuple(meta["runs"]),
            discarded=tuple(meta["discarded"]),
            per_run_deviation=np.array(
                [math.nan if v is None else v for v in meta["per_run_deviation"]], dtype=float
            ),
            run_curves=curves,
            info=meta.get("info", {}),
        )
