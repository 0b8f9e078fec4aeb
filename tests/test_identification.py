"""Identification: FRF estimation, automatic fit, machine and stage files, the CLI.

Three tiers: analytic (closed forms, the exact bench with known lags), equivalence (dual =
chain with two masses, measurement-chain model = exact ZOH simulation), and end-to-end on
simulator sweeps (ideal, paper2016, a 30 % heavier paper2016). The simulator's presets are
read here only to score the identification; the fit sees the trace and the machine file.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from click.testing import CliRunner
from synthetic_bench import BenchPlant, simulate_bench

from cutforce import cli
from cutforce.identification import (
    FRF,
    estimate_frf,
    fit_frf,
    identify,
    load_stage,
    read_stage_file,
    save_stage,
    usable_band,
)
from cutforce.identification.features import interlaced_modes
from cutforce.identification.frf import encoder_skew
from cutforce.identification.model import dual_spec
from cutforce.identification.response import (
    chain_accelerations,
    dual_inertia_accelerations,
    logging_response,
)
from cutforce.identification.select import identify_stage
from cutforce.identification.verdict import verdict
from cutforce.io import save_trace
from cutforce.machine import Machine, load_machine, machine_from_dict
from cutforce.models import Element, MultiMassChain, Spring
from cutforce.observers import make_observer
from cutforce.simulation import catalog_machine, load_preset, simulate
from cutforce.simulation.config import StageConfig
from cutforce.studies.reference import true_lumped
from cutforce.trace import Trace, TraceMeta

DT = 50e-6
LEAD = 0.005
R = LEAD / (2 * math.pi)


def machine_for(cfg: StageConfig, **signals: float) -> Machine:
    """The catalog a user of the virtual machine has (Kt, lead, designed ω_cc).

    Taken from the preset's ``[nominal]`` table (its catalog part), never from the plant.
    """
    data = {"drive": {"torque_constant": cfg.nominal.torque_constant,
                      "screw_lead": cfg.nominal.screw_lead,
                      "current_loop_bandwidth": cfg.nominal.omega_cc}}
    if signals:
        data["signals"] = signals
    return machine_from_dict(data, "test machine")


def heavier(cfg: StageConfig, factor: float) -> StageConfig:
    plant = cfg.plant
    elements = [e.model_copy(update={"inertia": e.inertia * factor}) for e in plant.elements]
    return cfg.model_copy(update={"plant": plant.model_copy(update={"elements": elements})})


def truth(cfg: StageConfig) -> dict[str, float]:
    """Scoring only: the plant's first modes, rigid mass and lags."""
    chain = cfg.plant.chain()
    return {
        "resonance": float(chain.resonance_frequencies()[0]),
        "antiresonance": float(chain.antiresonance_frequencies()[0]),
        "rigid_mass": chain.rigid_mass(),
        "omega_comp": cfg.drive.omega_extra,
        "motor_dead_time": cfg.encoders.motor_dead_time,
        "table_dead_time": cfg.encoders.table_dead_time,
    }


# -- fixtures: one simulated sweep per stage, one fit each ----------------------------------
@pytest.fixture(scope="module")
def ideal_cfg() -> StageConfig:
    return load_preset("ideal")


@pytest.fixture(scope="module")
def paper_cfg() -> StageConfig:
    return load_preset("paper2016")


@pytest.fixture(scope="module")
def ideal_fit(ideal_cfg):
    sweep = simulate(ideal_cfg, "sweep", seed=1)
    return identify(sweep.without_truth(), machine_for(ideal_cfg))


@pytest.fixture(scope="module")
def paper_sweep(paper_cfg) -> Trace:
    return simulate(paper_cfg, "sweep", seed=1).without_truth()


@pytest.fixture(scope="module")
def paper_fit(paper_cfg, paper_sweep):
    return identify(paper_sweep, machine_for(paper_cfg))


@pytest.fixture(scope="module")
def heavy_cfg(paper_cfg) -> StageConfig:
    return heavier(paper_cfg, 1.3)


@pytest.fixture(scope="module")
def heavy_fit(heavy_cfg):
    sweep = simulate(heavy_cfg, "sweep", seed=2)
    return identify(sweep.without_truth(), machine_for(heavy_cfg))


# -- the exact bench: dual inertia with spring damper, both lags, dead times ----------------
BENCH_CHAIN = MultiMassChain(
    (Element("rotary", 7.1e-5, name="motor"), Element("translational", 25.0, name="table")),
    (Spring(1.0e8, 2700.0),),
    LEAD,
)
BENCH = BenchPlant(BENCH_CHAIN, 0.64, omega_cc=4000.0, omega_comp=6000.0,
                   motor_dead_time=0.7e-3, table_dead_time=0.3e-3)
