"""Stage files: what identification found, in the form the observers load (TOML).

Layout (SI units; a value ``nan`` marks an uncertainty that is not defined because the
parameter ended on a bound)::

    format = "cutforce-stage"
    version = 1
    source = "identified from sweep.parquet (dual model)"

    [catalog]        # the machine file's values, checked against a machine file on load
    torque_constant = 0.4
    screw_lead = 0.005
    current_loop_bandwidth = 4000.0
    motor_counts_per_rev = 131072          # optional keys as in the machine file
    linear_resolution = 2e-08
    sample_period = 5e-05

    [stage]          # what the observers use (StageParameters)
    motor_inertia = 4.0e-05                 # kg·m²
    table_mass = 14.3                       # kg
    stiffness = 5.8e+07                     # N/m
    motor_damping = 0.0                     # N·m·s/rad
    table_damping = 596.0                   # N·s/m

    [lag]            # phase-lag compensation settings (paper Fig. 9)
    omega_cc = 4000.0                       # optional (default: catalog): current loop
    omega_comp = 5891.0                     # rad/s
    comp_order = 1                          # optional (default 1): order of the extra lag
    comp_damping = 1.0                      # optional: ζ of a second-order extra lag
    current_dead_time = 0.0                 # s
    motor_dead_time = 0.00069               # s
    table_dead_time = 0.00027               # s

    [uncertainty]    # one standard deviation of the [stage] and [lag] values
    ...

    [identification] # how the values were found
    model = "dual"
    ...
    [identification.parameters]            # every fitted parameter (chain masses, ...)
    [identification.uncertainties]

    [calibration]    # optional (cutforce identify --tooth-pass): MEDOB's parameters
    band = [70.0, 400.0]                    # chosen by its force-free output in this band
    chosen = "..."                          # the model chosen, among the equivalent ones
    force_free_error = 0.02                 # its force-free error, and the identified
    identified_error = 0.03                 # model's
    [calibration.stage]                     # as [stage] and [lag]
    [calibration.lag]

:func:`load_stage` returns the :class:`~cutforce.stage.StageParameters` the observers take;
:func:`read_stage_file` returns everything. Both refuse a stage file whose catalog values
disagree with a given machine file.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from cutforce.identification.result import FitResult, unit_of

if TYPE_CHECKING:
    from cutforce.identification.select import Identification
    from cutforce.identification.verdict import Verdict
from cutforce.io.atomic import atomic_write_text
from cutforce.io.toml_text import toml_value
from cutforce.machine import CATALOG_TOLERANCE, Machine
from cutforce.models.chain import WORKPIECE_SITES, Element, MultiMassChain, Spring
from cutforce.stage import StageParameters

__all__ = [
    "FORMAT",
    "StageFile",
    "load_stage",
    "read_stage_file",
    "save_identification",
    "save_stage",
]

FORMAT = "cutforce-stage"
VERSION = 1

_STAGE_KEYS = ("motor_inertia", "table_mass", "stiffness", "motor_damping", "table_damping")
_LAG_KEYS = ("omega_cc", "omega_comp", "comp_order", "comp_damping", "current_dead_time",
             "motor_dead_time", "table_dead_time")
_UNIT_COMMENTS = {
    "torque_constant": "N·m/A",
    "screw_lead": "m/rev",
    "current_loop_bandwidth": "rad/s (design)",
    "motor_counts_per_rev": "counts/rev",
    "linear_resolution": "m",
    "sample_period": "s",
    "motor_inertia": "kg·m²",
    "table_mass": "kg",
    "stiffness": "N/m",
    "motor_damping": "N·m·s/rad",
    "table_damping": "N·s/m",
    "omega_cc": "rad/s, the current loop the observers model (identified or catalog)",
    "omega_comp": "rad/s",
    "comp_order": "1: ω/(s+ω), 2: ω²/(s²+2ζωs+ω²)",
    "comp_damping": "ζ of a second-order extra lag",
    "current_dead_time": "s",
    "motor_dead_time": "s",
    "table_dead_time": "s",
}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class _Catalog(_Strict):
    torque_constant: float = Field(gt=0, allow_inf_nan=False)
    screw_lead: float = Field(gt=0, allow_inf_nan=False)
    current_loop_bandwidth: float = Field(gt=0)
    motor_counts_per_rev: int | None = Field(default=None, gt=0)
    linear_resolution: float | None = Field(default=None, gt=0)
    sample_period: float | None = Field(default=None, gt=0)


class _Stage(_Strict):
    motor_inertia: float = Field(gt=0, allow_inf_nan=False)
    table_mass: float = Field(gt=0, allow_inf_nan=False)
    stiffness: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    motor_damping: float = Field(default=0.0, ge=0, allow_inf_nan=False)
    table_damping: float = Field(default=0.0, ge=0, allow_inf_nan=False)


class _Lag(_Strict):
    omega_cc: float | None = Field(default=None, gt=0)
    omega_comp: float = Field(default=math.inf, gt=0)
    comp_order: int = Field(default=1, ge=1, le=2)
    comp_damping: float = Field(default=1.0, gt=0, allow_inf_nan=False)
    current_dead_time: float = Field(default=0.0, ge=0, allow_inf_nan=False)
    motor_dead_time: float = Field(default=0.0, ge=0, allow_inf_nan=False)
    table_dead_time: float = Field(default=0.0, ge=0, allow_inf_nan=False)


class Calibration(Protocol):
    """What a stage file records of a calibration.

    :class:`cutforce.estimation.calibration.Calibration` is one (the estimation layer sits
    above this one, so it is not imported here).
    """

    stage: StageParameters
    band: tuple[float, float]
    chosen: int
    errors: dict[int, float]
    identified_error: float


class _Calibration(_Strict):
    band: tuple[float, float]
    chosen: str
    force_free_error: float
    identified_error: float
    stage: _Stage
    lag: _Lag = _Lag()


class _Document(_Strict):
    format: str
    version: int
    source: str = ""
    catalog: _Catalog
    stage: _Stage
    lag: _Lag = _Lag()
    uncertainty: dict[str, float] = Field(default_factory=dict)
    identification: dict[str, Any] = Field(default_factory=dict)
    calibration: _Calibration | None = None


@dataclass(frozen=True)
class StageFile:
    """Contents of a stage file.

    Parameters
    ----------
    stage : StageParameters
        What the observers use.
    uncertainties : dict of str to float
        One standard deviation of the ``[stage]`` and ``[lag]`` values.
    catalog : dict of str to float or int or None
        The machine's catalog values the identification used.
    identification : dict
        Model, band, residual and every fitted parameter (``parameters``,
        ``uncertainties`` subtables).
    path : Path or None
        The file it was read from.
    calibrated : StageParameters or None
        MEDOB's parameters chosen by its force-free output in the tooth-pass band
        (``[calibration]``, written by ``cutforce identify --tooth-pass``), if any.
    calibration : dict
        That table's facts: band, chosen model, its and the identified model's force-free
        error.
    """

    stage: StageParameters
    uncertainties: dict[str, float]
    catalog: dict[str, Any]
    identification: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    calibrated: StageParameters | None = None
    calibration: dict[str, Any] = field(default_factory=dict)

    def observer_stage(self, method: str | None = None) -> StageParameters:
        """Return the stage an observer uses.

        MEDOB takes the calibrated parameters when the file has them; every other method
        (and MEDOB without them) the identified ones, an identified chain with its
        mechanics (the Kalman observer runs on it).
        """
        if method == "medob" and self.calibrated is not None:
            return self.calibrated
        if self.identification.get("model") != "chain":
            return self.stage
        return self.stage.replace(chain=self.chain())

    def chain(self) -> MultiMassChain | None:
        """Return the identified mechanics as a chain (with spring dampers), if recorded.

        The load force acts where ``[identification] workpiece`` says (``cutforce identify
        --workpiece``): on the table element (the default) or the chain's outermost one.
        """
        ident = self.identification
        par = ident.get("parameters", {})
        model = ident.get("model")
        r2 = (self.stage.screw_lead / (2.0 * math.pi)) ** 2
        if model == "dual":
            masses = [par["motor_inertia"] / r2, par["table_mass"]]
            springs = [(par["stiffness"], par.get("spring_damping", 0.0))]
            table_index = 1
        elif model == "chain":
            n = int(ident["n_masses"])
            masses = [par["motor_inertia"] / r2] + [par[f"mass_{i}"] for i in range(1, n)]
            springs = [(par[f"stiffness_{i}"], par.get(f"spring_damping_{i}", 0.0))
                       for i in range(1, n)]
            table_index = int(ident.get("table_index", 1))
        else:
            return None
        elements = [Element("rotary", masses[0] * r2, par.get("motor_damping", 0.0), "motor")]
        for i, m in enumerate(masses[1:], start=1):
            damping = par.get("table_damping", 0.0) if i == table_index else 0.0
            elements.append(Element("translational", m, damping, f"mass {i}"))
        chain = MultiMassChain(
            tuple(elements), tuple(Spring(k, c) for k, c in springs), self.stage.screw_lead,
            table_index=table_index,
        )
        return chain.with_workpiece(ident.get("workpiece", "table"))


# ---------------------------------------------------------------------------------------------
# writing


def _table(name: str, values: dict[str, Any], comment: str = "") -> list[str]:
    lines = ["", f"[{name}]" + (f"  # {comment}" if comment else "")]
    for key, value in values.items():
        if value is None or isinstance(value, dict):
            continue
        unit = _UNIT_COMMENTS.get(key) or unit_of(key)
        text = f"{key} = {toml_value(value)}"
        lines.append(f"{text:<40s} # {unit}" if unit else text)
    return lines


def _document(result: FitResult, source: str, extra: dict[str, Any],
              uncertainties: dict[str, float] | None = None,
              calibration: Calibration | None = None) -> str:
    stage = result.to_stage(source)
    values = stage.to_dict()
    unc = result.uncertainties
    if result.model == "chain":
        unc = dict(unc)
        masses = [f"mass_{i}" for i in range(1, result.n_masses)]
        unc["table_mass"] = math.sqrt(sum(unc[m] ** 2 for m in masses))  # independent parts
        unc["stiffness"] = unc["stiffness_1"]
    if uncertainties:
        unc = {**unc, **uncertainties}
    ident: dict[str, Any] = {
        "model": result.model,
        "n_masses": result.n_masses,
        "table_index": result.table_index,
        "band": [float(b) for b in result.frf.band],
        "coherence_threshold": result.frf.coherence_threshold,
        "segment_length": result.frf.segment_length,
        "residual_rms": result.residual_rms,
        "rigid_mass": result.rigid_mass,
        "resonances": [float(f) for f in result.resonances],
        "antiresonances": [float(f) for f in result.antiresonances],
        "measured_resonances": [float(f) for f in result.measured_resonances],
        "measured_antiresonances": [float(f) for f in result.measured_antiresonances],
        "converged": result.success,
    }
    if result.selection:
        ident["selection"] = result.selection
    ident.update(extra)
    lines = [
        "# cutforce stage file, written by cutforce identify. [catalog] repeats the machine",
        "# file; [stage] and [lag] are what the observers load (SI units).",
        f"format = {toml_value(FORMAT)}",
        f"version = {VERSION}",
        f"source = {toml_value(stage.source)}",
    ]
    lines += _table("catalog", result.machine.catalog(), "from the machine file")
    lines += _table("stage", {k: values[k] for k in _STAGE_KEYS})
    lines += _table("lag", {k: values[k] for k in _LAG_KEYS}, "phase-lag compensation")
    lines += _table(
        "uncertainty",
        {k: float(unc.get(k, 0.0 if k == "current_dead_time" else math.nan))
         for k in _STAGE_KEYS + _LAG_KEYS if k not in ("comp_order", "omega_cc")},
        "one standard deviation; nan: on a bound",
    )
    lines += _table("identification", ident)
    lines += _table("identification.parameters", dict(result.parameters))
    lines += _table("identification.uncertainties", dict(result.uncertainties))
    if calibration is not None:
        cal = calibration.stage.to_dict()
        lines += _table("calibration", {
            "band": [float(b) for b in calibration.band],
            "chosen": calibration.stage.source,
            "force_free_error": calibration.errors[calibration.chosen],
            "identified_error": calibration.identified_error,
        }, "MEDOB's parameters, chosen by its force-free output in the tooth-pass band")
        lines += _table("calibration.stage", {k: cal[k] for k in _STAGE_KEYS})
        lines += _table("calibration.lag", {k: cal[k] for k in _LAG_KEYS})
    return "\n".join(lines) + "\n"


def save_stage(
    result: FitResult,
    path: str | os.PathLike[str],
    *,
    source: str = "",
    uncertainties: dict[str, float] | None = None,
    calibration: Calibration | None = None,
    **extra: Any,
) -> Path:
    """Write the stage file of an identification, atomically.

    Parameters
    ----------
    result : FitResult
        The fit (its machine supplies ``[catalog]``).
    path : str or path-like
        Target file; its directory must exist. An existing file is replaced only once the
        new one is complete.
    source : str
        Provenance text for ``source`` (default: the model).
    uncertainties : dict of str to float, optional
        One standard deviation to write for some ``[stage]``/``[lag]`` keys instead of the
        fit's statistical ones (the totals of a model selection).
    calibration : Calibration, optional
        MEDOB's calibrated parameters (:func:`~cutforce.estimation.calibration.calibrate_observer`),
        written to ``[calibration]``.
    **extra
        Further scalar facts for ``[identification]`` (e.g. ``sweep="sweep.parquet"``).

    Returns
    -------
    Path
    """
    path = Path(path)
    text = _document(result, source, extra, uncertainties, calibration)
    atomic_write_text(path, text)
    return path


# ---------------------------------------------------------------------------------------------
# reading


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        fa, fb = float(a), float(b)
        if math.isinf(fa) or math.isinf(fb):
            return fa == fb
        return math.isclose(fa, fb, rel_tol=CATALOG_TOLERANCE)
    return a == b


def check_catalog(catalog: dict[str, Any], machine: Machine, label: str) -> None:
    """Refuse catalog values that disagree with ``machine`` (keys both give must agree).

    Raises
    ------
    ValueError
        Naming the stage file, the key and both values.
    """
    for key, expected in machine.catalog().items():
        have = catalog.get(key)
        if expected is None or have is None:
            continue
        if not _same(have, expected):
            raise ValueError(
                f"{label}: catalog.{key} = {have!r} disagrees with {machine.source or 'the'}"
                f" machine file ({key} = {expected!r}); identify the stage again with this"
                " machine file"
            )


def read_stage_file(
    path: str | os.PathLike[str], machine: Machine | None = None
) -> StageFile:
    """Read and validate a stage file.

    Parameters
    ----------
    path : str or path-like
        The stage file.
    machine : Machine, optional
        If given, the file's ``[catalog]`` must agree with it.

    Returns
    -------
    StageFile

    Raises
    ------
    ValueError
        Missing, unreadable or invalid file (the message names the file and the key), or
        catalog values that disagree with ``machine``.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: stage file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read stage file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from None
    try:
        doc = _Document.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(top level)"
        reason = {"missing": "required key is missing", "extra_forbidden": "unknown key"}.get(
            first["type"], first["msg"]
        )
        raise ValueError(f"{path}: {where}: {reason}") from None
    if doc.format != FORMAT:
        raise ValueError(f"{path}: format: expected {FORMAT!r}, got {doc.format!r}")
    if doc.version != VERSION:
        raise ValueError(
            f"{path}: version: this cutforce reads version {VERSION}, got {doc.version}"
        )
    workpiece = doc.identification.get("workpiece", "table")
    if workpiece not in WORKPIECE_SITES:
        raise ValueError(f"{path}: identification.workpiece: expected one of"
                         f" {', '.join(WORKPIECE_SITES)}, got {workpiece!r}")
    catalog = doc.catalog.model_dump()
    if machine is not None:
        check_catalog(catalog, machine, str(path))
    lag = doc.lag.model_dump()
    omega_cc = lag.pop("omega_cc")  # identified when the fit freed it, else the catalog's
    try:
        stage = StageParameters(
            torque_constant=doc.catalog.torque_constant,
            screw_lead=doc.catalog.screw_lead,
            omega_cc=doc.catalog.current_loop_bandwidth if omega_cc is None else omega_cc,
            source=doc.source or str(path),
            **doc.stage.model_dump(),
            **lag,
        )
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    calibrated, facts = None, {}
    if doc.calibration is not None:
        cal_lag = doc.calibration.lag.model_dump()
        cal_cc = cal_lag.pop("omega_cc")
        try:
            calibrated = stage.replace(
                source=f"{stage.source}; calibrated for MEDOB: {doc.calibration.chosen}",
                omega_cc=stage.omega_cc if cal_cc is None else cal_cc,
                **doc.calibration.stage.model_dump(), **cal_lag,
            )
        except ValueError as exc:
            raise ValueError(f"{path}: calibration: {exc}") from None
        facts = doc.calibration.model_dump(exclude={"stage", "lag"})
    return StageFile(stage, dict(doc.uncertainty), catalog, dict(doc.identification), path,
                     calibrated, facts)


