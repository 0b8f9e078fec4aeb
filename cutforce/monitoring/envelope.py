"""Teach-in: envelopes learned from good parts along the path, air cuts, and the wear trend.

Every steady tooth has a *cutting level* (the AC force of its waveform less the noise,
:mod:`cutforce.monitoring.teeth`), free of the friction that the estimator cannot remove
completely. A part is the mean level per path bin (``path_bin`` of path length,
:mod:`cutforce.monitoring.path`): a :class:`PartSummary`.

:class:`TeachIn` learns ``N`` good parts of one program: per bin the mean level ``μ``, and one
relative spread ``s`` pooled over all cutting bins and parts, shrunk towards a prior (``ν₀``
degrees of freedom at ``envelope_prior``) so that one part gives a wide band and more parts a
narrower one, and the level's noise floor ``s_floor`` (its spread where the program does not
cut). Each bin's spread ``s_b`` is the model ``√((s·μ)² + s_floor²)`` (``s_floor`` where it
does not cut) shrunk towards the bin's own variance over the parts. Where the program cuts
the band is ``μ ± max(k·√(1+1/N)·s_b, margin·μ)``; where it does not,
``μ ± (k·√(1+1/N)·s_b + margin·typical)``; each widened to its neighbouring bins' limits
(one bin of slack along the path).
:class:`EnvelopeMonitor` compares a running part bin by bin:

* ``air_cut`` (alarm): the reference cuts in the bin (its level at least a quarter of the
  program's typical cutting level) and the part's level is below ``air_cut_fraction·μ`` and
  below the band for ``air_cut_bins`` bins in a row — a missing tool, or a missing
  workpiece (where the good parts scatter as much as the cut itself, the band reaches below
  zero and no air cut can be told from noise);
* ``envelope`` (warning): the level leaves the band (reported once per excursion).

The good parts also teach the chatter monitor where the program itself rings the axis: the
largest chatter-band energy per path bin (:meth:`TeachIn.chatter_limit`,
:mod:`cutforce.monitoring.chatter`, "Teach-in").

The wear trend (:class:`WearTrend`) follows the ratio of each part's mean cutting level to the
reference's over the bins where both cut: a blunt tool pushes harder (edge forces grow with the
flank wear land). A rise above ``wear_warning`` is reported with its drift per part and the
part at which the linear trend reaches ``wear_limit``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np
from numpy.typing import NDArray

from cutforce.io.atomic import atomic_write_text
from cutforce.monitoring._layout import FLAG_STEADY
from cutforce.monitoring.chatter import held_by_teach_in
from cutforce.monitoring.config import MonitorConfig, ProcessInfo
from cutforce.monitoring.events import MonitorEvent
from cutforce.monitoring.path import PathProfile
from cutforce.monitoring.teeth import ToothRecords

__all__ = ["EnvelopeMonitor", "PartSummary", "TeachIn", "WearTrend"]

FORMAT = "cutforce.teach-in/1"
_CUTTING_SHARE = 0.25  # of the program's typical (90th percentile) level


@numba.njit(cache=True)
def _bin_teeth(bins: NDArray, use: NDArray, level: NDArray, start: NDArray, sums: NDArray,
               counts: NDArray, starts: NDArray) -> None:  # fmt: skip
    """Add the used teeth's levels to their path bins; the first one's start opens a bin."""
    for k in range(bins.shape[0]):
        if use[k]:
            b = bins[k]
            sums[b] += level[k]
            counts[b] += 1
            if math.isnan(starts[b]):
                starts[b] = start[k]


@dataclass(frozen=True)
class PartSummary:
    """One monitored part: its path and its cutting level per path bin.

    Parameters
    ----------
    spindle_speed : float
        [min⁻¹].
    flutes : int
    path_bin : float
        [m].
    bins_per_tooth : int
        The tooth-waveform resolution the levels were taken with.
    profile : PathProfile
    level : ndarray, shape (n_bins,)
        Mean cutting level per bin [N] (NaN: no steady tooth there).
    end_time : float
        Time of the part's last sample [s].
    chatter : ndarray, shape (n,)
        Largest chatter-band hop energy [N²] per path bin (the double comb's,
        :mod:`cutforce.monitoring.chatter`; 0: no valid hop); empty if not recorded.
    """

    spindle_speed: float
    flutes: int
    path_bin: float
    bins_per_tooth: int
    profile: PathProfile
    level: NDArray = field(repr=False)
    end_time: float = math.nan
    chatter: NDArray = field(default_factory=lambda: np.zeros(0), repr=False)


class TeachIn:
    """Envelopes learned from good parts of one program (see the module docstring).

    Parameters
    ----------
    parts : sequence of PartSummary
        Good parts of one program (same speed, flutes, path), at least one.
    config : MonitorConfig
        Band settings.

    Raises
    ------
    ValueError
        If the parts are not of one program (the message says how they differ).
    """

    def __init__(self, parts: Sequence[PartSummary], config: MonitorConfig) -> None:
        if not parts:
            raise ValueError("teach-in needs at least one good part")
        first = parts[0]
        for k, p in enumerate(parts[1:], start=2):
            reasons = _mismatch(first, p)
            if reasons:
                raise ValueError(f"good part {k} is not of the same program: {'; '.join(reasons)}")
        n_bins = max(p.level.size for p in parts)
        levels = np.full((len(parts), n_bins), np.nan)
        for k, p in enumerate(parts):
            levels[k, : p.level.size] = p.level
        counts = np.sum(np.isfinite(levels), axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(counts > 0, np.nansum(levels, axis=0) / counts, np.nan)
        self.parts = len(parts)
        self.first = first
        self.mean = mean
        self.config = config
        typical = np.nanpercentile(mean, 90) if np.isfinite(mean).any() else 0.0
        self.cutting = np.nan_to_num(mean) >= _CUTTING_SHARE * typical
        self.typical = float(typical)
        dev = levels[:, self.cutting] / mean[self.cutting] - 1.0
        dev = dev[np.isfinite(dev)]
        floor = levels[:, ~self.cutting] - mean[~self.cutting]
        floor = floor[np.isfinite(floor)]
        dof = max(0, dev.size - int(self.cutting.sum()))  # one mean per bin
        nu0, s0 = config.envelope_prior_weight, config.envelope_prior
        self.spread = math.sqrt((nu0 * s0**2 + float(np.sum(dev**2))) / (nu0 + dof))
        floor_dof = max(0, floor.size - int((~self.cutting).sum()))
        floor_prior = s0 * typical
        self.floor_spread = math.sqrt(
            (nu0 * floor_prior**2 + float(np.sum(floor**2))) / (nu0 + floor_dof)
        )
        # the floor enters the cutting bins' model only as measured (its prior is for the
        # bins that do not cut)
        self.bin_spread = self._bin_spread(levels, counts,
                                           self.floor_spread if floor_dof > 0 else 0.0)
        # the largest chatter-band energy any good part showed per bin (:mod:`.chatter`)
        self.chatter = np.zeros(max((p.chatter.size for p in parts), default=0))
        for p in parts:
            self.chatter[: p.chatter.size] = np.maximum(self.chatter[: p.chatter.size],
                                                        np.nan_to_num(p.chatter))  # fmt: skip

    def chatter_limit(self) -> NDArray | None:
        """Taught chatter-band energy per path bin, with one bin of slack along the path.

        Returns
        -------
        ndarray or None
            Per bin the largest hop energy [N²] of the good parts in it and its two
            neighbours (:mod:`cutforce.monitoring.chatter`); None if they recorded none (a
            reference saved before the chatter profile was taught).
        """
        c = self.chatter
        if c.size == 0:
            return None
        out = c.copy()
        out[1:] = np.maximum(out[1:], c[:-1])
        out[:-1] = np.maximum(out[:-1], c[1:])
        return out

    def _bin_spread(self, levels: NDArray, counts: NDArray, floor: float) -> NDArray:
        """Per-bin spread [N]: the pooled model shrunk towards each bin's own variance.

        The model is ``√((s·μ)² + s_floor²)`` where the program cuts (relative spread plus
        the level's noise floor, which matters where the level is small: entries, exits)
        and ``s_floor`` elsewhere; a bin's own variance over the good parts (``N − 1``
        degrees of freedom) counts against the model's ``ν₀`` — a bin that varied from part
        to part (the estimator's start, a transition) gets a wider band.
        """
        mean = np.nan_to_num(self.mean)
        model2 = np.where(self.cutting, (self.spread * mean) ** 2 + floor**2,
                          self.floor_spread**2)  # fmt: skip
        dof = np.maximum(counts - 1, 0).astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            own = np.where(dof > 0, np.nansum((levels - self.mean) ** 2, axis=0) / dof, 0.0)
        nu0 = self.config.envelope_prior_weight
        return np.sqrt((nu0 * model2 + dof * own) / (nu0 + dof))

    def rang_as_much(self, event: MonitorEvent) -> bool:
        """Whether the good parts rang as much where a chatter event was decided.

        Parameters
        ----------
        event : MonitorEvent
            A chatter event with ``data["energy"]`` and ``data["path_bin"]`` (of a monitor
            that knew the path).

        Returns
        -------
        bool
            True if the event's energy is at most ``chatter_ratio`` times the taught one
            there (:meth:`chatter_limit`): against this reference it would not have been
            raised.
        """
        limit = self.chatter_limit()
        b = event.data.get("path_bin")
        if limit is None or b is None:
            return False
        return bool(held_by_teach_in(float(event.data["energy"]), int(b), limit,
                                     self.config.chatter_ratio))  # fmt: skip

    def band(self) -> tuple[NDArray, NDArray]:
        """Lower and upper limit of the level per bin [N].

        Where the program cuts, ``μ ± max(k·√(1+1/N)·s_b, margin·μ)``; elsewhere
        ``μ ± (k·√(1+1/N)·s_b + margin·typical)`` (``s_b``: the bin's spread); each widened
        to its neighbours' limits (one bin of slack along the path).
        """
        cfg = self.config
        k = cfg.envelope_sigma * math.sqrt(1.0 + 1.0 / self.parts)
        mean = np.nan_to_num(self.mean)
        spread = k * self.bin_spread
        half = np.where(self.cutting, np.maximum(spread, cfg.envelope_margin * mean),
                        spread + cfg.envelope_margin * self.typical)  # fmt: skip
        # one bin of slack along the path: where the level climbs or falls (entry, exit,
        # steps) a part a fraction of a bin off along the path must still pass
        lo, hi = mean - half, mean + half
        lo[1:] = np.minimum(lo[1:], lo[:-1])
        lo[:-1] = np.minimum(lo[:-1], (mean - half)[1:])
        hi[1:] = np.maximum(hi[1:], hi[:-1])
        hi[:-1] = np.maximum(hi[:-1], (mean + half)[1:])
        return lo, hi

    def check(
        self, process: ProcessInfo, profile: PathProfile | None = None, complete: bool = True
    ) -> None:
        """Refuse a part of another program.

        Parameters
        ----------
        process : ProcessInfo
        profile : PathProfile, optional
            The part's path.
        complete : bool
            False: the path has only begun, and only its start is compared.

        Raises
        ------
        ValueError
            Naming what differs.
        """
        reasons = []
        if not math.isclose(process.spindle_speed, self.first.spindle_speed, rel_tol=1e-3):
            reasons.append(f"spindle speed {process.spindle_speed:g} min^-1, the reference's"
                           f" {self.first.spindle_speed:g} min^-1")  # fmt: skip
        if process.flutes != self.first.flutes:
            reasons.append(f"{process.flutes} flutes, the reference {self.first.flutes}")
        if profile is not None:
            diffs = self.first.profile.differences(profile)
            reasons.extend(diffs if complete else [d for d in diffs if d.startswith("it starts")])
        if reasons:
            raise ValueError("reference is from another program: " + "; ".join(reasons))

    def to_dict(self) -> dict:
        """JSON-serialisable form (the learned parts themselves are not kept)."""
        return {
            "format": FORMAT,
            "parts": self.parts,
            "spindle_speed": self.first.spindle_speed,
            "flutes": self.first.flutes,
            "path_bin": self.first.path_bin,
            "bins_per_tooth": self.first.bins_per_tooth,
            "profile": self.first.profile.to_dict(),
            "mean": [None if not math.isfinite(v) else float(v) for v in self.mean],
            "spread": self.spread,
            "floor_spread": self.floor_spread,
            "bin_spread": [float(v) for v in self.bin_spread],
            "chatter": [float(v) for v in self.chatter],
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the reference as JSON (atomically).

        Parameters
        ----------
        path : path-like
            Target file (its directory must exist).

        Returns
        -------
        Path
            The file written.
        """
        return atomic_write_text(path, json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path: str | os.PathLike[str], config: MonitorConfig) -> TeachIn:
        """Read a reference written by :meth:`save`.

        Parameters
        ----------
        path : path-like
        config : MonitorConfig
            Band settings; its ``path_bin`` and ``bins_per_tooth`` must be those the
            reference was taught with.

        Returns
        -------
        TeachIn

        Raises
        ------
        ValueError
            One line naming the file: not JSON, not a teach-in reference (another format or
            version), fields missing or inconsistent, or taught with other path or tooth
            bins than ``config``'s.
        OSError
            If the file cannot be read.
        """
        text = Path(path).read_text(encoding="utf-8", errors="replace")
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ValueError(f"{path}: not a cutforce teach-in reference (not JSON: {exc})"
                             ) from None  # fmt: skip
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            found = data.get("format") if isinstance(data, dict) else None
            raise ValueError(f"{path}: not a cutforce teach-in reference (format"
                             f" {found!r}, expected {FORMAT!r})")  # fmt: skip
        try:
            mean = np.array([math.nan if v is None else v for v in data["mean"]], dtype=float)
            bin_spread = np.asarray(data["bin_spread"], dtype=float)
            part = PartSummary(
                float(data["spindle_speed"]), int(data["flutes"]), float(data["path_bin"]),
                int(data["bins_per_tooth"]), PathProfile.from_dict(data["profile"]), mean,
            )  # fmt: skip
            parts, spread = int(data["parts"]), float(data["spread"])
            floor_spread = float(data["floor_spread"])
            # optional: references written before the chatter profile was taught lack it
            chatter = np.asarray(data.get("chatter", []), dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            what = f"field {exc}" if isinstance(exc, KeyError) else str(exc)
            raise ValueError(f"{path}: damaged teach-in reference ({what})") from None
        problems = []
        if mean.ndim != 1 or bin_spread.shape != mean.shape:
            problems.append(f"{bin_spread.size} bin spreads for {mean.size} bins")
        if chatter.ndim != 1 or not np.all(chatter >= 0):  # NaN too
            problems.append("chatter energies must be a list of numbers >= 0")
        if parts < 1 or not (spread >= 0 and floor_spread >= 0):
            problems.append("parts, spread or floor spread out of range")
        if part.spindle_speed <= 0 or part.flutes < 1:
            problems.append("spindle speed or flutes out of range")
        if problems:
            raise ValueError(f"{path}: damaged teach-in reference ({'; '.join(problems)})")
        if part.path_bin != config.path_bin or part.bins_per_tooth != config.bins_per_tooth:
            raise ValueError(f"{path}: taught with path bins of {part.path_bin * 1e3:g} mm and"
                             f" {part.bins_per_tooth} tooth bins, the monitors use"
                             f" {config.path_bin * 1e3:g} mm and {config.bins_per_tooth}")
        ref = cls([part], config)
        ref.parts = parts
        ref.spread = spread
        ref.floor_spread = floor_spread
        ref.bin_spread = bin_spread
        ref.chatter = chatter
        return ref


def _mismatch(a: PartSummary, b: PartSummary) -> list[str]:
    reasons = []
    if not math.isclose(a.spindle_speed, b.spindle_speed, rel_tol=1e-3):
        reasons.append(f"spindle speed {b.spindle_speed:g} vs {a.spindle_speed:g} min^-1")
    if a.flutes != b.flutes:
        reasons.append(f"{b.flutes} vs {a.flutes} flutes")
    if a.path_bin != b.path_bin or a.bins_per_tooth != b.bins_per_tooth:
        reasons.append("monitored with other path bins or tooth bins")
    reasons.extend(a.profile.differences(b.profile))
    return reasons


class EnvelopeMonitor:
    """Per-path-bin levels of a running part, checked against a teach-in reference.

    Parameters
    ----------
    process : ProcessInfo
    config : MonitorConfig
    reference : TeachIn or None
        None: the part is only summarised (first part, or teach-in itself).
    """

    def __init__(self, process: ProcessInfo, config: MonitorConfig,
                 reference: TeachIn | None = None) -> None:  # fmt: skip
        self.info = process
        self.config = config
        self.reference = reference
        if reference is not None:
            reference.check(process)
            self._lower, self._upper = reference.band()
        self.reset()

    def reset(self) -> None:
        """Start a new part."""
        self._sum = np.zeros(64)
        self._count = np.zeros(64, dtype=np.int64)
        self._start = np.full(64, np.nan)
        self._open = -1
        self._last = -1  # highest bin seen
        self._air_run = 0
        self._air_start = math.nan
        self._outside = False

    def _grow(self, n: int) -> None:
        if n <= self._sum.size:
            return
        size = max(n, 2 * self._sum.size)
        for name, fill in (("_sum", 0.0), ("_count", 0), ("_start", np.nan)):
            old = getattr(self, name)
            new = np.full(size, fill, dtype=old.dtype)
            new[: old.size] = old
            setattr(self, name, new)

    def process(self, teeth: ToothRecords, path: NDArray) -> list[MonitorEvent]:
        """Take the teeth of one chunk with their path coordinates [m]; return events."""
        out: list[MonitorEvent] = []
        if len(teeth) == 0:
            return out
        bins = np.floor(path / self.config.path_bin).astype(np.int64)
        use = ((teeth.flags & FLAG_STEADY) > 0) & np.isfinite(teeth.level)
        self._grow(int(bins.max()) + 1)
        self._last = max(self._last, int(bins.max()))
        _bin_teeth(bins, use, teeth.level, teeth.start, self._sum, self._count, self._start)
        if self.reference is None:
            return out
        # the path only grows: a bin is complete when a tooth of a later bin arrives
        uniq, first = np.unique(bins, return_index=True)
        for k, b in enumerate(uniq.tolist()):
            if b > self._open:
                if self._open >= 0:
                    out.extend(self._close(self._open, float(teeth.end[first[k]])))
                self._open = b
        return out

    def _close(self, b: int, now: float) -> list[MonitorEvent]:
        ref = self.reference
        if ref is None or b >= min(ref.mean.size, self._count.size) or not self._full(b):
            return []
        level = self._sum[b] / self._count[b]
        mu = ref.mean[b]
        if not math.isfinite(mu):
            return []
        cfg = self.config
        events = []
        t0 = self._start[b]
        at = f"at path {b * cfg.path_bin * 1e3:.2f} mm"
        lo, hi = self._lower[b], self._upper[b]
        # an air cut must also leave the taught band: where the good parts' level scatters
        # as much as the cut itself (a small cut in a noisy estimate) a low bin is noise
        air = min(cfg.air_cut_fraction * mu, lo)
        if ref.cutting[b] and level < air:
            if self._air_run == 0:
                self._air_start = t0
            self._air_run += 1
            if self._air_run == cfg.air_cut_bins:
                events.append(MonitorEvent(
                    time=self._air_start, kind="air_cut", severity="alarm", value=level,
                    threshold=air,
                    detail=(f"no cutting force {at}: level {level:.2f} N where the reference"
                            f" cut with {mu:.2f} N (missing tool or workpiece)"),
                    detected_at=now, data={"path": b * cfg.path_bin, "unit": "N"},
                ))  # fmt: skip
            return events
        self._air_run = 0
        outside = level < lo or level > hi
        if outside and not self._outside:
            side, limit = ("above", hi) if level > hi else ("below", lo)
            events.append(MonitorEvent(
                time=t0, kind="envelope", severity="warning", value=level, threshold=limit,
                detail=(f"cutting level {level:.2f} N {side} the taught band"
                        f" [{lo:.2f}, {hi:.2f}] N {at} ({ref.parts} good parts)"),
                detected_at=now, data={"path": b * cfg.path_bin, "unit": "N", "reference": mu},
            ))  # fmt: skip
        self._outside = outside
        return events

    def finish(self, now: float) -> list[MonitorEvent]:
        """Close the last bin (the part ended at ``now`` [s])."""
        out = self._close(self._open, now) if self._open >= 0 else []
        self._open = -1
        return out

    def _full(self, b: int) -> bool:
        """Whether bin ``b`` holds a revolution of steady teeth.

        A mean of fewer (the path's first and last bins, an acceleration) is too noisy to be
        judged or taught.
        """
        return bool(self._count[b] >= self.info.flutes)

    def levels(self) -> NDArray:
        """Mean level per path bin so far [N] (NaN: less than a revolution of steady teeth)."""
        n = self._last + 1
        with np.errstate(invalid="ignore", divide="ignore"):
            out = self._sum[:n] / self._count[:n]
        return np.where(self._count[:n] >= self.info.flutes, out, np.nan)


class WearTrend:
    """Mean cutting level of successive parts against a reference (see the module doc).

    Parameters
    ----------
    reference : TeachIn
    config : MonitorConfig
    """

    def __init__(self, reference: TeachIn, config: MonitorConfig) -> None:
        self.reference = reference
        self.config = config
        self.ratios: list[float] = []

    def ratio(self, part: PartSummary) -> float:
        """Part level over reference level, summed over the bins where both cut."""
        ref = self.reference
        n = min(part.level.size, ref.mean.size)
        use = ref.cutting[:n] & np.isfinite(part.level[:n]) & np.isfinite(ref.mean[:n])
        if not use.any():
            return math.nan
        return float(part.level[:n][use].sum() / ref.mean[:n][use].sum())

    def add(self, part: PartSummary, delay: float = 0.0) -> list[MonitorEvent]:
        """Add the next part; return a ``wear`` event if its drift exceeds the warning level.

        Parameters
        ----------
        part : PartSummary
        delay : float
            Estimator delay [s] added to the detection time.

        Returns
        -------
        list of MonitorEvent
        """
        r = self.ratio(part)
        self.ratios.append(r)
        cfg = self.config
        drift = r - 1.0
        if not (math.isfinite(drift) and drift > cfg.wear_warning):
            return []
        good = [(k, q) for k, q in enumerate(self.ratios) if math.isfinite(q)]
        slope, projected = math.nan, math.nan
        if len(good) >= 3:
            k, q = np.array(good, dtype=float).T
            slope, offset = np.polyfit(k, q, 1)
            if slope > 0:
                projected = (1.0 + cfg.wear_limit - offset) / slope + 1.0  # 1-based part
        n = len(self.ratios)
        tail = (f"; +{slope * 100:.1f} % per part, limit +{cfg.wear_limit * 100:.0f} % at part"
                f" {projected:.0f}") if math.isfinite(projected) else ""  # fmt: skip
        return [MonitorEvent(
            time=part.end_time, kind="wear",
            severity="alarm" if drift >= cfg.wear_limit else "warning",
            value=drift, threshold=cfg.wear_warning,
            detail=f"part {n}: cutting level +{drift * 100:.0f} % over the reference{tail}",
            detected_at=part.end_time + delay,
            data={"part": n, "slope": slope, "projected_part": projected, "unit": "relative"},
        )]  # fmt: skip
