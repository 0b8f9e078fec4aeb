"""What an identification can and cannot vouch for: the verdict ``cutforce identify`` prints.

:func:`verdict` reads an :class:`~cutforce.identification.select.Identification` and
reports

* the residual per octave band of the chosen model (:class:`~.result.ResidualBand`);
* the model chosen and why, with every candidate's validation error, and the measured
  encoder skew ``T_b − T_a`` against the free fit's;
* warnings, each with a code a program can test:

  ``unexplained-mode``
      a pair of the measured FRF that no fitted mode (mechanics or higher-mode factor)
      matches within :data:`MODE_MATCH`, or an octave whose misfit exceeds
      :data:`MISFIT_DB` / :data:`MISFIT_DEG` (a mode the model does not describe);
  ``chain-misses-modes``
      the model leaves modes of the band to higher-mode factors: the chain the Kalman
      observer uses lacks them (it should fall back to MEDOB's quality);
  ``low-coherence``
      parts of the excited band where the coherence stays below the threshold;
  ``lag-dead-time``
      the extra lag and a dead time are correlated beyond :data:`MAX_LAG_CORRELATION` and
      the dead time is uncertain by more than half a sample: the sweep cannot separate them
      (the estimate's timing is uncertain by that σ);
  ``ambiguous-model``
      equivalent models (similar validation error) disagree on J_r or M_t by more than
      :data:`AMBIGUOUS_SPREAD` (the structure uncertainty is in the σ);
  ``undetermined-split``
      J_r or M_t uncertain by more than :data:`~.select.UNDETERMINED_SPLIT` of its value:
      the sweep does not tell how the inertia divides between motor and table, so the
      Kalman observer's chain is a guess (use MEDOB);
  ``undetermined-lag``
      the extra lag τ uncertain by more than :data:`~.select.UNDETERMINED_SPLIT` of its
      value and by more than a sample period: the Kalman observer builds its model on it
      (on the stage family MEDOB did better in such cases);
  ``tooth-pass-resonance``
      a resonance within :data:`TOOTH_PASS_MARGIN` of the expected tooth-pass range
      (when one is given): cutting there excites the stage, and MEDOB's error grows with
      every mode its two inertias do not hold;
  ``unmeasured-skew``
      too few bins below the first antiresonance to measure the encoder skew
      (:func:`~.frf.encoder_skew`): the fits chose both dead times freely;
  ``workpiece-site``
      the chain holds masses beyond the element the linear encoder reads (a table top, a
      fixture) and the user did not say where the workpiece is clamped
      (``cutforce identify --workpiece``): neither the sweep nor a cut can tell, and the
      Kalman observer, which puts the load on one element, takes the table
      (:meth:`~cutforce.models.MultiMassChain.with_workpiece`).

The report also states the measured skew, what the free fit made of it, and whether the
fits hold it (:func:`~.select.select_model`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.ndimage

from cutforce.identification.result import ResidualBand
from cutforce.identification.select import Identification, significant_pairs

__all__ = [
    "AMBIGUOUS_SPREAD",
    "KALMAN_DOUBTS",
    "KALMAN_GUESS",
    "MAX_LAG_CORRELATION",
    "MISFIT_DB",
    "MISFIT_DEG",
    "MODE_MATCH",
    "TOOTH_PASS_MARGIN",
    "Verdict",
    "VerdictWarning",
    "verdict",
]

#: Warnings after which the Kalman observer's model is a guess, whatever the force-free
#: outputs say (the robustness study's Kalman cases fall back to MEDOB there).
KALMAN_GUESS = ("undetermined-split", "undetermined-lag")
#: ... and those the commands repeat when ``--method kalman`` is chosen: also a chain that
#: leaves modes of the band to higher-mode factors, or masses beyond the table with the
#: workpiece's place unstated.
KALMAN_DOUBTS = (*KALMAN_GUESS, "chain-misses-modes", "workpiece-site")

#: Relative distance within which a fitted resonance explains a measured one.
MODE_MATCH = 0.05
#: Octave misfit above which a band is flagged [dB RMS] and [deg RMS].
MISFIT_DB = 1.5
MISFIT_DEG = 10.0
#: |correlation| of τ with a dead time above which the two are poorly separated.
MAX_LAG_CORRELATION = 0.9
#: Relative spread of J_r or M_t over equivalent models that makes the choice ambiguous.
AMBIGUOUS_SPREAD = 0.05
#: A resonance within this factor of the tooth-pass range is near it.
TOOTH_PASS_MARGIN = 1.25


@dataclass(frozen=True)
class VerdictWarning:
    """One warning of a verdict: a stable ``code`` and a sentence for the user."""

    code: str
    message: str


@dataclass(frozen=True)
class Verdict:
    """The verdict on one identification.

    Parameters
    ----------
    model : str
        The chosen model's label.
    reason : str
        Why it was chosen.
    candidates : tuple of (str, float, bool)
        Label, validation error and plausibility of every candidate.
    bands : tuple of ResidualBand
        Misfit per octave of the band, then over the whole band.
    warnings : tuple of VerdictWarning
        See the module docstring.
    chain_complete : bool
        False when the chain leaves modes of the band to higher-mode factors.
    skew : str
        The line on the measured encoder skew (:func:`~.frf.encoder_skew`): its value, the
        free fit's and whether the fits hold it; empty where it was not measured.
    """

    model: str
    reason: str
    candidates: tuple[tuple[str, float, bool], ...]
    bands: tuple[ResidualBand, ...]
    warnings: tuple[VerdictWarning, ...] = field(default_factory=tuple)
    chain_complete: bool = True
    skew: str = ""

    def codes(self) -> tuple[str, ...]:
        """Return the warnings' codes."""
        return tuple(w.code for w in self.warnings)

    def lines(self) -> list[str]:
        """Plain-text report: model and reason, candidates, residual per band, warnings."""
        out = [f"model: {self.model} — {self.reason}"]
        if self.skew:
            out.append(self.skew)
        for label, error, plausible in self.candidates:
            mark = "" if plausible else "  (implausible)"
            out.append(f"  candidate {label}: validation error {error:.4g}{mark}")
        out.append("residual per octave (table dB/deg, motor dB/deg):")
        for k, b in enumerate(self.bands):
            where = "all" if k == len(self.bands) - 1 else f"{b.f_low:.4g}–{b.f_high:.4g} Hz"
            out.append(f"  {where}: {b.table_db:.2f}/{b.table_deg:.1f}  "
                       f"{b.motor_db:.2f}/{b.motor_deg:.1f}")
        out += [f"warning [{w.code}]: {w.message}" for w in self.warnings]
        return out