BENCH_TRUE = np.array([7.1e-5 / R**2, 25.0, 1.0e8, 2700.0, 0.0, 0.0, 1 / 6000.0, 0.7e-3, 0.3e-3])
BENCH_MACHINE = machine_from_dict(
    {"drive": {"torque_constant": 0.64, "screw_lead": LEAD, "current_loop_bandwidth": 4000.0}}
)


@pytest.fixture(scope="module")
def bench_frf() -> FRF:
    rng = np.random.default_rng(7)
    n = 2**18
    run = simulate_bench(BENCH, DT, n, current=rng.standard_normal(n))  # open loop
    return estimate_frf(run.trace.without_truth(), BENCH_MACHINE)


# -- analytic and equivalence ---------------------------------------------------------------
def test_logging_response_is_hold_times_difference_over_derivative():
    f = np.array([1.0, 100.0, 1000.0, 5000.0])
    w = 2 * np.pi * f
    z = np.exp(1j * w * DT)
    hold = (1 - 1 / z) / (1j * w * DT)  # ZOH of the staircase command
    second_difference = (1 - 1 / z) ** 2 / DT**2 / (1j * w) ** 2
    np.testing.assert_allclose(logging_response(f, DT), hold * second_difference, rtol=1e-12)


@pytest.mark.parametrize("ground", [(0.0, 0.0), (3e3, 500.0)])
def test_dual_closed_form_equals_chain_and_models(ground):
    f = np.geomspace(1.0, 3000.0, 200)
    jr, mt, kr, c = 7.1e-5, 25.0, 1.0e8, 2700.0
    dr, ct = ground[0] * R**2, ground[1]
    t2, m2 = dual_inertia_accelerations(f, jr / R**2, mt, kr, c, ground[0], ct)
    tc, mc = chain_accelerations(f, [jr / R**2, mt], [kr], [c], [ground[0], ct], 1)
    ref = MultiMassChain(
        (Element("rotary", jr, dr), Element("translational", mt, ct)), (Spring(kr, c),), LEAD
    ).acceleration_responses(f)
    for got in (t2, tc):
        np.testing.assert_allclose(got, ref.table, rtol=1e-9)
    for got in (m2, mc):
        np.testing.assert_allclose(got, ref.motor, rtol=1e-9)


def test_chain_response_with_more_masses_matches_models():
    f = np.geomspace(5.0, 2000.0, 150)
    masses, springs = [40.0, 20.0, 1.0, 0.2], [8e7, 5e6, 1e6]
    chain = MultiMassChain(
        (Element("rotary", masses[0] * R**2, 2e-4 * R**2),
         *(Element("translational", m, 30.0 if i == 1 else 0.0)
           for i, m in enumerate(masses[1:], 1))),
        tuple(Spring(k, 50.0) for k in springs), LEAD, table_index=1,
    )
    ref = chain.acceleration_responses(f)
    table, motor = chain_accelerations(f, masses, springs, [50.0] * 3, [2e-4, 30.0, 0, 0], 1)
    np.testing.assert_allclose(table, ref.table, rtol=1e-8)
    np.testing.assert_allclose(motor, ref.motor, rtol=1e-8)


def test_measurement_model_matches_exact_zoh_bench(bench_frf):
    # the bench logs θ_m(t_k − T_a), x_t(t_k − T_b) with the command held over [t_k, t_k+1):
    # the observers' convention. The model of .response must reproduce its H1 exactly.
    sel = bench_frf.in_band & (bench_frf.frequency > 5.0)
    f = bench_frf.frequency[sel]
    table, motor = dual_spec().measured_response(BENCH_TRUE, f, DT, 4000.0)
    away = (f < 250.0) | (f > 500.0)  # Welch smooths the peak itself by ~1 %
    for measured, model in ((bench_frf.table[sel], table), (bench_frf.motor[sel], motor)):
        err = np.abs(np.log(measured / model))
        assert np.max(err[away]) < 5e-3
        assert np.max(err) < 3e-2
    # without the half-sample delays of hold and difference the phase would be off
    bare = dual_spec().measured_response(BENCH_TRUE, f, DT, 4000.0)[1] / logging_response(f, DT)
    assert np.max(np.abs(np.angle(bench_frf.motor[sel] / bare))[away]) > 0.1


