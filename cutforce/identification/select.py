"""Model selection by validation on held-out frequency blocks, and honest uncertainties.

:func:`identify_stage` is what ``cutforce identify`` runs on a stage nobody here designed:

1. **Band.** The FRF over the band the sweep actually excites (where the current spectrum
   is within :data:`EXCITATION_DB` of its level; the coherence band of :func:`estimate_frf`
   is kept only as a warning), every bin weighted by its coherence as in :mod:`.fit`.
2. **Candidates.** Every chain the sweep can support: N = 2 … min(5, max(3, p + 1)) masses
   for the p antiresonance/resonance pairs that rise at least :data:`STRICT_RISE_DB`, or
   1 dB where the FRF is coherent (noise and notch ripples make small ones; at most the
   :data:`MAX_PAIRS` most prominent), the linear encoder on any element after the motor,
   the pairs the mechanics does not hold as higher-mode factors, a mode above the band when
   N − 1 > p; each with a first-order extra current lag and the catalog's ω_cc, and the two
   best also with a second-order extra lag, and with the current loop's ω_cc fitted.
3. **Validation.** Each candidate is fitted with every fourth block of
   :data:`HOLDOUT_BLOCK_BINS` bins held out (and every other bin of the rest, for speed);
   its validation error is the coherence- and
   log-frequency-weighted RMS of the complex log-ratio (model/measured) on the held-out
   bins. A fit whose table element (the one the linear encoder reads, with the workpiece)
   weighs less than :data:`MIN_TABLE_SHARE` of the rigid mass is rejected as unphysical.
   Among the models whose validation error is within :data:`EQUIVALENT_VALIDATION` of the
   lowest (the held-out bins cannot tell them apart), the one with the fewest higher-mode
   factors is chosen and refitted on every bin
   (a factor reproduces a chain's FRF exactly, so the FRF cannot prefer the chain; the
   observers need the modes as masses: a dual inertia with factors lumps the first modes
   into a wrong inertia split).
4. **Uncertainty** (:mod:`.uncertainty`). Per lumped quantity the observers use (J_r, M_t,
   M_t + J_r/R², the extra lag's low-frequency delay τ, T_a, T_b): the statistical σ of the
   chosen fit (Jacobian, :mod:`.result`), its covariance scaled by the residual's
   correlation length over frequency (a misfit that is smooth over many bins is model
   error, and carries fewer independent facts than bins), combined with the model-structure
   spread — the RMS deviation from the chosen value over every plausible candidate whose
   validation error is within :data:`EQUIVALENT_VALIDATION` of the best (the data cannot
   tell them apart), including the chosen model fitted without the held-out blocks, and
   over the chosen model refitted on the band without its top and without its bottom
   (held-out bands: what the fit leans on at either end). τ, T_a and T_b get a full
   covariance the same way, hence their correlation.

The lumping is :meth:`~cutforce.models.MultiMassChain.dual_inertia_split`: cut at the softest
spring between motor and table. τ is 1/ω_comp for a first-order lag and 2ζ/ω for a
second-order one: the delay both add at low frequency (what trades against dead time).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.ndimage
import scipy.signal

from cutforce.identification.features import Features, find_features
from cutforce.identification.fit import fit_frf, start_fit
from cutforce.identification.frf import (
    DEFAULT_COHERENCE_THRESHOLD,
    FRF,
    EncoderSkew,
    encoder_skew,
    estimate_frf,
)
from cutforce.identification.model import ModelSpec, chain_spec, dual_spec
from cutforce.identification.result import FitResult, build_result
from cutforce.identification.sweep_friction import SweepFriction, sweep_friction, without_friction
from cutforce.identification.uncertainty import (
    LAG,
    LUMPED,
    band_refits,
    lumped_values,
    statistical,
    structural,
)
from cutforce.machine import Machine
from cutforce.stage import StageParameters
from cutforce.trace import Trace

__all__ = [
    "EQUIVALENT_VALIDATION",
    "LUMPED",
    "UNDETERMINED_SPLIT",
    "Candidate",
    "Identification",
    "determined",
    "excited_band",
    "identify",
    "identify_stage",
    "lumped_values",
    "select_model",
    "significant_pairs",
    "within_skew",
]

#: Bins per held-out block and the period of held-out blocks (every fourth: 25 %).
HOLDOUT_BLOCK_BINS = 6
HOLDOUT_EVERY = 4
#: Candidates within this relative margin of the best validation error are equivalent: the
#: held-out bins cannot tell them apart (the relative standard error of a weighted RMS over
#: a few dozen independent bins is 10–15 %). They share the choice and the structure σ.
EQUIVALENT_VALIDATION = 0.25
#: Among the equivalent candidates with the fewest modes as factors, those within this
#: relative margin of the lowest validation error are one fit to the held-out bins (a
#: spare mass above the band, a second-order lag or a fitted current loop that moves the
#: error by 0.1 %): the one with the fewest parameters is taken.
PARSIMONY = 0.01
#: A chosen model whose T_b − T_a lies more than this many σ of the measured encoder skew
#: from it (:func:`~.frf.encoder_skew`) is refitted, every candidate holding the skew.
SKEW_TOLERANCE = 3.0
#: Total σ of J_r or M_t, relative to its value, above which the sweep has not determined how
#: the inertia divides between motor and table (:meth:`Identification.undetermined`).
UNDETERMINED_SPLIT = 0.5
#: Least mass of the table element relative to the rigid mass for a plausible fit.
MIN_TABLE_SHARE = 0.02
#: Least rise from antiresonance to resonance [dB] of a pair that sets the model order, and
#: the most such pairs counted (the most prominent).
STRICT_RISE_DB = 3.0
MAX_PAIRS = 3
#: Level below the excitation's 95th percentile [dB] where the excited band ends.
EXCITATION_DB = 45.0
_GAP_RATIO = 1.6
MAX_MASSES = 5
#: Model evaluations allowed per candidate fit (steps 3 and 4 each; the refit twice that).
#: With 30 most candidate fits stopped unconverged and the chosen model moved with rounding
#: (10⁻¹² on the sweep current changed it on 6 of 30 stage-family members; 2 with 150 and
#: :data:`PARSIMONY`).
CANDIDATE_NFEV = 150


def within_skew(skew: EncoderSkew, lumped: dict[str, float]) -> bool:
    """Whether lumped dead times put ``T_b − T_a`` within :data:`SKEW_TOLERANCE` σ of ``skew``.

    Parameters
    ----------
    skew : EncoderSkew
        The measured encoder skew (:func:`~.frf.encoder_skew`).
    lumped : dict of str to float
        With ``motor_dead_time`` and ``table_dead_time`` [s].

    Returns
    -------
    bool
    """
    offset = lumped["table_dead_time"] - lumped["motor_dead_time"] - skew.value
    return bool(abs(offset) <= SKEW_TOLERANCE * skew.sigma)


def determined(value: float, sigma: float, limit: float = UNDETERMINED_SPLIT) -> bool:
    """Whether ``sigma`` is at most ``limit`` times ``|value|`` (NaN: not determined).

    Parameters
    ----------
    value, sigma : float
        An identified value and its total one standard deviation.
    limit : float

    Returns
    -------
    bool
    """
    return bool(sigma <= limit * abs(value))


@dataclass(frozen=True)
class Candidate:
    """One model structure tried, fitted without the held-out blocks.

    Parameters
    ----------
    label : str
        ``spec.label()``.
    spec : ModelSpec
        The layout.
    validation_error, training_error : float
        Weighted RMS log-ratio residual on the held-out and on the fitted bins (NaN if
        the fit failed).
    plausible : bool
        Whether the fit succeeded and is physical (module docstring).
    lumped : dict of str to float
        :func:`lumped_values` of the fit.
    note : str
        Why it is implausible, or the fit's error.
    fit : FitResult or None
        The fit on the training bins.
    """

    label: str
    spec: ModelSpec
    validation_error: float
    training_error: float
    plausible: bool
    lumped: dict[str, float]
    note: str = ""
    fit: FitResult | None = field(default=None, repr=False, compare=False)
    features: Features | None = field(default=None, repr=False, compare=False)


@dataclass(frozen=True)
class Identification:
    """The chosen model, the candidates it was chosen from, and total uncertainties.

    Parameters
    ----------
    fit : FitResult
        The chosen model fitted on every bin.
    candidates : tuple of Candidate
        Every structure tried, in the order tried.
    chosen : int
        Index of the chosen one in ``candidates``.
    reason : str
        Why it was chosen.
    lumped : dict of str to float
        :func:`lumped_values` of ``fit``.
    statistical, structural, uncertainties : dict of str to float
        One standard deviation of each lumped quantity: from the fit's Jacobian, from the
        spread over equivalent models, and both combined (root sum of squares).
    lag_covariance : ndarray, shape (3, 3)
        Total covariance of (τ, T_a, T_b) [s²].
    equivalent : tuple of int
        Candidates within :data:`EQUIVALENT_VALIDATION` of the best.
    frf : FRF
        The FRF over the excited band (``frf.band``).
    coherent_band : tuple of float
        The band where both coherences reach the threshold (:func:`~.frf.usable_band`).
    friction : SweepFriction or None
        The sweep's friction taken out before the final fit (None: not compensated).
    """

    fit: FitResult
    candidates: tuple[Candidate, ...]
    chosen: int
    reason: str
    lumped: dict[str, float]
    statistical: dict[str, float]
    structural: dict[str, float]
    uncertainties: dict[str, float]
    lag_covariance: np.ndarray
    equivalent: tuple[int, ...]
    frf: FRF = field(repr=False)
    coherent_band: tuple[float, float] = (0.0, 0.0)
    friction: SweepFriction | None = field(default=None, repr=False)

    def correlation(self, a: str, b: str) -> float:
        """Correlation of two of τ (``lag_time_constant``), T_a, T_b (NaN if undefined)."""
        i, j = LAG.index(a), LAG.index(b)
        c = self.lag_covariance
        den = math.sqrt(c[i, i] * c[j, j])
        return float(c[i, j] / den) if den > 0 else math.nan

    def undetermined(self, limit: float = UNDETERMINED_SPLIT) -> tuple[str, ...]:
        """Names of J_r and M_t whose total σ exceeds ``limit`` times their value.

        Either one means the sweep did not determine the inertia split: the chain a
        model-based observer (Kalman) runs on is then a guess, while MEDOB needs only the
        force-free calibration (the study's Kalman cases fall back to it).
        """
        return tuple(name for name in ("motor_inertia", "table_mass")
                     if not determined(self.lumped[name], self.uncertainties[name], limit))

    def undetermined_lag(self, limit: float = UNDETERMINED_SPLIT) -> bool:
        """Whether the extra lag τ's total σ exceeds ``limit`` times τ and one sample period.

        The Kalman observer runs on the identified current response; with τ that uncertain
        its timing is a guess, while MEDOB's timing is calibrated on the force-free sweep
        (the study's Kalman cases fall back to it). A σ under one sample period does not
        matter, however small τ is.
        """
        tau, sigma = self.lumped["lag_time_constant"], self.uncertainties["lag_time_constant"]
        return not determined(tau, sigma, limit) and sigma > self.frf.sample_period

    def to_stage(self, source: str = "") -> StageParameters:
        """Stage parameters of the chosen model (:meth:`FitResult.to_stage`)."""
        return self.fit.to_stage(source or f"identified from a sweep ({self.fit.spec.label()})")


def _excitation(trace: Trace, frf: FRF) -> np.ndarray:
    """PSD of the current command on the FRF's frequency grid (same segments)."""
    _, psd = scipy.signal.welch(trace.current - np.mean(trace.current),
                                fs=1.0 / trace.sample_period, nperseg=frf.segment_length)
    return psd[1 : 1 + frf.frequency.size]


def excited_band(trace: Trace, frf: FRF) -> tuple[float, float]:
    """Return the band the sweep excites [Hz].

    The widest run (on a log-frequency scale) of bins where the current command's PSD is
    within :data:`EXCITATION_DB` of its 95th percentile: a swept sine's spectrum falls by
    far more than that outside its range. Runs closer than a factor 1.6 in frequency
    count as one (a notch filter in the current path inside the sweep). The upper end is
    capped like the FRF's usable band (a tenth of the sample rate).
    """
    f = frf.frequency
    cap = f <= 0.1 / frf.sample_period
    psd = _excitation(trace, frf)
    level = np.percentile(psd[cap], 95)
    good = cap & (psd >= level * 10.0 ** (-EXCITATION_DB / 10.0))
    edges = np.flatnonzero(np.diff(np.r_[0, good.astype(np.int8), 0]))
    runs: list[list[int]] = []
    for lo, hi in zip(edges[::2], edges[1::2] - 1, strict=True):
        if runs and f[lo] / f[runs[-1][1]] < _GAP_RATIO:  # a notch inside the sweep
            runs[-1][1] = hi
        else:
            runs.append([lo, hi])
    if not runs:
        return frf.band
    lo, hi = max(runs, key=lambda r: math.log(f[r[1]] / f[r[0]]) if r[1] > r[0] else -1.0)
    if hi - lo < 16:
        return frf.band
    return float(f[lo]), float(f[hi])


def _holdout(frf: FRF) -> np.ndarray:
    """Mask of the held-out bins: every HOLDOUT_EVERY-th block of HOLDOUT_BLOCK_BINS bins."""
    k = np.arange(frf.frequency.size)
    return (k // HOLDOUT_BLOCK_BINS) % HOLDOUT_EVERY == HOLDOUT_EVERY // 2


def _training(frf: FRF, hold: np.ndarray) -> FRF:
    """Return the FRF without the held-out bins, every other remaining bin (for speed).

    The band's bins stay 2.4 Hz apart at the default resolution: enough to rank the
    structures; the chosen one is refitted on every bin.
    """
    k = np.arange(frf.frequency.size)
    keep = ~hold & (k % 2 == 0)
    return dataclasses.replace(
        frf, frequency=frf.frequency[keep], table=frf.table[keep], motor=frf.motor[keep],
        table_coherence=frf.table_coherence[keep], motor_coherence=frf.motor_coherence[keep],
    )


def _weighted_error(spec: ModelSpec, vector: np.ndarray, frf: FRF, mask: np.ndarray,
                    omega_cc: float) -> float:
    """Weighted RMS complex log-ratio (model/measured) over ``mask`` in the band."""
    from cutforce.identification.fit import _weights  # the fit's own weighting

    sel = frf.in_band & mask
    f = frf.frequency[sel]
    mt, mm = spec.measured_response(vector, f, frf.sample_period, omega_cc)
    wt = _weights(frf.table_coherence[sel], f, "log")
    wm = _weights(frf.motor_coherence[sel], f, "log")
    et = np.abs(np.log(mt / frf.table[sel])) ** 2
    em = np.abs(np.log(mm / frf.motor[sel])) ** 2
    total = float(np.sum(wt**2) + np.sum(wm**2))
    return math.sqrt(float(np.sum(wt**2 * et) + np.sum(wm**2 * em)) / total)


def significant_pairs(features: Features, frf: FRF) -> np.ndarray:
    """Return the mask of the pairs that set the model order.

    A pair counts if it rises :data:`STRICT_RISE_DB`, or at least the features' own
    1 dB where the coherence (5-bin median) reaches the FRF's threshold at its dip and its
    peak: small modes of a clean FRF are real, small ripples of a noisy one (a notch in the
    sweep's current) are not. At most :data:`MAX_PAIRS` count, the most prominent.
    """
    from cutforce.identification.features import MIN_RISE_DB

    smooth = scipy.ndimage.median_filter(frf.coherence, size=5, mode="nearest")

    def coherent(f: np.ndarray) -> np.ndarray:
        return np.interp(f, frf.frequency, smooth) >= frf.coherence_threshold

    rises = features.rises
    clean = coherent(features.antiresonances) & coherent(features.resonances)
    keep = (rises >= STRICT_RISE_DB) | ((rises >= MIN_RISE_DB) & clean)
    if np.count_nonzero(keep) > MAX_PAIRS:
        keep &= rises >= np.sort(rises[keep])[-MAX_PAIRS]
    return keep


def _candidate_features(features: Features, keep: np.ndarray, n_masses: int,
                        f_top: float) -> Features:
    """Features holding the pairs in ``keep``, plus modes above the band for spare masses."""
    anti, res = features.antiresonances[keep], features.resonances[keep]
    rises = features.rises[keep]
    for k in range(n_masses - 1 - anti.size):  # a mode above the band per spare mass
        anti = np.r_[anti, f_top * (1.15 + 0.3 * k)]
        res = np.r_[res, f_top * (1.3 + 0.3 * k)]
        rises = np.r_[rises, 0.0]
    return Features(features.rigid_mass, anti, res, rises, n_masses - 1, features.table_dips)


def _structures(n_pairs: int) -> list[tuple[int, int]]:
    """(masses, table index) of the candidates for ``n_pairs`` strict pairs."""
    out = [(2, 1)]
    for n in range(3, min(MAX_MASSES, max(3, n_pairs + 1)) + 1):
        out += [(n, ti) for ti in range(1, n)]
    return out


def _plausibility(spec: ModelSpec, vector: np.ndarray) -> str:
    """Empty if the fit is physical, else the reason."""
    masses = spec.mechanics(vector)["masses"]
    share = float(masses[spec.table_index] / np.sum(masses))
    if share < MIN_TABLE_SHARE:
        return f"table element holds {100 * share:.2g} % of the rigid mass"
    return ""


def _try(frf: FRF, machine: Machine, spec: ModelSpec, features: Features,
         hold: np.ndarray, lead: float) -> Candidate:
    train = _training(frf, hold)
    try:
        problem, p = start_fit(train, machine, spec, features, max_nfev=CANDIDATE_NFEV,
                               lag_grid=True)
        p, res = problem.solve(p, np.ones(spec.size, dtype=bool), CANDIDATE_NFEV)
        fit = build_result(problem, p, res, features, train, machine)
    except (ValueError, np.linalg.LinAlgError) as exc:
        nan = dict.fromkeys(LUMPED, math.nan)
        return Candidate(spec.label(), spec, math.nan, math.nan, False, nan, str(exc))
    lumped = lumped_values(spec, p, lead, machine.omega_cc)
    note = _plausibility(spec, p)
    if not all(math.isfinite(v) for v in lumped.values()):
        note = note or "non-finite lumped values"
    return Candidate(
        spec.label(), spec,
        _weighted_error(spec, p, frf, hold, machine.omega_cc),
        _weighted_error(spec, p, frf, ~hold, machine.omega_cc),
        not note, lumped, note, fit, features,
    )


def _refit(frf: FRF, machine: Machine, candidate: Candidate) -> FitResult:
    """Refit the candidate on every bin, started from its training fit."""
    from cutforce.identification.fit import _problem  # the fit's own problem setup

    assert candidate.fit is not None
    assert candidate.features is not None
    p0 = candidate.fit.vector
    problem = _problem(frf, machine, candidate.spec, p0, "log")
    p, res = problem.solve(p0, np.ones(candidate.spec.size, dtype=bool), 2 * CANDIDATE_NFEV)
    return build_result(problem, p, res, candidate.features, frf, machine)


def _spec(n_masses: int, table_index: int, n_extra: int, lag_order: int,
          free_current_loop: bool = False) -> ModelSpec:
    if n_masses == 2:
        return dual_spec(n_extra, lag_order, free_current_loop)
    return chain_spec(n_masses, table_index, n_extra, lag_order, free_current_loop)


def select_model(
    frf: FRF,
    machine: Machine,
    *,
    coherent_band: tuple[float, float] | None = None,
    quick: bool = False,
) -> Identification:
    """Fit every candidate structure, choose by validation error, combine uncertainties.

    Parameters
    ----------
    frf : FRF
        Measured responses; ``frf.band`` is the band to fit (e.g. :func:`excited_band`);
        ``frf.skew``, when set, is the encoder skew to judge the fits by (else it is
        measured on ``frf``).
    machine : Machine
        Catalog values.
    coherent_band : (float, float), optional
        The coherence band, recorded for the verdict (default ``frf.band``).
    quick : bool
        Only the three simplest structures, first-order lag (a first look: the timing
        and the rigid-body band of the friction estimate).

    Returns
    -------
    Identification
        Its ``frf.skew`` is the measured encoder skew (:func:`~.frf.encoder_skew`). When
        the model chosen with free dead times puts ``T_b − T_a`` more than
        :data:`SKEW_TOLERANCE` σ from it, every candidate is fitted again holding it
        (``frf.skew.held``), and its σ adds to T_b's; not with ``quick``.

    Raises
    ------
    ValueError
        If the band shows no antiresonance/resonance pair or no candidate is plausible.
    """
    features = find_features(frf, machine.omega_cc, n_pairs=1)
    skew = frf.skew
    if skew is None:
        skew = encoder_skew(frf, float(features.antiresonances[0]))
    if skew is None:
        return _select(frf, machine, features, coherent_band, quick)
    skew = dataclasses.replace(skew, held=False, free=math.nan)
    ident = _select(dataclasses.replace(frf, skew=skew), machine, features, coherent_band, quick)
    free = ident.lumped["table_dead_time"] - ident.lumped["motor_dead_time"]
    skew = dataclasses.replace(skew, free=free)
    if quick or within_skew(skew, ident.lumped):
        # (the quick look only times the sweep's friction estimate: holding the skew there
        # moved the friction taken out, and with it the final model, on 12 of 30 members
        # of the stage family whose final fits agree with the measured skew)
        return dataclasses.replace(ident, frf=dataclasses.replace(ident.frf, skew=skew))
    # the chosen model's timing contradicts the model-free measurement: it buys back a
    # misfit of the mechanics; every candidate again, holding the measured skew
    held = dataclasses.replace(frf, skew=dataclasses.replace(skew, held=True))
    return _select(held, machine, features, coherent_band, quick)


def _select(frf: FRF, machine: Machine, features: Features,
            coherent_band: tuple[float, float] | None, quick: bool) -> Identification:
    """:func:`select_model` for ``frf`` as it is (its skew held or not)."""
    lead = machine.screw_lead
    strict = significant_pairs(features, frf)
    n_pairs = int(np.count_nonzero(strict))
    if n_pairs == 0:
        raise ValueError(
            f"no antiresonance/resonance pair of R·α_m/F_m rises {STRICT_RISE_DB:g} dB in the"
            f" band {frf.band[0]:.4g}–{frf.band[1]:.4g} Hz: the sweep shows no mode to fit"
        )
    hold = _holdout(frf)
    candidates: list[Candidate] = []
    structures = _structures(n_pairs)
    if quick:
        structures = structures[:3]
    for n_masses, table_index in structures:
        feats = _candidate_features(features, strict, n_masses, frf.band[1])
        spec = _spec(n_masses, table_index, feats.n_extra, 1)
        candidates.append(_try(frf, machine, spec, feats, hold, lead))
    ranked = sorted((c.validation_error, i) for i, c in enumerate(candidates) if c.plausible)
    for _, i in ranked[: 0 if quick else 2]:  # the best two with the other lag models
        s = candidates[i].spec
        feats = _candidate_features(features, strict, s.n_masses, frf.band[1])
        for order, free in ((2, False), (1, True)):
            spec = _spec(s.n_masses, s.table_index, feats.n_extra, order, free)
            candidates.append(_try(frf, machine, spec, feats, hold, lead))
    ranked = sorted((c.validation_error, i) for i, c in enumerate(candidates) if c.plausible)
    if not ranked:
        notes = "; ".join(f"{c.label}: {c.note}" for c in candidates)
        raise ValueError(f"no plausible model fits the sweep ({notes})")
    best_error = ranked[0][0]
    # FRF-equivalent models (a higher-mode factor is exact for a chain's FRF): among those
    # as good as the best, the one that holds the modes as masses
    tied = [(candidates[i].spec.n_extra, e, i) for e, i in ranked
            if e <= (1.0 + EQUIVALENT_VALIDATION) * best_error]
    fewest, pool_error, _ = min(tied)
    _, chosen_error, chosen = min(
        (candidates[i].spec.size, e, i) for n, e, i in tied
        if n == fewest and e <= (1.0 + PARSIMONY) * pool_error
    )
    best = candidates[chosen]
    assert best.fit is not None
    fit = best.fit if quick else _refit(frf, machine, best)
    reason = (f"validation error {chosen_error:.4g} on held-out bins, the lowest of"
              f" {len(ranked)} plausible candidates")
    lowest = candidates[ranked[0][1]]
    if chosen != ranked[0][1] and best.spec.n_extra < lowest.spec.n_extra:
        reason = (f"validation error {chosen_error:.4g} on held-out bins, within"
                  f" {100 * EQUIVALENT_VALIDATION:.0f} % of the lowest ({best_error:.4g},"
                  f" {lowest.label}) and with fewer modes as factors")
    elif chosen != ranked[0][1]:
        reason = (f"validation error {chosen_error:.4g} on held-out bins, within"
                  f" {100 * PARSIMONY:.0f} % of the lowest ({best_error:.4g}, {lowest.label})"
                  f" and with fewer parameters ({best.spec.size} against {lowest.spec.size})")
    elif len(ranked) > 1:
        reason += f" (next: {candidates[ranked[1][1]].label}, {ranked[1][0]:.4g})"
    equivalent = tuple(i for e, i in ranked if e <= (1.0 + EQUIVALENT_VALIDATION) * best_error)
    lumped = lumped_values(fit.spec, fit.vector, lead, machine.omega_cc)  # type: ignore[arg-type]
    stat, lag_cov = statistical(fit, lead, machine.omega_cc)
    alternatives = [candidates[i].lumped for i in equivalent]
    if not quick:
        alternatives += band_refits(frf, machine, fit, CANDIDATE_NFEV)
    struct, dev_cov = structural(lumped, alternatives)
    if frf.skew is not None and frf.skew.held:  # T_b = T_a + skew: its σ adds to T_b
        stat = {**stat, "table_dead_time": math.hypot(stat["table_dead_time"], frf.skew.sigma)}
        lag_cov = lag_cov.copy()
        lag_cov[-1, -1] += frf.skew.sigma**2
    total = {k: math.hypot(stat[k], struct[k]) for k in LUMPED}
    return Identification(
        fit=dataclasses.replace(fit, selection="validation"), candidates=tuple(candidates),
        chosen=chosen, reason=reason, lumped=lumped,
        statistical=stat, structural=struct, uncertainties=total,
        lag_covariance=lag_cov + dev_cov, equivalent=equivalent, frf=frf,
        coherent_band=frf.band if coherent_band is None else coherent_band,
    )


def identify_stage(
    trace: Trace,
    machine: Machine,
    *,
    coherence_threshold: float = DEFAULT_COHERENCE_THRESHOLD,
    segment_length: int | None = None,
    friction_compensation: bool = True,
    sweep_band: tuple[float, float] | None = None,
) -> Identification:
    """Identify a stage from a sweep with model selection and total uncertainties.

    Parameters
    ----------
    trace : Trace
        The sweep (position loop open); ``force_true`` is never read.
    machine : Machine
        Catalog values.
    coherence_threshold, segment_length
        See :func:`~.frf.estimate_frf` (the coherence band is reported, the fit covers
        the excited band, :func:`excited_band`).
    friction_compensation : bool
        Identify twice: the first model gives the timing and the rigid-body band in which
        the sweep's Coulomb friction is estimated (:mod:`.sweep_friction`); the second
        identification runs on the sweep with that friction taken out of the current.
    sweep_band : (float, float), optional
        The frequency range the sweep was commanded over [Hz]; default the trace's
        ``meta.extra`` ``f_start``/``f_stop`` when it records them, else
        :func:`excited_band`. The fit never goes beyond the excited band.

    Returns
    -------
    Identification
    """
    frf = estimate_frf(trace, machine, segment_length=segment_length,
                       coherence_threshold=coherence_threshold)
    band = excited_band(trace, frf)
    extra = trace.meta.extra or {}
    if sweep_band is None and "f_start" in extra and "f_stop" in extra:
        sweep_band = (float(extra["f_start"]), float(extra["f_stop"]))
    if sweep_band is not None:
        band = (max(band[0], sweep_band[0]), min(band[1], sweep_band[1]))
    if not friction_compensation:
        return select_model(dataclasses.replace(frf, band=band), machine,
                            coherent_band=frf.band)
    first = select_model(dataclasses.replace(frf, band=band), machine, coherent_band=frf.band,
                         quick=True)
    features = find_features(first.frf, machine.omega_cc)
    anti = features.antiresonances[significant_pairs(features, first.frf)]
    rigid = (band[0], 0.4 * float(anti[0]))  # select_model found at least one pair
    stage = first.to_stage()
    friction = sweep_friction(trace, stage, rigid)
    clean = without_friction(trace, stage, friction, band[1] * 1.2)
    frf = estimate_frf(clean, machine, segment_length=segment_length,
                       coherence_threshold=coherence_threshold)
    # the skew as measured on the sweep itself: taking the friction out of the current
    # changes the low-band ratio of the two responses, which the skew is read from
    second = select_model(dataclasses.replace(frf, band=band, skew=first.frf.skew), machine,
                          coherent_band=frf.band)
    return dataclasses.replace(second, friction=friction)


def identify(
    trace: Trace,
    machine: Machine,
    *,
    model: str = "dual",
    n_masses: int | None = None,
    table_index: int = 1,
    segment_length: int | None = None,
    coherence_threshold: float = DEFAULT_COHERENCE_THRESHOLD,
    frequency_weighting: str = "log",
) -> FitResult:
    """Identify the stage from a swept-sine trace.

    With ``model="auto"`` the model is chosen by held-out validation
    (:func:`identify_stage`, what ``cutforce identify`` runs; its :class:`Identification`
    adds the verdict and the total uncertainties); otherwise the given model is fitted
    (:func:`~.frf.estimate_frf`, then :func:`~.fit.fit_frf`).

    Parameters
    ----------
    trace : Trace
        The sweep (position loop open, paper Section 5.2). ``force_true`` is never read.
    machine : Machine
        Catalog values.
    model : {"dual", "chain", "auto"}
        Model family; ``auto``: chosen by validation.
    n_masses, table_index, frequency_weighting
        See :func:`~.fit.fit_frf` (``auto`` chooses them itself).
    segment_length, coherence_threshold
        See :func:`~.frf.estimate_frf`.

    Returns
    -------
    FitResult
    """
    if model == "auto":
        if n_masses is not None:
            raise ValueError("model='auto' chooses the number of masses itself; give"
                             " model='chain' with n_masses instead")  # fmt: skip
        return identify_stage(trace, machine, segment_length=segment_length,
                              coherence_threshold=coherence_threshold).fit  # fmt: skip
    frf = estimate_frf(
        trace, machine, segment_length=segment_length, coherence_threshold=coherence_threshold
    )
    return fit_frf(
        frf, machine, model=model, n_masses=n_masses, table_index=table_index,
        frequency_weighting=frequency_weighting,
    )