def _unexplained(ident: Identification) -> list[VerdictWarning]:
    from cutforce.identification.features import find_features

    fit = ident.fit
    features = find_features(ident.frf, fit.machine.omega_cc)
    out = []
    for r in features.resonances[significant_pairs(features, ident.frf)]:
        if not np.any(np.abs(fit.resonances / r - 1.0) <= MODE_MATCH):
            out.append(VerdictWarning("unexplained-mode",
                               f"the FRF shows a resonance at {r:.4g} Hz that no fitted mode"
                               " explains"))
    for b in fit.bands[:-1]:
        worst_db, worst_deg = max(b.table_db, b.motor_db), max(b.table_deg, b.motor_deg)
        if worst_db > MISFIT_DB or worst_deg > MISFIT_DEG:
            out.append(VerdictWarning("unexplained-mode",
                               f"misfit {worst_db:.2g} dB / {worst_deg:.2g}° RMS in"
                               f" {b.f_low:.4g}–{b.f_high:.4g} Hz: the model misses something"
                               " there (a mode, friction, noise)"))
    return out


def _coherence(ident: Identification) -> list[VerdictWarning]:
    frf = ident.frf
    sel = frf.in_band
    smooth = scipy.ndimage.median_filter(frf.coherence, size=5, mode="nearest")
    low = sel & (smooth < frf.coherence_threshold)
    if not low.any():
        return []
    f = frf.frequency
    edges = np.flatnonzero(np.diff(np.r_[0, low.astype(np.int8), 0]))
    spans = [f"{f[a]:.4g}–{f[b - 1]:.4g} Hz" for a, b in zip(edges[::2], edges[1::2],
                                                               strict=True) if b - a >= 3]
    share = np.count_nonzero(low) / np.count_nonzero(sel)
    if not spans:
        return []
    return [VerdictWarning("low-coherence",
                    f"coherence below {frf.coherence_threshold:g} on {100 * share:.0f} % of the"
                    f" band ({', '.join(spans[:6])}{', …' if len(spans) > 6 else ''}): those"
                    " bins weigh little; more excitation or a longer sweep would help")]