def test_fit_recovers_the_exact_bench(bench_frf):
    fit = fit_frf(bench_frf, BENCH_MACHINE)
    par = fit.parameters
    assert par["motor_inertia"] == pytest.approx(7.1e-5, rel=1e-3)
    assert par["table_mass"] == pytest.approx(25.0, rel=1e-3)
    assert par["stiffness"] == pytest.approx(1.0e8, rel=1e-3)
    assert par["spring_damping"] == pytest.approx(2700.0, rel=2e-2)
    assert par["omega_comp"] == pytest.approx(6000.0, rel=5e-3)
    assert par["motor_dead_time"] == pytest.approx(0.7e-3, abs=0.5e-6)
    assert par["table_dead_time"] == pytest.approx(0.3e-3, abs=0.5e-6)
    assert fit.success
    assert fit.resonances.size == 1  # nothing beyond the dual inertia was found


def test_identified_dead_times_compensate_in_medob(bench_frf):
    stage = fit_frf(bench_frf, BENCH_MACHINE).to_stage()
    n, fine, frequency = 4000, 10, 330.0  # near the resonance, where lags matter most
    t = np.arange(n * fine) * DT / fine
    load = 10.0 * np.sin(2 * np.pi * frequency * t)
    run = simulate_bench(BENCH, DT, n, fine_steps=fine, load=load)

    def gain_error(s) -> float:
        obs = make_observer("medob", s)
        est = obs.estimate(run.trace.without_truth())
        sel = slice(1000, n - 1)
        tt = est.time[sel] - DT / fine / 2  # the bench holds the load over its fine step
        basis = np.column_stack([np.sin(2 * np.pi * frequency * tt),
                                 np.cos(2 * np.pi * frequency * tt)])
        a, b = np.linalg.lstsq(basis, est.force[sel], rcond=None)[0]
        measured = complex(a, b) / 10.0
        design = complex(obs.design_response(np.array([frequency]))[0])
        design *= np.sinc(frequency * DT / fine)
        return abs(measured / design - 1.0)

    assert gain_error(stage) < 5e-3
    # the same estimator without the identified dead times is far off: the test can fail
    assert gain_error(stage.replace(motor_dead_time=0.0, table_dead_time=0.0)) > 0.05


# -- FRF and band ---------------------------------------------------------------------------
def test_usable_band_merges_narrow_dips_and_takes_the_widest_run():
    f = np.arange(1.0, 2001.0)
    coh = np.full(f.size, 0.99)
    coh[:9] = 0.2  # below the sweep
    coh[300:304] = 0.5  # a narrow antiresonance dip: still one band
    coh[1200:] = 0.3  # noise above the sweep
    coh[1600:1700] = 0.97  # a stray run up there
    assert usable_band(f, coh, 0.9) == (10.0, 1200.0)
    with pytest.raises(ValueError, match=r"no frequency reaches coherence 0\.9"):
        usable_band(f, np.full(f.size, 0.5), 0.9)
    with pytest.raises(ValueError, match=r"must lie in \(0, 1\)"):
        usable_band(f, coh, 1.5)


def test_frf_of_paper_sweep_has_band_and_mass_line(paper_cfg, paper_sweep):
    frf = estimate_frf(paper_sweep, machine_for(paper_cfg))
    assert frf.band[0] < 12.0
    assert 800.0 < frf.band[1] < 1000.0
    assert frf.resolution == pytest.approx(1 / (16384 * DT))
    low = (frf.frequency > 20) & (frf.frequency < 60)
    mass = 1 / np.median(np.abs(frf.motor[low]))
    assert mass == pytest.approx(truth(paper_cfg)["rigid_mass"], rel=0.03)
    # the band is chosen on the 5-bin median: single bins at its edge may dip below
    assert np.mean(frf.coherence[frf.in_band & (frf.frequency > 20)] > 0.9) > 0.98


def test_frf_refuses_bad_traces(paper_cfg, paper_sweep):
    machine = machine_for(paper_cfg)
    with pytest.raises(ValueError, match="at least 256"):
        estimate_frf(paper_sweep.slice(0, 100), machine)
    current = paper_sweep.current[:5000].copy()  # a copy: slices share the fixture's data
    current[10] = np.nan
    bad = dataclasses.replace(paper_sweep.slice(0, 5000), current=current)
    with pytest.raises(ValueError, match="'current' holds NaN"):
        estimate_frf(bad, machine)
    with pytest.raises(ValueError, match=r"signals\.sample_period is 0\.0001 s"):
        estimate_frf(paper_sweep, machine_for(paper_cfg, sample_period=1e-4))
    rng = np.random.default_rng(3)
    n = 20000
    noise = Trace(np.arange(n) * DT, rng.standard_normal(n), rng.standard_normal(n),
                  rng.standard_normal(n), TraceMeta(sample_period=DT))
    with pytest.raises(ValueError, match="does not look like a sweep"):
        estimate_frf(noise, machine)