def load_stage(path: str | os.PathLike[str], machine: Machine | None = None,
               method: str | None = None) -> StageParameters:
    """Load the :class:`~cutforce.stage.StageParameters` of a stage file for the observers.

    Parameters
    ----------
    path : str or path-like
        The stage file.
    machine : Machine, optional
        If given, the file's catalog values must agree with it.
    method : str, optional
        The observer (:meth:`StageFile.observer_stage`: MEDOB takes the calibrated
        parameters when the file has them).

    Returns
    -------
    StageParameters

    Raises
    ------
    ValueError
        See :func:`read_stage_file`.
    """
    return read_stage_file(path, machine).observer_stage(method)


def save_identification(
    identification: Identification,
    path: str | os.PathLike[str],
    *,
    verdict: Verdict | None = None,
    source: str = "",
    calibration: Calibration | None = None,
    **extra: Any,
) -> Path:
    """Write the stage file of a model selection, with its total uncertainties and verdict.

    ``[uncertainty]`` carries the total σ (statistical and model structure) of J_r, M_t,
    ω_comp and the dead times; ``[identification]`` adds the chosen model and why, the
    candidates and their validation errors, the correlation of the extra lag with each
    dead time, the measured encoder skew (and whether the fits held it) and the verdict's
    warnings. Readers of version 1 load it unchanged.

    Parameters
    ----------
    identification : Identification
        From :func:`~cutforce.identification.select.identify_stage`.
    path : str or path-like
        Target file.
    verdict : Verdict, optional
        Its warnings are recorded.
    source : str
        Provenance text.
    calibration : Calibration, optional
        MEDOB's calibrated parameters, written to ``[calibration]``.
    **extra
        Further scalar facts for ``[identification]``.

    Returns
    -------
    Path
    """
    ident = identification
    sigma = ident.uncertainties
    tau = ident.lumped["lag_time_constant"]
    omega = ident.fit.parameters["omega_comp"]
    unc = {k: sigma[k] for k in ("motor_inertia", "table_mass", "motor_dead_time",
                                 "table_dead_time")}
    unc["omega_comp"] = omega * sigma["lag_time_constant"] / tau if tau > 0 else math.nan
    facts: dict[str, Any] = {
        "model_label": ident.fit.spec.label() if ident.fit.spec is not None else "",
        "model_reason": ident.reason,
        "candidates": [c.label for c in ident.candidates],
        "validation_errors": [float(c.validation_error) for c in ident.candidates],
        "lag_time_constant": tau,
        "lag_time_constant_uncertainty": sigma["lag_time_constant"],
        "correlation_lag_motor_dead_time": ident.correlation("lag_time_constant",
                                                             "motor_dead_time"),
        "correlation_lag_table_dead_time": ident.correlation("lag_time_constant",
                                                             "table_dead_time"),
        "excited_band": [float(b) for b in ident.frf.band],
        "coherent_band": [float(b) for b in ident.coherent_band],
    }
    if ident.friction is not None:
        facts["sweep_coulomb_friction"] = ident.friction.coulomb
    if ident.frf.skew is not None:  # the measured T_b − T_a and whether the fits held it
        facts["encoder_skew"] = ident.frf.skew.value
        facts["encoder_skew_uncertainty"] = ident.frf.skew.sigma
        facts["encoder_skew_held"] = ident.frf.skew.held
    if verdict is not None:
        facts["warnings"] = [f"[{w.code}] {w.message}" for w in verdict.warnings]
        facts["chain_complete"] = verdict.chain_complete
    if calibration is not None:  # [calibration] names the model by its label
        label = ident.candidates[calibration.chosen].label
        calibration = dataclasses.replace(calibration,
                                          stage=calibration.stage.replace(source=label))
    return save_stage(ident.fit, path, source=source, uncertainties=unc,
                      calibration=calibration, **facts, **extra)
