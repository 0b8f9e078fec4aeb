"""Identification that knows what it does not know: selection, uncertainty, verdict, files.

Every expectation is against the simulator's truth of the stage (read here only to
score), or against a closed form: a stage without friction and noise gives its lag back
exactly, a friction-free sweep balances to zero with the true parameters.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from cutforce.cli.identify import calibration_line
from cutforce.estimation.calibration import calibrate_observer, force_free_error, skew_agrees
from cutforce.identification import estimate_frf, fit_frf, read_stage_file
from cutforce.identification.select import (
    LUMPED,
    excited_band,
    identify_stage,
    lumped_values,
)
from cutforce.identification.stage_file import load_stage, save_identification
from cutforce.identification.sweep_friction import sweep_friction, without_friction
from cutforce.identification.verdict import verdict
from cutforce.simulation import StageConfig, catalog_machine, load_preset, simulate
from cutforce.studies.reference import reference_stage, true_lumped


def with_section(config: StageConfig, section: str, **values: object) -> StageConfig:
    return config.model_copy(update={section: getattr(config, section).model_copy(update=values)})


def frictionless(config: StageConfig, exact_encoders: bool = False) -> StageConfig:
    config = with_section(config, "friction", table_coulomb=0.0, table_viscous=0.0,
                          motor_coulomb=0.0, motor_viscous=0.0, ripple_amplitudes=[],
                          ripple_phases=[], trend_slope=0.0, run_scatter=0.0, noise_std=0.0,
                          drift_std=0.0)
    if exact_encoders:
        config = with_section(config, "encoders", motor_counts_per_rev=0, linear_resolution=0.0)
    return with_section(config, "drive", current_noise_std=0.0)


@pytest.fixture(scope="module")
def member() -> StageConfig:
    return load_preset("family-0-2")  # two masses, second-order extra lag, a notch


@pytest.fixture(scope="module")
def identified(member: StageConfig):
    sweep = simulate(member, "sweep", seed=4).without_truth()
    return sweep, identify_stage(sweep, catalog_machine(member))


def test_selection_recovers_the_lumped_truth_within_its_uncertainty(member, identified) -> None:
    _, ident = identified
    truth = true_lumped(member, catalog_machine(member))
    assert set(ident.lumped) == set(LUMPED)
    for name in LUMPED:
        sigma = ident.uncertainties[name]
        assert sigma > 0, name
        assert abs(ident.lumped[name] - truth[name]) <= 3.0 * sigma, name
        assert sigma == pytest.approx(math.hypot(ident.statistical[name],
                                                 ident.structural[name]))
    for name in ("motor_inertia", "table_mass", "rigid_mass"):
        assert ident.lumped[name] == pytest.approx(truth[name], rel=0.03), name
    assert ident.lumped["lag_time_constant"] == pytest.approx(truth["lag_time_constant"],
                                                              abs=30e-6)
    for name in ("motor_dead_time", "table_dead_time"):
        assert ident.lumped[name] == pytest.approx(truth[name], abs=40e-6), name
    assert ident.fit.spec.lag_order == 2  # the validation prefers the true lag order
    chosen = ident.candidates[ident.chosen]
    assert chosen.plausible
    assert chosen.validation_error == min(c.validation_error for c in ident.candidates
                                          if c.plausible)
    assert ident.chosen in ident.equivalent
    assert ident.friction is not None
    assert ident.friction.coulomb > 0


def test_lag_and_dead_times_carry_their_correlation(identified) -> None:
    _, ident = identified
    cov = ident.lag_covariance
    np.testing.assert_allclose(cov, cov.T)
    assert np.all(np.linalg.eigvalsh(cov) >= -1e-18)
    rho = ident.correlation("lag_time_constant", "motor_dead_time")
    assert -1.0 <= rho <= 1.0
    # a longer lag is traded for shorter dead times: negative correlation
    assert rho < 0


def test_lumped_values_follow_the_softest_spring(member) -> None:
    chain = member.plant.chain()
    j, m, _ = chain.dual_inertia_split()
    ref = reference_stage(member)
    assert (ref.motor_inertia, ref.table_mass) == (j, m)
    assert ref.rigid_mass == pytest.approx(chain.rigid_mass())


def test_second_order_lag_is_recovered_without_friction() -> None:
    config = frictionless(load_preset("family-0-2"))
    machine = catalog_machine(config)
    frf = estimate_frf(simulate(config, "sweep", seed=2), machine)
    fit = fit_frf(frf, machine, model="dual", lag_order=2)
    truth = true_lumped(config, machine)
    lumped = lumped_values(fit.spec, fit.vector, machine.screw_lead)
    assert lumped["lag_time_constant"] == pytest.approx(truth["lag_time_constant"], rel=0.05)
    assert lumped["motor_dead_time"] == pytest.approx(truth["motor_dead_time"], abs=15e-6)
    assert lumped["table_dead_time"] == pytest.approx(truth["table_dead_time"], abs=15e-6)
    stage = fit.to_stage()
    assert stage.comp_order == 2
    assert 0.3 <= stage.comp_damping <= 3.0


def test_sweep_friction_comes_out_of_the_current_and_the_frf() -> None:
    config = load_preset("family-0-2")
    machine = catalog_machine(config)
    sweep = simulate(config, "sweep", seed=3).without_truth()
    stage = reference_stage(config)
    fr = sweep_friction(sweep, stage, (10.0, 100.0))
    r = config.plant.screw_lead / (2.0 * math.pi)
    coulomb = config.friction.table_coulomb + config.friction.motor_coulomb / r
    # the lead-periodic ripple and the position trend are not in the regression
    assert fr.coulomb == pytest.approx(coulomb, rel=0.25)
    assert fr.rigid_mass == pytest.approx(config.plant.chain().rigid_mass(), rel=0.02)
    clean = without_friction(sweep, stage, fr, 1200.0)
    assert clean.current.shape == sweep.current.shape
    # the point of it: the FRF below the modes is the mechanics' (the true model's)
    ideal = estimate_frf(simulate(frictionless(config), "sweep", seed=3), machine)
    errors = []
    for trace in (sweep, clean):
        frf = estimate_frf(trace, machine)
        sel = (frf.frequency > 10.0) & (frf.frequency < 100.0)
        errors.append(float(np.sqrt(np.mean(np.angle(frf.motor[sel] / ideal.motor[sel]) ** 2))))
    assert errors[1] < 0.5 * errors[0]


def test_excited_band_is_the_sweep_range(identified) -> None:
    sweep, ident = identified
    lo, hi = ident.frf.band
    assert lo == 10.0  # the commanded sweep range (trace metadata) bounds the band
    assert 800.0 <= hi <= 1000.0
    excited = excited_band(sweep, ident.frf)
    assert 2.0 <= excited[0] <= lo
    assert excited[1] == hi


def test_force_free_error_is_smallest_at_the_truth() -> None:
    # without friction, noise and quantization Eq. (7) balances exactly on a two-mass stage
    config = frictionless(load_preset("family-0-2"), exact_encoders=True)
    sweep = simulate(config, "sweep", seed=5).without_truth()
    truth = reference_stage(config)
    band = (100.0, 700.0)
    exact = force_free_error(sweep, truth, band)
    assert exact < 1e-3
    assert force_free_error(sweep, truth.replace(table_mass=truth.table_mass * 1.1), band) \
        > 5 * exact
    late = truth.replace(table_dead_time=truth.table_dead_time + 50e-6)
    assert force_free_error(sweep, late, band) > 5 * exact


def test_calibration_chooses_among_the_equivalent_models(identified) -> None:
    sweep, ident = identified
    cal = calibrate_observer(sweep, ident, (100.0, 900.0))
    assert cal.chosen in ident.equivalent
    assert set(cal.errors) <= set(ident.equivalent)
    assert cal.errors[cal.chosen] == min(cal.errors.values())
    assert cal.identified_error == cal.errors[ident.chosen]


@pytest.mark.parametrize(("sigmas", "kept"), [(2.0, True), (4.0, False)])
def test_calibration_leaves_out_a_candidate_the_measured_skew_contradicts(
    identified, sigmas: float, kept: bool
) -> None:
    # family-0-20's calibration once took a candidate 11 σ off the measured skew (docs)
    sweep, ident = identified
    skew = ident.frf.skew
    assert skew is not None
    assert skew_agrees(ident, ident.chosen)
    others = [i for i in ident.equivalent if i != ident.chosen]
    assert others, "the fixture needs an equivalent candidate besides the chosen one"
    i = others[0]
    assert skew_agrees(ident, i)
    lumped = dict(ident.candidates[i].lumped)
    lumped["table_dead_time"] = lumped["motor_dead_time"] + skew.value + sigmas * skew.sigma
    candidates = list(ident.candidates)
    candidates[i] = dataclasses.replace(candidates[i], lumped=lumped)
    doctored = dataclasses.replace(ident, candidates=tuple(candidates))
    assert skew_agrees(doctored, i) is kept
    cal = calibrate_observer(sweep, doctored, (100.0, 900.0))
    assert (i in cal.errors) is kept
    assert (i in cal.skew_excluded) is not kept
    assert ("left out: T_b − T_a off the measured encoder skew"
            in calibration_line(doctored, cal)) is not kept
    assert skew_agrees(dataclasses.replace(ident, frf=dataclasses.replace(ident.frf, skew=None)), i)


def test_verdict_flags_what_the_identification_cannot_vouch_for(identified) -> None:
    _, ident = identified
    f1 = float(ident.fit.resonances[0])
    plain = verdict(ident)
    assert "tooth-pass-resonance" not in plain.codes()
    near = verdict(ident, tooth_pass_range=(0.5 * f1, 0.9 * f1))
    assert "tooth-pass-resonance" in near.codes()
    text = "\n".join(near.lines())
    assert ident.reason in text
    assert "residual per octave" in text
    # a table mass the sweep did not pin down (σ above half the value) makes Kalman a guess
    assert ident.undetermined() == ()
    assert "undetermined-split" not in plain.codes()
    loose = dataclasses.replace(ident, uncertainties={
        **ident.uncertainties, "table_mass": 0.6 * ident.lumped["table_mass"]})
    assert loose.undetermined() == ("table_mass",)
    assert "undetermined-split" in verdict(loose).codes()
    # an extra lag uncertain by more than half its value and a sample period: Kalman's timing
    assert not ident.undetermined_lag()
    assert "undetermined-lag" not in plain.codes()
    tau = abs(ident.lumped["lag_time_constant"])
    dt = ident.frf.sample_period
    for sigma, expected in ((max(0.6 * tau, 1.2 * dt), True), (0.9 * dt, False),
                            (0.4 * tau, False)):
        vague = dataclasses.replace(ident, uncertainties={
            **ident.uncertainties, "lag_time_constant": sigma})
        assert vague.undetermined_lag() is expected
        assert ("undetermined-lag" in verdict(vague).codes()) is expected
    # a dual-inertia model of a four-mode stage leaves modes to factors
    paper = load_preset("paper2016")
    machine = catalog_machine(paper)
    frf = estimate_frf(simulate(paper, "sweep", seed=1), machine)
    dual = fit_frf(frf, machine, model="dual")
    forced = dataclasses.replace(ident, fit=dual, frf=frf)
    judged = verdict(forced)
    assert not judged.chain_complete
    assert "chain-misses-modes" in judged.codes()


def test_identification_stage_file_round_trip(tmp_path: Path, member, identified) -> None:
    _, ident = identified
    machine = catalog_machine(member)
    path = save_identification(ident, tmp_path / "stage.toml", verdict=verdict(ident))
    doc = read_stage_file(path, machine)
    assert doc.uncertainties["motor_inertia"] == pytest.approx(ident.uncertainties["motor_inertia"])
    assert doc.uncertainties["table_dead_time"] == pytest.approx(
        ident.uncertainties["table_dead_time"])
    assert doc.identification["model_reason"] == ident.reason
    assert doc.identification["correlation_lag_motor_dead_time"] == pytest.approx(
        ident.correlation("lag_time_constant", "motor_dead_time"))
    assert ident.frf.skew is not None
    assert doc.identification["encoder_skew"] == pytest.approx(ident.frf.skew.value)
    assert doc.identification["encoder_skew_held"] is ident.frf.skew.held
    stage = load_stage(path, machine)
    assert stage.comp_order == ident.to_stage().comp_order
    assert stage.comp_damping == pytest.approx(ident.to_stage().comp_damping)
    assert stage.motor_inertia == pytest.approx(ident.lumped["motor_inertia"])