def test_interlacing_keeps_dip_peak_order_and_rise():
    freq = np.array([100.0, 200.0, 300.0, 400.0, 500.0])
    level = np.array([0.0, -20.0, 0.0, -0.5, 0.0])
    dips = [(200.0, 20.0), (400.0, 0.5), (450.0, 0.6)]
    peaks = [(150.0, 3.0), (300.0, 20.0), (480.0, 0.5)]
    anti, res, rise = interlaced_modes(dips, peaks, (freq, level))
    # the leading peak is dropped, of the two dips 400/450 the more prominent stays, and
    # the pair (450, 480) rises too little to count
    np.testing.assert_allclose(anti, [200.0])
    np.testing.assert_allclose(res, [300.0])
    assert rise[0] == pytest.approx(20.0)


# -- end to end on simulator sweeps ----------------------------------------------------------
def test_ideal_parameters_recovered_within_1_percent(ideal_cfg, ideal_fit):
    chain = ideal_cfg.plant.chain()
    par = ideal_fit.parameters
    assert par["motor_inertia"] == pytest.approx(chain.elements[0].inertia, rel=0.01)
    assert par["table_mass"] == pytest.approx(chain.elements[1].inertia, rel=0.01)
    assert par["stiffness"] == pytest.approx(chain.springs[0].stiffness, rel=0.01)
    assert par["motor_dead_time"] < 2e-6
    assert par["table_dead_time"] < 2e-6
    assert par["omega_comp"] > 1e6  # no extra current lag in the ideal plant
    assert ideal_fit.success


def check_paper_targets(fit, cfg) -> None:
    true = truth(cfg)
    der = fit.derived
    assert der["resonance_1"] == pytest.approx(true["resonance"], rel=0.02)
    assert der["antiresonance_1"] == pytest.approx(true["antiresonance"], rel=0.02)
    assert fit.rigid_mass == pytest.approx(true["rigid_mass"], rel=0.03)
    assert fit.omega_comp == pytest.approx(true["omega_comp"], rel=0.20)
    assert fit.parameters["motor_dead_time"] == pytest.approx(true["motor_dead_time"], abs=50e-6)
    assert fit.parameters["table_dead_time"] == pytest.approx(true["table_dead_time"], abs=50e-6)


def test_paper2016_first_modes_mass_and_lags(paper_cfg, paper_fit):
    check_paper_targets(paper_fit, paper_cfg)
    assert truth(paper_cfg)["resonance"] == pytest.approx(355.0, rel=1e-6)
    assert truth(paper_cfg)["antiresonance"] == pytest.approx(321.0, rel=1e-6)
    # the 376 and 432 Hz modes were found and given higher-mode factors
    np.testing.assert_allclose(paper_fit.resonances[1:], [376.0, 432.0], rtol=0.01)


def test_heavier_stage_converges_to_its_own_truth(heavy_cfg, heavy_fit, paper_fit):
    check_paper_targets(heavy_fit, heavy_cfg)
    assert heavy_fit.rigid_mass == pytest.approx(1.3 * paper_fit.rigid_mass, rel=0.02)


def test_uncertainties_are_finite_where_free_and_nan_on_bounds(paper_fit, ideal_fit):
    for name in ("motor_inertia", "table_mass", "stiffness", "omega_comp", "motor_dead_time"):
        sigma = paper_fit.uncertainties[name]
        assert 0 < sigma < 0.05 * abs(paper_fit.parameters[name])
    assert math.isnan(ideal_fit.uncertainties["omega_comp"])  # τ = 0 is on its bound
    assert ideal_fit.parameters["omega_comp"] == math.inf or ideal_fit.parameters[
        "omega_comp"] > 1e6
    assert 0 < paper_fit.derived_uncertainties["rigid_mass"] < 1.0
    assert paper_fit.bands[-1].n_bins == int(paper_fit.frf.in_band.sum())