def verdict(
    ident: Identification, tooth_pass_range: tuple[float, float] | None = None,
    workpiece: str | None = None,
) -> Verdict:  # fmt: skip
    """Judge an identification (module docstring).

    Parameters
    ----------
    ident : Identification
        From :func:`~cutforce.identification.select.identify_stage`.
    tooth_pass_range : (float, float), optional
        Expected tooth-pass frequencies [Hz] (spindle speed × flutes / 60 over the speeds
        the machine will cut at).
    workpiece : {"table", "outermost"}, optional
        Where the user said the workpiece is clamped; None: unstated.

    Returns
    -------
    Verdict
    """
    spec = ident.fit.spec
    warnings = _unexplained(ident)
    chain_complete = spec is None or spec.n_extra == 0
    if not chain_complete:
        warnings.append(VerdictWarning(
            "chain-misses-modes",
            f"{spec.n_extra} mode(s) of the band are higher-mode factors, not masses: the chain"
            " the Kalman observer uses lacks them (use MEDOB's quality where it matters)"))
    beyond = ident.fit.n_masses - 1 - ident.fit.table_index if ident.fit.model == "chain" else 0
    if beyond > 0 and workpiece is None and spec is not None:
        outer = ident.fit.to_chain()
        mass, spring = outer.elements[-1].inertia, outer.equivalent_stiffnesses()[-1]
        ring = math.sqrt(spring / mass) / math.tau
        warnings.append(VerdictWarning(
            "workpiece-site",
            f"the chain holds {beyond} mass(es) beyond the linear encoder's element, the"
            f" outermost {mass:.3g} kg on {spring:.3g} N/m ({ring:.0f} Hz on a"
            " fixed table); neither the sweep nor a cut tells whether the cutting force"
            " acts there: the Kalman observer puts it on the table element (cutforce identify"
            " --workpiece outermost if the workpiece is clamped on that structure, --workpiece"
            " table to confirm)"))
    warnings += _coherence(ident)
    skew = ident.frf.skew
    if skew is None:
        warnings.append(VerdictWarning(
            "unmeasured-skew",
            "too few bins below the first antiresonance to measure the linear encoder's delay"
            " behind the motor encoder: the fit chose both dead times freely"))
    for name, label in (("motor_dead_time", "T_a"), ("table_dead_time", "T_b")):
        rho = ident.correlation("lag_time_constant", name)
        sigma = ident.uncertainties[name] * 1e6
        if (math.isfinite(rho) and abs(rho) > MAX_LAG_CORRELATION
                and ident.uncertainties[name] > 0.5 * ident.frf.sample_period):
            warnings.append(VerdictWarning(
                "lag-dead-time",
                f"extra lag and {label} correlate ({rho:+.2f}): the sweep barely separates them;"
                f" {label} = {ident.lumped[name] * 1e6:.0f} ± {sigma:.0f} µs"))
    for name in ("motor_inertia", "table_mass"):
        value, spread = ident.lumped[name], ident.structural[name]
        if value > 0 and spread > AMBIGUOUS_SPREAD * value:
            warnings.append(VerdictWarning(
                "ambiguous-model",
                f"equivalent models disagree on {name} by ±{100 * spread / value:.0f} %"
                " (included in its uncertainty)"))
    for name in ident.undetermined():
        warnings.append(VerdictWarning(
            "undetermined-split",
            f"{name} = {ident.lumped[name]:.4g} ± {ident.uncertainties[name]:.2g}: the sweep does"
            " not determine how the inertia divides between motor and table (the Kalman"
            " observer's chain is a guess there; use MEDOB)"))
    if ident.undetermined_lag():
        warnings.append(VerdictWarning(
            "undetermined-lag",
            f"extra lag τ = {ident.lumped['lag_time_constant'] * 1e6:.0f} ±"
            f" {ident.uncertainties['lag_time_constant'] * 1e6:.0f} µs: the sweep does not"
            " determine the current loop's extra lag, on which the Kalman observer builds its"
            " model (on the stage family MEDOB did better in such cases, docs/calibration.md)"))
    if tooth_pass_range is not None:
        lo, hi = tooth_pass_range
        near = [r for r in ident.fit.resonances
                if lo / TOOTH_PASS_MARGIN <= r <= hi * TOOTH_PASS_MARGIN]
        if near:
            warnings.append(VerdictWarning(
                "tooth-pass-resonance",
                f"resonance(s) at {', '.join(f'{r:.4g}' for r in near)} Hz near the tooth-pass"
                f" range {lo:.4g}–{hi:.4g} Hz: cutting there excites the stage"))
    return Verdict(
        model=spec.label() if spec is not None else ident.fit.model,
        reason=ident.reason,
        candidates=tuple((c.label, c.validation_error, c.plausible) for c in ident.candidates),
        bands=ident.fit.bands,
        warnings=tuple(warnings),
        chain_complete=chain_complete,
        skew="" if skew is None else (
            f"encoder skew T_b − T_a = {skew.value * 1e6:.0f} ± {skew.sigma * 1e6:.0f} µs,"
            f" measured on the phase of table/motor in {skew.band[0]:.4g}–{skew.band[1]:.4g} Hz"
            f" ({skew.n_bins} bins); the model fitted with free dead times gave"
            f" {skew.free * 1e6:.0f} µs"
            + (": every fit holds the measured skew" if skew.held else ", consistent")),
    )
