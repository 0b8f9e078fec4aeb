"""The monitors' settings: process data the machinist gives and the detectors' design choices.

Process data (:class:`ProcessInfo`) are what a machinist knows from the program: spindle speed
and flute count (or found from the force spectrum, :mod:`cutforce.monitoring.spindle`), and
the force limit for overload. Everything else (:class:`MonitorConfig`) is the monitor
designer's choice, fixed for all speeds and cuts; every threshold is in units of a noise
level the monitor measures on the cut itself, so that it adapts to load, immersion and the
estimator's noise.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

__all__ = ["DEFAULT_CONFIG", "MonitorConfig", "ProcessInfo"]


@dataclass(frozen=True)
class ProcessInfo:
    """What the machinist tells the monitor about the cut.

    Parameters
    ----------
    spindle_speed : float
        [min⁻¹].
    flutes : int
        Number of flutes z.
    force_limit : float or None
        Overload limit on the magnitude of the force [N]; None: no overload monitor.
    """

    spindle_speed: float
    flutes: int
    force_limit: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.spindle_speed) and self.spindle_speed > 0):
            raise ValueError(f"spindle_speed must be positive [min^-1], got {self.spindle_speed!r}")
        if int(self.flutes) != self.flutes or self.flutes < 1:
            raise ValueError(f"flutes must be an integer >= 1, got {self.flutes!r}")
        if self.force_limit is not None and not self.force_limit > 0:
            raise ValueError(f"force_limit must be positive [N], got {self.force_limit!r}")

    @property
    def spindle_frequency(self) -> float:
        """Revolutions per second [Hz]."""
        return self.spindle_speed / 60.0

    @property
    def tooth_pass_frequency(self) -> float:
        """``z·n/60`` [Hz]."""
        return self.flutes * self.spindle_speed / 60.0


@dataclass(frozen=True)
class MonitorConfig:
    """Design choices of the monitors (defaults are the ones the study measures).

    Tooth features (breakage, chipping)
    -----------------------------------
    bins_per_tooth : int
        Force averaged in this many spindle-angle bins per tooth period: the tooth waveform.
    template_teeth : float
        Memory [teeth] of the mean tooth waveform (the template the gains project on).
    baseline_revolutions : float
        Memory [revolutions] of each flute's usual share of the cut (runout pattern): long,
        so that a chip stands out until it is reported.
    noise_teeth : float
        Memory [teeth] of the noise estimates.
    warmup_revolutions : int
        Revolutions of steady, engaged cutting before the tooth detectors decide.
    engaged_noise : float
        The cut is engaged while the RMS of the tooth-gain residual is below this (in an air
        cut the gains are noise).
    steady_feed : float
        Largest relative change of the table's travel per revolution from one revolution to
        the next for steady feed; other teeth are not judged.
    breakage_sigma : float
        Breakage: a tooth's gain residual, or the per-sample statistic ``E``, below
        ``−breakage_sigma`` noise levels (5.5: below 0.03 false alarms per hour at
        12 000 min⁻¹ for Gaussian noise, one independent test per tooth; the estimate's
        tails are heavier, so the tooth and pattern decisions wait for the flute's next tooth
        to confirm them, :mod:`cutforce.monitoring.teeth`) ...
    breakage_drop : float
        ... and a loss of more than ``breakage_drop`` of the tooth's expected gain, or of
        the RMS of the mean tooth waveform (a relative loss, so that load steps of a few per
        cent never alarm).
    breakage_memory : float
        Memory [revolutions] of the noise level of ``E``.
    breakage_load : float
        ... while the template's RMS (the load) changed by less than this fraction over the
        last four revolutions: on entry, exit and depth or width steps a flute's share moves
        on its own (a breakage barely moves the template: the next flute takes the chip).
    steady_load : float
        Chipping is judged only while the template's RMS (the load) stays within this
        fraction over four revolutions and each revolution's mean tooth gain (its cut
        against the template, which follows a step revolutions late) within this fraction
        of 1 or four of its noise levels, and from 32 such revolutions on; during load changes
        the flute pattern is re-learned (the chipping detector is blind there: on entry, and
        for about 40 revolutions after a depth or width step).
    chipping_reference : float
        CUSUM reference κ [noise levels per revolution] per flute.
    chipping_threshold : float
        CUSUM decision threshold h [noise levels]: with κ = 1 an in-control run length of
        ``exp(2κ(h + 1.166))/(2κ²)`` ≈ 10¹¹ revolutions (Siegmund) for independent Gaussian
        noise; the margin is for what the estimate is not (correlated from one revolution to
        the next at high speed, drifting slowly). κ = 1 also lets slow pattern drifts of up
        to one noise level per revolution pass.
    latch_revolutions : int
        After a breakage or chipping event, the tooth detectors re-learn for this many
        revolutions before the next decision.

    Chatter
    -------
    chatter_band : (float, float)
        Band [Hz] searched for chatter (the comb removes all spindle harmonics first).
    chatter_hop : float
        Decision interval [s].
    chatter_window : int
        Samples in the spectrum that locates the chatter frequency (a power of two).
    chatter_ratio : float
        Chatter when the band energy of the double comb's output (:mod:`.chatter`)
        exceeds this multiple of its stable level ...
    chatter_peak : float
        ... with a spectral peak this many times the band's median level ...
    chatter_opr : float
        ... and a once-per-revolution indicator of at least this (the share of the force's
        variance that does not repeat every revolution: about 0 for a stable cut, about 1
        once it chatters; what leaks through the comb while the load grows at an entry
        repeats, and stays below it) ...
    chatter_hops : int
        ... in this many consecutive decisions.

    Overload
    --------
    overload_window : float
        Moving average [s] before the absolute limit (the estimate's noise is wide-band).

    Envelopes and air cut (teach-in)
    --------------------------------
    path_bin : float
        Path-length bin [m] along which parts are compared.
    envelope_sigma : float
        Band half-width in pooled relative standard deviations (times ``sqrt(1 + 1/N)``).
    envelope_prior : float
        Relative spread assumed before parts are learned (prior of the pooled estimate).
    envelope_prior_weight : float
        Degrees of freedom of that prior.
    envelope_margin : float
        Band half-width floor as a fraction of the reference level.
    air_cut_fraction : float
        Air cut where the level falls below this fraction of the reference's cutting level
        (above the noise floor) and below the taught band, ...
    air_cut_bins : int
        ... for this many consecutive path bins.

    Wear
    ----
    wear_warning, wear_limit : float
        Relative rise of a part's mean cutting level over the reference that warns, and the
        limit whose projected part number is reported.
    """

    bins_per_tooth: int = 16
    template_teeth: float = 16.0
    baseline_revolutions: float = 64.0
    noise_teeth: float = 32.0
    warmup_revolutions: int = 8
    engaged_noise: float = 0.35
    steady_feed: float = 0.05
    breakage_sigma: float = 5.5
    breakage_drop: float = 0.6
    breakage_memory: float = 16.0
    breakage_load: float = 0.1
    steady_load: float = 0.1
    chipping_reference: float = 1.0
    chipping_threshold: float = 12.0
    latch_revolutions: int = 16
    chatter_band: tuple[float, float] = (200.0, 2000.0)
    chatter_hop: float = 0.01
    chatter_window: int = 1024
    chatter_ratio: float = 4.0
    chatter_peak: float = 30.0
    chatter_opr: float = 0.2
    chatter_hops: int = 2
    overload_window: float = 1e-3
    path_bin: float = 0.25e-3
    envelope_sigma: float = 4.0
    envelope_prior: float = 0.1
    envelope_prior_weight: float = 5.0
    envelope_margin: float = 0.1
    air_cut_fraction: float = 0.3
    air_cut_bins: int = 2
    wear_warning: float = 0.2
    wear_limit: float = 0.5

    def __post_init__(self) -> None:
        if self.bins_per_tooth < 4:
            raise ValueError(f"bins_per_tooth must be >= 4, got {self.bins_per_tooth!r}")
        lo, hi = self.chatter_band
        if not 0 < lo < hi:
            raise ValueError(
                f"chatter_band must satisfy 0 < low < high [Hz], got {self.chatter_band!r}"
            )
        n = self.chatter_window
        if n < 64 or n & (n - 1):
            raise ValueError(f"chatter_window must be a power of two >= 64, got {n!r}")
        for name in ("template_teeth", "baseline_revolutions", "noise_teeth", "chatter_hop",
                     "overload_window", "path_bin", "chatter_ratio", "chatter_peak"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not 0 <= self.chatter_opr < 1:
            raise ValueError(f"chatter_opr must lie in [0, 1), got {self.chatter_opr!r}")

    def to_dict(self) -> dict[str, Any]:
        """Return all settings as a plain dictionary."""
        return asdict(self)


DEFAULT_CONFIG = MonitorConfig()