def test_chain_model_recovers_the_four_mass_plant(paper_cfg, paper_sweep):
    fit = identify(paper_sweep, machine_for(paper_cfg), model="chain", n_masses=4)
    plant = paper_cfg.plant.chain()
    par = fit.parameters
    assert par["motor_inertia"] == pytest.approx(plant.elements[0].inertia, rel=0.03)
    assert par["mass_1"] == pytest.approx(plant.elements[1].inertia, rel=0.03)
    assert par["stiffness_1"] == pytest.approx(plant.springs[0].stiffness, rel=0.03)
    np.testing.assert_allclose(fit.resonances, plant.resonance_frequencies(), rtol=0.01)
    np.testing.assert_allclose(fit.antiresonances, plant.antiresonance_frequencies(),
                               rtol=0.01)
    assert fit.resonances.size == 3  # all modes in the mechanics, no extra factors
    stage = fit.to_stage()
    assert stage.rigid_mass == pytest.approx(plant.rigid_mass(), rel=0.03)
    chain = fit.to_chain()
    assert chain.n_elements == 4
    assert chain.table_index == 1


def test_fit_refuses_more_masses_than_the_frf_shows(paper_cfg, paper_sweep, ideal_cfg):
    frf = estimate_frf(paper_sweep, machine_for(paper_cfg))
    with pytest.raises(ValueError, match=r"3 antiresonance/resonance pair.* 4 are needed"):
        fit_frf(frf, machine_for(paper_cfg), model="chain", n_masses=5)
    with pytest.raises(ValueError, match="model must be 'dual', 'chain' or 'auto'"):
        fit_frf(frf, machine_for(paper_cfg), model="triple")
    with pytest.raises(ValueError, match="dual-inertia model has 2 masses"):
        fit_frf(frf, machine_for(paper_cfg), n_masses=3)
    below = estimate_frf(paper_sweep, machine_for(paper_cfg), max_frequency=250.0)
    with pytest.raises(ValueError, match="no antiresonance followed by a resonance"):
        fit_frf(below, machine_for(paper_cfg))


# -- machine file ---------------------------------------------------------------------------
GOOD_MACHINE = """\
[drive]
torque_constant = 0.55          # N·m/A
screw_lead = 0.010              # m per revolution
current_loop_bandwidth = 4000.0 # rad/s, design value
"""


def test_machine_file_reads_catalog(tmp_path):
    path = tmp_path / "machine.toml"
    path.write_text(GOOD_MACHINE + "[encoders]\nmotor_counts_per_rev = 131072\n"
                    "linear_resolution = 20e-9\n[signals]\nsample_period = 50e-6\n")
    machine = load_machine(path)
    assert machine.torque_constant == 0.55
    assert math.isclose(machine.R, 0.010 / (2 * math.pi))
    assert machine.encoders.motor_counts_per_rev == 131072
    assert machine.signals.sample_period == 50e-6
    assert machine.source == str(path)
    ideal = tmp_path / "ideal.toml"
    ideal.write_text(GOOD_MACHINE.replace("4000.0", "inf"))
    assert load_machine(ideal).omega_cc == math.inf


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (GOOD_MACHINE.replace("torque_constant = 0.55", "torque_constant = -0.55"),
         r"machine.toml: drive.torque_constant: Input should be greater than 0"),
        (GOOD_MACHINE.replace("screw_lead = 0.010 ", ""),
         r"machine.toml: drive.screw_lead: required key is missing"),
        (GOOD_MACHINE + "torque_constnat = 1.0\n",
         r"machine.toml: drive.torque_constnat: unknown key"),
        (GOOD_MACHINE.replace("0.55", '"0.55 Nm/A"'),
         r"machine.toml: drive.torque_constant: .*number"),
        (GOOD_MACHINE + "[encoders]\nmotor_counts_per_rev = 0\n",
         r"machine.toml: encoders.motor_counts_per_rev: Input should be greater than 0"),
        ("[drive\n", r"machine.toml: invalid TOML"),
        ("", r"machine.toml: drive: required key is missing"),
    ],
)
def test_machine_file_errors_name_file_and_key(tmp_path, text, message):
    path = tmp_path / "machine.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_machine(path)


def test_missing_machine_file(tmp_path):
    with pytest.raises(ValueError, match=r"nowhere.toml: machine file not found"):
        load_machine(tmp_path / "nowhere.toml")


