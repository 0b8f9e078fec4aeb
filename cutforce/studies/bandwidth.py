"""Estimation bandwidth under a sinusoidal load (paper Section 3, Fig. 4).

For each frequency the table is held still under a 10 N sine load (simulator scenario
``sine-load``). Each observer sees only ``trace.without_truth()`` and a
:class:`~cutforce.stage.StageParameters`; no friction map is used (Section 3 excludes
friction). The estimate's response is the ratio of two phasors fitted by least squares at
the known frequency over the steady part of the load window:

* the estimate on its own time stamps ``estimate.time`` (input time minus its ``delay``),
  so the known dead time and difference alignment are removed;
* the dynamometer ``force_measured`` on the trace's time stamps (the applied sine plus
  sensor noise; exactly the applied sine on ``ideal``).

The deviation from the observer's own :meth:`~cutforce.observers.ForceObserver.design_response`
(its LPF times the second-difference kernel) measures everything the design does not
intend: model error (DOB: no resonance), residual lags, noise.

On a preset with friction the held table sticks: the load is then mostly carried by
friction the drive never feels, and the response mainly shows that, not the observer. With
``spindle_speed`` the load acts instead during the constant feed of that speed's cutting
trajectory, and friction is compensated by a map from five idling runs of the same
trajectory (two discarded), exactly as in a cutting test.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from cutforce.estimation import (
    DEFAULT_DESIGN,
    EstimatorDesign,
    EstimatorSettings,
    build_friction_map,
)
from cutforce.friction import FrictionMap
from cutforce.methods import METHODS
from cutforce.observers import make_observer
from cutforce.simulation import StageConfig, catalog_machine, simulate
from cutforce.stage import StageParameters
from cutforce.studies.common import DISCARD_RUNS, IDLE_RUNS, resolve_preset, resolve_stage

__all__ = [
    "BANDWIDTH_METHODS",
    "BandwidthRecord",
    "BandwidthResult",
    "bandwidth_study",
    "default_frequencies",
    "sine_phasor",
]

BANDWIDTH_METHODS: tuple[str, ...] = tuple(m for m in METHODS if m != "thrust")
"""The observers of Fig. 4 (and Kalman); thrust ignores inertia, so it has no bandwidth."""
#: Fraction of the load window skipped before fitting (transients of plant and controller).
SETTLE_FRACTION = 0.5


def default_frequencies(count: int = 25, f_min: float = 10.0, f_max: float = 1000.0) -> np.ndarray:
    """Log-spaced load frequencies [Hz] (paper Fig. 4: 10–1000 Hz).

    Parameters
    ----------
    count : int
        Number of frequencies (>= 2).
    f_min, f_max : float
        Range [Hz].

    Returns
    -------
    ndarray, shape (count,)
    """
    if count < 2 or not 0 < f_min < f_max:
        raise ValueError(f"need count >= 2 and 0 < f_min < f_max, got {count}, {f_min}, {f_max}")
    return np.geomspace(f_min, f_max, count)


def sine_phasor(time_s: np.ndarray, x: np.ndarray, frequency: float) -> complex:
    """Least-squares phasor P of ``x ≈ Re{P·exp(j2πf t)} + c`` [unit of x].

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Sample times [s] (absolute: the phase refers to t = 0).
    x : ndarray, shape (n,)
        Signal.
    frequency : float
        Known frequency f [Hz].

    Returns
    -------
    complex
        ``|P|`` is the amplitude, ``angle(P)`` the phase at t = 0 [rad].
    """
    t = np.asarray(time_s, dtype=float)
    y = np.asarray(x, dtype=float)
    if t.shape != y.shape or t.ndim != 1 or t.size < 3:
        raise ValueError(f"time and x must be 1-D of equal length >= 3, got {t.shape}, {y.shape}")
    w = 2.0 * math.pi * frequency
    # x = a cos ωt + b sin ωt + c  ⇒  P = a − j b
    basis = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(coef[0], -coef[1])


def _db(x: complex | float) -> float:
    return 20.0 * math.log10(abs(x))


def _deg(x: complex) -> float:
    return math.degrees(math.atan2(x.imag, x.real))


@dataclass(frozen=True)
class BandwidthRecord:
    """Response of one observer at one load frequency.

    Parameters
    ----------
    method : str
        ``"dob"``, ``"medob"`` or ``"kalman"``.
    frequency : float
        Load frequency [Hz].
    amplitude_ratio : float
        |estimate| / |applied| [-].
    phase : float
        Phase of the estimate relative to the applied sine, delay removed [deg].
    design_amplitude_ratio : float
        |design_response(f)| [-].
    design_phase : float
        Phase of the design response [deg].
    deviation_db : float
        20·log10 |response / design response| [dB].
    deviation_phase : float
        Phase of response / design response, wrapped to (−180, 180] [deg].
    applied_amplitude : float
        Fitted amplitude of the dynamometer force [N].
    cycles : float
        Load periods in the fitted span.
    """

    method: str
    frequency: float
    amplitude_ratio: float
    phase: float
    design_amplitude_ratio: float
    design_phase: float
    deviation_db: float
    deviation_phase: float
    applied_amplitude: float
    cycles: float

    @property
    def amplitude_db(self) -> float:
        """Amplitude ratio [dB]."""
        return _db(self.amplitude_ratio)

    def to_dict(self) -> dict[str, Any]:
        """Return the record as a JSON-serialisable dictionary (with ``amplitude_db``)."""
        out = asdict(self)
        out["amplitude_db"] = self.amplitude_db
        return out


@dataclass(frozen=True)
class BandwidthResult:
    """All records of one bandwidth study, ordered by method, then frequency.

    Parameters
    ----------
    preset : str
        Simulator preset name.
    records : tuple of BandwidthRecord
        One per (method, frequency).
    lag_compensation : bool
        Whether phase-lag compensation was on.
    sine_amplitude : float
        Applied load amplitude [N].
    design : EstimatorDesign
        Observer LPF used.
    stage_source : str
        Where the stage parameters came from.
    elapsed : float
        Wall-clock time of the study [s] (informational).
    spindle_speed : float or None
        Feed of the load runs as a spindle speed [min⁻¹]; None: table held still.
    """

    preset: str
    records: tuple[BandwidthRecord, ...]
    lag_compensation: bool
    sine_amplitude: float
    design: EstimatorDesign = DEFAULT_DESIGN
    stage_source: str = ""
    elapsed: float = field(default=0.0, compare=False)
    spindle_speed: float | None = None

    @property
    def methods(self) -> tuple[str, ...]:
        """Methods in record order."""
        return tuple(dict.fromkeys(r.method for r in self.records))

    @property
    def frequencies(self) -> np.ndarray:
        """Load frequencies [Hz], ascending."""
        return np.array(sorted({r.frequency for r in self.records}))

    def for_method(self, method: str) -> tuple[BandwidthRecord, ...]:
        """Return the records of one method, ascending in frequency."""
        out = tuple(r for r in self.records if r.method == method)
        if not out:
            raise ValueError(f"no records for method {method!r}; have {self.methods}")
        return tuple(sorted(out, key=lambda r: r.frequency))

    def max_deviation(
        self, method: str, f_min: float = 0.0, f_max: float = math.inf
    ) -> tuple[float, float]:
        """Largest |deviation| from the design response within [f_min, f_max] Hz.

        Parameters
        ----------
        method : str
            Observer.
        f_min, f_max : float
            Frequency range [Hz], inclusive.

        Returns
        -------
        (float, float)
            Largest ``|deviation_db|`` [dB] and largest ``|deviation_phase|`` [deg].
        """
        sel = [r for r in self.for_method(method) if f_min <= r.frequency <= f_max]
        if not sel:
            raise ValueError(f"no {method} record within [{f_min:g}, {f_max:g}] Hz")
        return (max(abs(r.deviation_db) for r in sel), max(abs(r.deviation_phase) for r in sel))

    def to_records(self) -> list[dict[str, Any]]:
        """Return one JSON-serialisable dictionary per case (study facts included)."""
        common = {
            "study": "bandwidth",
            "preset": self.preset,
            "lag_compensation": self.lag_compensation,
            "sine_amplitude": self.sine_amplitude,
            "cutoff": self.design.cutoff,
            "order": self.design.order,
        }
        return [{**common, **r.to_dict()} for r in self.records]


def bandwidth_study(
    preset: StageConfig | str = "ideal",
    frequencies: Sequence[float] | np.ndarray | None = None,
    *,
    stage: StageParameters | None = None,
    methods: Sequence[str] = BANDWIDTH_METHODS,
    sine_amplitude: float = 10.0,
    lag_compensation: bool | None = None,
    spindle_speed: float | None = None,
    design: EstimatorDesign = DEFAULT_DESIGN,
    seed: int = 0,
    progress: Callable[[float], None] | None = None,
) -> BandwidthResult:
    """Frequency response of the force estimate under a sinusoidal load (paper Fig. 4).

    Parameters
    ----------
    preset : StageConfig or str
        Simulator preset (default ``"ideal"``, the paper's Section 3 conditions).
    frequencies : sequence of float, optional
        Load frequencies [Hz]; default :func:`default_frequencies` (25, 10–1000 Hz).
    stage : StageParameters, optional
        What the observers know; default ``nominal_stage(preset)`` (the command line
        defaults to the identified stage, :func:`~cutforce.studies.common.identified_stage`).
    methods : sequence of str
        Observers to evaluate (``"thrust"``, ``"dob"``, ``"medob"``, ``"kalman"``).
    sine_amplitude : float
        Load amplitude [N] (paper: 10 N).
    lag_compensation : bool, optional
        Phase-lag compensation; default on iff the stage has lags (``stage.has_lags``).
    spindle_speed : float, optional
        [min⁻¹]. If given, the load acts during the constant feed of this speed's cutting
        trajectory, with friction compensated from idling runs (module docstring);
        otherwise the table is held still (paper Section 3).
    design : EstimatorDesign
        Observer LPF (``cutoff``, ``order``).
    seed : int
        Seed of the simulated runs (noise on presets that have it).
    progress : callable, optional
        Called with the completed fraction (0..1) after each frequency.

    Returns
    -------
    BandwidthResult
        One record per (method, frequency).
    """
    t_start = time.perf_counter()
    cfg = resolve_preset(preset)
    stage = resolve_stage(cfg, stage)
    freqs = default_frequencies() if frequencies is None else np.asarray(frequencies, float)
    if freqs.ndim != 1 or freqs.size == 0:
        raise ValueError("frequencies must be a non-empty 1-D sequence")
    nyquist = 0.5 / cfg.timing.sample_period
    if not np.all((freqs > 0) & (freqs < nyquist)):
        raise ValueError(f"frequencies must lie in (0, {nyquist:g}) Hz, got {freqs.tolist()}")
    if not sine_amplitude > 0:
        raise ValueError(f"sine_amplitude must be positive, got {sine_amplitude}")
    methods = tuple(methods)
    lag = stage.has_lags if lag_compensation is None else bool(lag_compensation)
    settings = EstimatorSettings.for_machine(catalog_machine(cfg), design=design)
    on_feed: dict[str, Any] = {}
    frictions: dict[str, FrictionMap | None] = dict.fromkeys(methods)
    if spindle_speed is not None:
        # one load duration for all frequencies, so that one set of idling runs covers them
        on_feed = {"spindle_speed": spindle_speed, "duration": max(0.3, 20.0 / freqs.min())}
        idle = [
            simulate(cfg, "idle", run=k, seed=seed * 1000 + k, **on_feed).without_truth()
            for k in range(1, IDLE_RUNS + 1)
        ]
        for m in methods:
            # with the settings of the estimate below (catalog encoders included)
            frictions[m] = build_friction_map(
                idle, stage, settings.with_method(m, lag), discard=DISCARD_RUNS
            )
    observers = {
        m: make_observer(
            m,
            stage,
            friction=frictions[m],
            sample_period=cfg.timing.sample_period,
            **settings.with_method(m, lag).observer_options(),
        )
        for m in methods
    }

    found: dict[str, list[BandwidthRecord]] = {m: [] for m in methods}
    for i, f in enumerate(freqs):
        f = float(f)
        trace = simulate(
            cfg,
            "sine-load",
            sine_frequency=f,
            sine_amplitude=sine_amplitude,
            seed=seed,
            run=IDLE_RUNS + 1,
            **on_feed,
        )
        if trace.force_measured is None:
            raise ValueError("the sine-load trace has no dynamometer force to compare with")
        t0, t1 = trace.meta.extra["load_window"]
        fit_start = t0 + SETTLE_FRACTION * (t1 - t0)
        cycles = math.floor((t1 - fit_start) * f)
        if cycles < 1:
            raise ValueError(f"load window too short for one period at {f:g} Hz")
        fit_end = fit_start + cycles / f
        sel_ref = (trace.time >= fit_start) & (trace.time < fit_end)
        applied = sine_phasor(trace.time[sel_ref], trace.force_measured[sel_ref], f)
        observed = trace.without_truth()
        for m, obs in observers.items():
            est = obs.estimate(observed)
            sel = (est.time >= fit_start) & (est.time < fit_end) & est.valid
            if sel.sum() < 0.9 * sel_ref.sum():
                raise ValueError(
                    f"{m} at {f:g} Hz: only {int(sel.sum())} valid samples in the fit span"
                )
            response = sine_phasor(est.time[sel], est.force[sel], f) / applied
            target = complex(obs.design_response(np.array([f]))[0])
            ratio = response / target
            found[m].append(
                BandwidthRecord(
                    method=m,
                    frequency=f,
                    amplitude_ratio=abs(response),
                    phase=_deg(response),
                    design_amplitude_ratio=abs(target),
                    design_phase=_deg(target),
                    deviation_db=_db(ratio),
                    deviation_phase=_deg(ratio),
                    applied_amplitude=abs(applied),
                    cycles=float(cycles),
                )
            )
        if progress is not None:
            progress((i + 1) / freqs.size)

    records = tuple(r for m in methods for r in sorted(found[m], key=lambda r: r.frequency))
    return BandwidthResult(
        preset=cfg.name,
        records=records,
        lag_compensation=lag,
        sine_amplitude=float(sine_amplitude),
        design=design,
        stage_source=stage.source,
        elapsed=time.perf_counter() - t_start,
        spindle_speed=spindle_speed,
    )