# -- stage file ------------------------------------------------------------------------------
def test_stage_file_round_trip(tmp_path, paper_fit):
    path = save_stage(paper_fit, tmp_path / "stage.toml", sweep="sweep.parquet")
    stage = load_stage(path, paper_fit.machine)
    assert stage == paper_fit.to_stage()  # floats written as repr: exact
    content = read_stage_file(path)
    assert content.uncertainties["motor_dead_time"] == paper_fit.uncertainties["motor_dead_time"]
    assert math.isnan(content.uncertainties["motor_damping"]) == math.isnan(
        paper_fit.uncertainties["motor_damping"])
    assert content.identification["sweep"] == "sweep.parquet"
    assert content.identification["parameters"] == paper_fit.parameters
    assert content.catalog["current_loop_bandwidth"] == 4000.0
    chain = content.chain()
    np.testing.assert_allclose(chain.resonance_frequencies(),
                               paper_fit.to_chain().resonance_frequencies(), rtol=1e-12)
    assert make_observer("medob", stage, sample_period=DT).delay == pytest.approx(0.75e-3)
    assert not list(tmp_path.glob(".*tmp"))  # the atomic write left nothing behind


def test_stage_file_of_ideal_fit_keeps_infinite_bandwidths(tmp_path, ideal_fit):
    path = save_stage(ideal_fit, tmp_path / "ideal.toml")
    stage = load_stage(path)
    assert stage.omega_cc == math.inf
    assert stage.omega_comp == ideal_fit.parameters["omega_comp"]


def test_stage_file_refused_with_a_different_machine(tmp_path, paper_fit):
    path = save_stage(paper_fit, tmp_path / "stage.toml")
    other = machine_from_dict({"drive": {"torque_constant": 0.55, "screw_lead": LEAD,
                                         "current_loop_bandwidth": 4000.0}}, "other.toml")
    with pytest.raises(ValueError, match=r"stage.toml: catalog.torque_constant = 0.4 disagrees"
                                         r" with other.toml machine file"):
        load_stage(path, other)
    faster = machine_from_dict({"drive": {"torque_constant": 0.4, "screw_lead": LEAD,
                                          "current_loop_bandwidth": 5000.0}})
    with pytest.raises(ValueError, match=r"catalog\.current_loop_bandwidth"):
        load_stage(path, faster)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda s: s.replace("[stage]\n", "[stage]\ntable_mas = 1.0\n"),
         r"stage.table_mas: unknown key"),
        (lambda s: s.replace("\ntable_mass = ", "\ntable_mas = "),
         r"stage.table_mass: required key is missing"),
        (lambda s: s.replace('format = "cutforce-stage"', 'format = "other"'),
         r"format: expected 'cutforce-stage'"),
        (lambda s: s.replace("motor_dead_time = 0", "motor_dead_time = -0"),
         r"lag.motor_dead_time"),
        (lambda s: s.replace("[catalog]", "[katalog]"), r"catalog: required key is missing"),
    ],
)
def test_stage_file_errors_name_file_and_key(tmp_path, paper_fit, edit, message):
    path = save_stage(paper_fit, tmp_path / "stage.toml")
    path.write_text(edit(path.read_text()))
    with pytest.raises(ValueError, match=message):
        load_stage(path)


# -- command line ----------------------------------------------------------------------------
def test_cli_identify_end_to_end(tmp_path, paper_cfg, paper_sweep):
    sweep = save_trace(paper_sweep, tmp_path / "sweep.parquet")
    machine = tmp_path / "machine.toml"
    machine.write_text("[drive]\ntorque_constant = 0.40\nscrew_lead = 0.005\n"
                       "current_loop_bandwidth = 4000.0\n[signals]\nsample_period = 50e-6\n")
    out, plot = tmp_path / "stage.toml", tmp_path / "fit.png"
    result = CliRunner().invoke(cli.main, ["identify", str(sweep), "--machine", str(machine),
                                           "-o", str(out), "--plot", str(plot),
                                           "--tooth-pass", "60,400"])
    assert result.exit_code == 0, result.output + result.stderr
    assert "motor_dead_time" in result.output
    # the model is chosen by validation, and the verdict says which, why, and what is off
    check = identify_stage(paper_sweep, load_machine(machine))
    label = check.fit.spec.label()
    assert f"verdict: model {label} — " in result.output
    assert "validation error" in result.output
    for candidate in check.candidates:
        assert candidate.label in result.output
    assert "verdict: residual per octave" in result.output
    assert "σ structure" in result.output
    # paper2016 resonates at 321-432 Hz, inside the tooth-pass range given
    assert "warning [tooth-pass-resonance]" in result.output
    stage = load_stage(out, load_machine(machine))
    lumped = check.to_stage()
    assert stage.motor_inertia == pytest.approx(lumped.motor_inertia, rel=1e-9)
    assert stage.table_dead_time == pytest.approx(lumped.table_dead_time, rel=1e-9)
    text = out.read_text(encoding="utf-8")
    assert f'model_label = "{label}"' in text
    assert "tooth-pass-resonance" in text
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_identify_bad_input_exits_1_with_one_line(tmp_path, paper_sweep):
    sweep = save_trace(paper_sweep.slice(0, 200), tmp_path / "short.csv")
    # the sweep's first 0.2 s, as a truncated export holds it: the FRF cannot resolve modes
    head = save_trace(paper_sweep.slice(0, 4000), tmp_path / "head.csv")
    machine = tmp_path / "machine.toml"
    machine.write_text(GOOD_MACHINE)
    paper_machine = tmp_path / "paper.toml"  # the lead that logged the sweep
    paper_machine.write_text(GOOD_MACHINE.replace("screw_lead = 0.010", "screw_lead = 0.005"))
    runner = CliRunner()
    for args, message in (
        ([str(sweep), "--machine", str(tmp_path / "none.toml")], "machine file not found"),
        ([str(sweep), "--machine", str(machine)], "at least 256 are needed"),
        ([str(head), "--machine", str(paper_machine)], "head.csv: 0.2 s of sweep give segments of"
         " 512 samples (at most a quarter of it) and a resolution of 39.1 Hz, too coarse"),
        ([str(tmp_path / "none.parquet"), "--machine", str(machine)], "none.parquet"),
        ([str(sweep), "--machine", str(machine), "--masses", "3"], "needs --model chain"),
        ([str(sweep), "--machine", str(machine), "--model", "dual", "--masses", "3"],
         "needs --model chain"),
    ):
        result = runner.invoke(cli.main, ["identify", *args, "-o", str(tmp_path / "s.toml")])
        assert result.exit_code == 1, result.output
        assert result.stderr.startswith("error: ")
        assert message in result.stderr
        assert len(result.stderr.splitlines()) == 1
    assert not (tmp_path / "s.toml").exists()


def test_cli_identify_reads_a_mapped_cnc_export(tmp_path, paper_cfg, paper_sweep):
    export = tmp_path / "export.csv"
    columns = np.column_stack([paper_sweep.time, paper_sweep.current * 1e3,
                               paper_sweep.motor_angle, paper_sweep.table_position * 1e6])
    np.savetxt(export, columns, delimiter=",", header="t_s,iq_mA,enc_rad,pos_um",
               comments="", fmt="%.17g")
    machine = tmp_path / "machine.toml"
    machine.write_text(
        "[drive]\ntorque_constant = 0.40\nscrew_lead = 0.005\ncurrent_loop_bandwidth = 4000.0\n"
        '[signals]\ntime = "t_s"\ncurrent = { column = "iq_mA", scale = 1e-3 }\n'
        'motor_angle = "enc_rad"\ntable_position = { column = "pos_um", scale = 1e-6 }\n'
    )
    out = tmp_path / "stage.toml"
    result = CliRunner().invoke(cli.main, ["identify", str(export), "--machine", str(machine),
                                           "-o", str(out), "--model", "chain", "--masses", "4"])
    assert result.exit_code == 0, result.output + result.stderr
    assert "model chain fixed by --model" in result.output
    stage = load_stage(out, load_machine(machine))
    direct = identify(paper_sweep, machine_for(paper_cfg), model="chain", n_masses=4).to_stage()
    assert stage.motor_dead_time == pytest.approx(direct.motor_dead_time, rel=1e-6)
    assert stage.table_mass == pytest.approx(direct.table_mass, rel=1e-6)


def test_auto_model_takes_as_many_masses_as_the_sweep_shows(paper_cfg, paper_sweep, ideal_cfg):
    # paper2016 shows three antiresonance/resonance pairs (321/355, then the two higher
    # modes): auto fits a 4-mass chain, whose lumped stage keeps the physical inertia split
    auto = identify(paper_sweep, machine_for(paper_cfg), model="auto")
    assert auto.n_masses == 4
    truth = paper_cfg.plant.chain()  # scoring only
    stage = auto.to_stage()
    assert stage.motor_inertia == pytest.approx(truth.elements[0].inertia, rel=0.03)
    translational = sum(e.inertia for e in truth.elements[1:])
    assert stage.table_mass == pytest.approx(translational, rel=0.03)
    # the dual-inertia fit of the same sweep matches the first two modes with a distorted
    # split (its Mt is far from the table mass)
    dual = identify(paper_sweep, machine_for(paper_cfg), model="dual").to_stage()
    assert abs(dual.table_mass / translational - 1.0) > 0.2
    # one pair: auto is the dual-inertia model
    ideal_sweep = simulate(ideal_cfg, "sweep", seed=1, duration=6.0).without_truth()
    assert identify(ideal_sweep, machine_for(ideal_cfg), model="auto").n_masses == 2


def test_the_chosen_model_does_not_move_with_rounding_of_the_sweep():
    # 1e-12 (relative) on the current command is rounding, not data: with candidate fits
    # stopped after 30 evaluations and the lowest validation error deciding between
    # candidates 0.01 % apart, family-0-26's choice flipped between a first-order lag and a
    # fitted current loop (6 of 30 members flipped so)
    cfg = load_preset("family-0-26")
    sweep = simulate(cfg, "sweep", seed=0).without_truth()
    rng = np.random.default_rng(1)
    nudged = dataclasses.replace(
        sweep, current=sweep.current * (1.0 + 1e-12 * rng.standard_normal(sweep.current.size))
    )
    machine = catalog_machine(cfg)
    a, b = identify_stage(sweep, machine), identify_stage(nudged, machine)
    assert a.candidates[a.chosen].label == b.candidates[b.chosen].label
    for key in ("table_mass", "motor_dead_time", "table_dead_time", "lag_time_constant"):
        assert b.lumped[key] == pytest.approx(a.lumped[key], rel=1e-3), key


def _two_mass_frf(t_a: float, t_b: float, coherence: float = 1.0) -> FRF:
    # closed form: thrust on the motor mass, a damped spring to the table, both accelerations
    # behind their own dead times (no model of the package involved)
    f = np.arange(1, 2049) * 0.6
    s = 2j * np.pi * f
    m1, m2, k, c = 300.0, 150.0, 3e8, 3e3
    spring = c * s + k
    det = (m1 * s**2 + spring) * (m2 * s**2 + spring) - spring**2
    motor = s**2 * (m2 * s**2 + spring) / det * np.exp(-s * t_a)
    table = s**2 * spring / det * np.exp(-s * t_b)
    ones = np.full(f.size, coherence)
    return FRF(f, table, motor, ones, ones, (10.0, 1000.0), 5e-5, 16384, 20, 0.9)


@pytest.mark.parametrize(
    ("t_a", "t_b"), [(200e-6, 350e-6), (900e-6, 0.0), (150e-6, 1150e-6)]
)
def test_the_encoder_skew_is_the_phase_of_table_over_motor_below_the_first_mode(t_a, t_b):
    frf = _two_mass_frf(t_a, t_b)
    anti = math.sqrt(3e8 / 150.0) / (2 * math.pi)  # table held: motor-side antiresonance
    skew = encoder_skew(frf, anti)
    assert skew is not None
    assert skew.band[1] == pytest.approx(0.3 * anti)
    assert skew.value == pytest.approx(t_b - t_a, abs=2e-6)
    assert abs(skew.value - (t_b - t_a)) < skew.sigma
    # a band that holds no bin below the antiresonance measures nothing
    assert encoder_skew(dataclasses.replace(frf, band=(0.6 * anti, 1000.0)), anti) is None


def test_a_mode_near_the_top_of_the_band_does_not_move_the_table_dead_time():
    # family-0-5: a motor–screw torsion mode near 900 Hz and a nut mode above the 1 kHz
    # sweep; fitted freely, every candidate bought the misfit back with a table dead time
    # 400–660 µs (350 µs true) and the table mass came out 16 % heavy. The measured skew
    # contradicts the free fit by far more than 3σ, so every candidate holds it
    cfg = load_preset("family-0-5")
    ident = identify_stage(simulate(cfg, "sweep", seed=0).without_truth(), catalog_machine(cfg))
    true = true_lumped(cfg, catalog_machine(cfg))
    skew = ident.lumped["table_dead_time"] - ident.lumped["motor_dead_time"]
    assert skew == pytest.approx(true["table_dead_time"] - true["motor_dead_time"], abs=25e-6)
    measured = ident.frf.skew
    assert measured is not None
    assert measured.held
    assert measured.free - measured.value > 200e-6  # what the free fit made of it
    assert skew == pytest.approx(measured.value, abs=1e-6)
    assert ident.lumped["table_mass"] == pytest.approx(true["table_mass"], rel=0.05)
    for key in ("table_mass", "table_dead_time"):
        assert abs(ident.lumped[key] - true[key]) <= 2 * ident.uncertainties[key], key
    assert "every fit holds the measured skew" in verdict(ident).lines()[1]
