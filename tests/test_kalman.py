"""Kalman force observer: analytic recovery, equivalence, noise floor, and the virtual machine.

Tiers (style.md 7): exact synthetic traces of a known 3-mass chain
(``tests/synthetic_bench.py``, an implementation independent of the filter's);
streaming equivalence; and end-to-end on ``paper2016`` through the whole chain a user runs:
sweep → identification (4-mass chain fit) → idling runs → friction map → cut → estimate →
dynamometer comparison. The estimator never sees ``cfg.plant``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st
from synthetic_bench import BenchPlant, FrictionCurve, back_and_forth, simulate_bench

from cutforce.estimation import EstimatorSettings, build_friction_map
from cutforce.evaluation import comparison_filter, error_std
from cutforce.identification import identify
from cutforce.machine import machine_from_dict
from cutforce.models import Element, MultiMassChain, Spring
from cutforce.observers import OBSERVERS, KalmanObserver, make_observer, shift_signal
from cutforce.observers.kalman import (
    build_model,
    error_system,
    harmonic_frequencies,
    nominal_chain,
    response,
    steady_state_gain,
)
from cutforce.simulation import load_preset, simulate
from cutforce.stage import StageParameters
from cutforce.studies.bandwidth import sine_phasor

JR, MT, MS, KR, KS, LEAD, KT = 7.1e-5, 25.0, 1.5, 1.0e8, 8.0e6, 0.005, 0.64
DT = 50e-6
FINE = 10
OMEGA_CC, OMEGA_COMP = 4000.0, 6000.0
# motor, table (encoder and load), and a structure on the table: modes at 321 and 405 Hz
CHAIN3 = MultiMassChain(
    (Element("rotary", JR, name="motor"), Element("translational", MT, name="table"),
     Element("translational", MS, name="structure")),
    (Spring(KR, 2700.0), Spring(KS, 150.0)),
    LEAD, table_index=1, load_index=1,
)
LAGGED = BenchPlant(CHAIN3, KT, omega_cc=OMEGA_CC, omega_comp=OMEGA_COMP,
                    motor_dead_time=0.7e-3, table_dead_time=0.3e-3)
QUANTIZED = dataclasses.replace(LAGGED, motor_resolution=2 * np.pi / 2**17,
                                table_resolution=20e-9)
STAGE = StageParameters(
    torque_constant=KT, screw_lead=LEAD, motor_inertia=JR, table_mass=MT + MS, stiffness=KR,
    omega_cc=OMEGA_CC, omega_comp=OMEGA_COMP, motor_dead_time=0.7e-3, table_dead_time=0.3e-3,
    source="bench truth",
)
SPEEDS = (1000.0, 2000.0, 4000.0, 7000.0, 10000.0, 12000.0)


def kalman(**options) -> KalmanObserver:
    obs = make_observer("kalman", STAGE, chain=options.pop("chain", CHAIN3), **options)
    assert isinstance(obs, KalmanObserver)
    return obs


def sine_load(n: int, frequency: float, amplitude: float = 10.0) -> np.ndarray:
    t = np.arange(n * FINE) * DT / FINE
    return amplitude * np.sin(2 * np.pi * frequency * t)


def fitted_ratio(est, frequency: float, amplitude: float, sel: slice) -> complex:
    """Estimate phasor / applied phasor; the bench's fine-step hold lags by h/2."""
    t = est.time[sel] - DT / FINE / 2
    basis = np.column_stack([np.sin(2 * np.pi * frequency * t),
                             np.cos(2 * np.pi * frequency * t)])
    (a, b), *_ = np.linalg.lstsq(basis, est.force[sel], rcond=None)
    return complex(a, b) / amplitude / np.sinc(frequency * DT / FINE)


# -- model and design -----------------------------------------------------------------------
def test_model_contains_the_exact_chain_and_current_lags():
    model = build_model(CHAIN3, KT, DT, omega_cc=OMEGA_CC, omega_comp=OMEGA_COMP)
    assert model.n_states == 2 * 3 + 2 + 1
    poles = np.log(np.linalg.eigvals(model.A).astype(complex)) / DT  # z = e^{sT}
    flexible = np.sort(np.abs(poles.imag[poles.imag > 1.0])) / (2 * np.pi)
    np.testing.assert_allclose(flexible, CHAIN3.resonance_frequencies(), rtol=1e-3)  # damped
    assert np.sort(-poles.real)[-2:] == pytest.approx([OMEGA_CC, OMEGA_COMP], rel=1e-9)
    assert model.force_input[model.force_index] == 1.0  # first-order hold: F gains w_k
    # a force held over one step moves the table (free for ω·T ≪ 1) by about −F T²/(2 M_t)
    x = model.A[:, model.force_index]
    assert x[1] == pytest.approx(-DT**2 / (2 * MT), rel=1e-2)


def test_design_response_is_one_at_dc_and_minus_3db_at_the_cutoff():
    obs = kalman(cutoff=1500.0)
    f = np.array([0.0, 10.0, 1500.0, 4000.0])
    t = response(obs._system, f, DT)
    assert t[0] == pytest.approx(1.0, abs=1e-12)
    assert abs(t[2]) == pytest.approx(1 / math.sqrt(2), rel=1e-4)
    grid = np.geomspace(1.0, 9000.0, 2000)
    assert np.max(np.abs(response(obs._system, grid, DT))) < 1.0 + 1e-6  # no peaking
    _, sos = scipy.signal.sosfreqz(obs.lpf_sos, worN=grid, fs=1 / DT)
    np.testing.assert_allclose(sos, response(obs._system, grid, DT), atol=1e-9)
    np.testing.assert_allclose(obs.design_response(f), t / np.sinc(f * DT) ** 2)
    assert 0 < obs.lpf_group_delay < 1e-3


def test_error_system_matches_a_direct_simulation_of_model_and_filter():
    model = build_model(CHAIN3, KT, DT, omega_cc=OMEGA_CC, omega_comp=OMEGA_COMP)
    kf = steady_state_gain(model, 5.0, (1e-5, 6e-9), current_noise=0.01)
    rng = np.random.default_rng(7)
    n = 400
    force = np.r_[0.0, np.cumsum(rng.normal(size=n - 1))]  # F[k] = F[k-1] + w[k-1], at rest
    x, xh, out = np.zeros(model.n_states), np.zeros(model.n_states), [0.0]
    for k in range(1, n):
        x = model.A @ x + model.force_input * (force[k] - force[k - 1])  # x = A x + G_F w
        xh = kf.a_bar @ xh + kf.gain @ (model.C @ x)  # x̂ = Ā x̂ + L y
        out.append(model.force_row @ xh)  # F̂ = h x̂
    assert x[model.force_index] == pytest.approx(force[-1])
    sys = error_system(model, kf)
    expect = scipy.signal.dlsim((sys.A, sys.B, sys.C, sys.D, DT), force)[1][:, 0]
    np.testing.assert_allclose(out, expect, atol=1e-9 * np.max(np.abs(force)))


# -- analytic recovery (no noise) ----------------------------------------------------------
@pytest.mark.parametrize("frequency", [40.0, 330.0, 900.0])
def test_sine_load_is_recovered_with_the_design_response(frequency):
    n = 3000
    run = simulate_bench(LAGGED, DT, n, fine_steps=FINE, load=sine_load(n, frequency))
    obs = kalman(cutoff=1500.0)
    ratio = fitted_ratio(obs.estimate(run.trace), frequency, 10.0, slice(600, n))
    design = complex(obs.design_response(np.array([frequency]))[0])
    assert abs(ratio / design - 1.0) < 1e-4  # 1/sinc² alone would be 9e-4 at 330 Hz


def test_step_load_is_recovered():
    n = 3000
    load = np.zeros(n * FINE)
    load[1200 * FINE + 3 :] = 25.0  # between samples
    run = simulate_bench(LAGGED, DT, n, fine_steps=FINE, load=load)
    obs = kalman(cutoff=1500.0)
    est = obs.estimate(run.trace)
    assert np.max(np.abs(est.force[obs.startup_samples : 1200])) < 1e-9
    assert est.force[-1] == pytest.approx(25.0, abs=1e-4)
    d = obs.delay_samples
    ref = np.zeros(n)
    ref[d:] = scipy.signal.sosfilt(obs.lpf_sos, shift_signal(run.trace.force_true, d)[d:])
    err = np.abs(est.force - ref)
    assert np.max(err[d:]) < 0.05 * 25.0  # the step inside a sample is not a ramp
    assert np.max(err[1300:]) < 1e-3


def test_harmonic_model_tracks_its_frequencies_exactly():
    obs = kalman(cutoff=100.0, spindle_speed=7000.0, flutes=2, harmonics=2)
    f_h = harmonic_frequencies(7000.0, 2, 2)
    np.testing.assert_allclose(f_h, [233.333333, 466.666667], rtol=1e-6)
    # internal model: a continuous sine at ω_h is tracked exactly (T(z) is sinc²(fT) there,
    # as the samples of the first-order-hold force are not the sine)
    np.testing.assert_allclose(obs.design_response(f_h), 1.0, atol=1e-4)
    plain = kalman(cutoff=100.0)
    assert abs(plain.design_response(f_h[0])) < 0.5  # 0.42: well above a 100 Hz design
    n = 6000
    run = simulate_bench(LAGGED, DT, n, fine_steps=FINE, load=sine_load(n, f_h[0]))
    ratio = fitted_ratio(obs.estimate(run.trace), f_h[0], 10.0, slice(4000, n))
    assert abs(ratio - 1.0) < 1e-3


# -- noise floor ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def feed_run():
    ref = back_and_forth(DT, 0.0, 0.006, 0.01, 1.0, dwell=0.01)
    return simulate_bench(QUANTIZED, DT, ref.position.size, fine_steps=5, reference=ref).trace


def test_noise_floor_is_far_below_medob_at_the_same_bandwidth(feed_run):
    bandwidth = 1000.0
    medob = make_observer("medob", STAGE, cutoff=bandwidth / math.sqrt(math.sqrt(2) - 1))
    obs = kalman(cutoff=bandwidth)
    assert abs(medob.design_response(bandwidth)) == pytest.approx(1 / math.sqrt(2), rel=2e-2)
    sel = slice(3000, 7000)  # 0.2 s at the constant feed of 10 mm/s, no load
    spread = {}
    for name, o in (("medob", medob), ("kalman", obs)):
        f = o.estimate(feed_run).force[sel]
        spread[name] = (np.std(f), np.std(comparison_filter(f, DT)))
    assert spread["kalman"][0] * 100 < spread["medob"][0], spread  # measured ~400x
    assert spread["kalman"][1] * 10 < spread["medob"][1], spread  # 400 Hz filtered, ~25x


# -- streaming equivalence and friction --------------------------------------------------------
@pytest.fixture(scope="module")
def moving_setup():
    grid = np.arange(-0.002, 0.008, 1e-5)
    curve = FrictionCurve(grid[0], 1e-5, 30 + 5 * np.sin(2 * np.pi * grid / LEAD),
                          -(25 + 4 * np.cos(2 * np.pi * grid / LEAD)))
    plant = dataclasses.replace(QUANTIZED, friction_motor_share=0.4)
    ref = back_and_forth(DT, 0.0, 0.004, 0.02, 1.0, dwell=0.01)
    runs = [simulate_bench(plant, DT, ref.position.size, fine_steps=5, reference=ref,
                           friction=curve, run=r + 1).trace for r in range(2)]
    maps = {m: build_friction_map(runs, STAGE, EstimatorSettings(m), discard=0,
                                  **({"chain": CHAIN3} if m == "kalman" else {}))
            for m in ("kalman", "medob")}
    n = runs[0].time.size
    load = np.repeat(8.0 * np.sin(2 * np.pi * 150.0 * runs[0].time), 5)
    cut = simulate_bench(plant, DT, n, fine_steps=5, reference=ref, friction=curve,
                         load=load).trace
    return maps, cut


@settings(max_examples=25, deadline=None)
@given(cuts=st.lists(st.integers(min_value=0, max_value=6000), max_size=12))
def test_any_chunking_equals_batch(moving_setup, cuts):
    maps, trace = moving_setup
    obs = kalman(friction=maps["kalman"])
    batch = obs.estimate(trace)
    obs.reset()
    edges = [0, *sorted(c % len(trace) for c in cuts), len(trace)]
    parts, valid = [], []
    for a, b in itertools.pairwise(edges):
        parts.append(obs.process(trace.current[a:b], trace.motor_angle[a:b],
                                 trace.table_position[a:b]))
        valid.append(obs.valid_)
    np.testing.assert_array_equal(np.concatenate(parts), batch.force)  # bit-exact
    np.testing.assert_array_equal(np.concatenate(valid), batch.valid)
    assert obs.samples_processed == len(trace)


def test_friction_map_must_come_from_this_observer(moving_setup):
    maps, trace = moving_setup
    errors = {}
    for name, fmap in maps.items():
        est = kalman(friction=fmap).estimate(trace)
        start = est.time[np.flatnonzero(est.valid)[0]]
        errors[name] = error_std(est, (start + 0.02, start + 0.1))
    assert errors["kalman"] < 0.5, errors
    # 40 % of the friction acts on the motor, which the filter mostly does not see as force
    assert errors["medob"] > 3 * errors["kalman"], errors


# -- interface ----------------------------------------------------------------------------------
def test_registered_and_defaults():
    assert OBSERVERS["kalman"] is KalmanObserver
    obs = make_observer("kalman", STAGE)  # no chain: the stage's own dual-inertia chain
    assert obs.chain == nominal_chain(STAGE)
    assert obs.chain.n_elements == 2
    assert obs.delay_samples == 14
    assert obs.delay == pytest.approx(0.7e-3)
    assert (obs.alignment.current_shift, obs.alignment.motor_shift,
            obs.alignment.table_shift) == (14, 0, 8)
    plain = make_observer("kalman", STAGE, lag_compensation=False, chain=CHAIN3)
    assert plain.delay == 0.0
    assert plain.model.n_states == 7  # no current-lag states
    assert "3 masses" in repr(kalman())


def test_estimate_fields_delay_and_startup():
    n = 600
    run = simulate_bench(LAGGED, DT, n, fine_steps=FINE, load=sine_load(n, 100.0))
    obs = kalman()
    est = obs.estimate(run.trace)
    assert est.method == "kalman"
    assert len(est) == n
    np.testing.assert_allclose(est.time, run.trace.time - 14 * DT)
    np.testing.assert_array_equal(est.force_measured[14:], run.trace.force_measured[:-14])
    assert not est.valid[: obs.startup_samples].any()
    assert est.valid[obs.startup_samples :].all()
    np.testing.assert_array_equal(est.lpf_sos, obs.lpf_sos)


def test_reset_forgets_history():
    n = 500
    run = simulate_bench(LAGGED, DT, n, fine_steps=FINE, load=sine_load(n, 200.0))
    obs = kalman()
    first = obs.estimate(run.trace).force
    obs.process(run.trace.current[:77], run.trace.motor_angle[:77],
                run.trace.table_position[:77])
    obs.reset()
    again = obs.process(run.trace.current, run.trace.motor_angle, run.trace.table_position)
    np.testing.assert_array_equal(first, again)


@pytest.mark.parametrize(("options", "match"), [
    ({"cutoff": 6000.0}, "cutoff must lie in"),
    ({"order": 3}, "order must be 1 or 2"),
    ({"table_resolution": 0.0}, "encoder resolutions must be positive"),
    ({"current_noise": -1.0}, "current_noise must be >= 0"),
    ({"harmonics": 2}, "harmonics need spindle_speed and flutes"),
    ({"chain": dataclasses.replace(CHAIN3, screw_lead=0.01)}, "screw_lead 0.01 m differs"),
    ({"sample_period": 0.0}, "sample_period must be positive"),
])
def test_bad_options_are_refused(options, match):
    with pytest.raises(ValueError, match=match):
        kalman(**options)


def test_wrong_inputs_are_refused():
    obs = kalman()
    with pytest.raises(ValueError, match="equal length"):
        obs.process(np.zeros(3), np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="stiffness is not known"):
        make_observer("kalman", STAGE.replace(stiffness=None))


# -- the virtual machine paper2016, end to end ----------------------------------------------
@pytest.fixture(scope="module")
def paper():
    """Preset, identified stage and 4-mass chain: what a user has after the sweep."""
    cfg = load_preset("paper2016")
    machine = machine_from_dict({"drive": {"torque_constant": cfg.nominal.torque_constant,
                                           "screw_lead": cfg.nominal.screw_lead,
                                           "current_loop_bandwidth": cfg.nominal.omega_cc}})
    fit = identify(simulate(cfg, "sweep", seed=1).without_truth(), machine, model="chain",
                   n_masses=4)
    return cfg, fit.to_stage(), fit.to_chain()


@pytest.fixture(scope="module")
def paper_runs(paper):
    """Per speed: five idling runs (without truth) and the cutting run 6."""
    cfg = paper[0]
    return {n: ([simulate(cfg, "idle", spindle_speed=n, run=k).without_truth()
                 for k in range(1, 6)], simulate(cfg, "cut", spindle_speed=n, run=6))
            for n in SPEEDS}


def paper_error(stage, runs, method: str, **options) -> float:
    idle, cut = runs
    fmap = build_friction_map(idle, stage, EstimatorSettings(method), discard=2, **options)
    est = make_observer(method, stage, friction=fmap, **options).estimate(cut.without_truth())
    return error_std(est, tuple(cut.meta.extra["cut_window"]))  # against the dynamometer


def test_paper2016_spindle_sweep_meets_the_targets(paper, paper_runs):
    _, stage, chain = paper
    kf = {n: paper_error(stage, paper_runs[n], "kalman", chain=chain) for n in SPEEDS}
    medob = {n: paper_error(stage, paper_runs[n], "medob") for n in (10000.0, 12000.0)}
    assert all(e <= 2.0 for e in kf.values()), kf  # measured 0.91 ... 1.65 N
    assert kf[10000.0] < medob[10000.0], (kf, medob)  # 0.99 vs 1.37 N
    assert kf[12000.0] < medob[12000.0], (kf, medob)  # 1.02 vs 2.15 N


def test_paper2016_robust_to_ten_percent_errors_in_each_mass_and_stiffness(paper, paper_runs):
    _, stage, chain = paper
    runs = paper_runs[7000.0]
    base = paper_error(stage, runs, "kalman", chain=chain)
    costs = {}
    for i, factor in itertools.product(range(chain.n_elements), (0.9, 1.1)):
        el = list(chain.elements)
        el[i] = dataclasses.replace(el[i], inertia=el[i].inertia * factor)
        wrong = dataclasses.replace(chain, elements=tuple(el))
        costs[f"mass {i} x{factor}"] = paper_error(stage, runs, "kalman", chain=wrong) - base
    for i, factor in itertools.product(range(chain.n_elements - 1), (0.9, 1.1)):
        sp = list(chain.springs)
        sp[i] = dataclasses.replace(sp[i], stiffness=sp[i].stiffness * factor)
        wrong = dataclasses.replace(chain, springs=tuple(sp))
        costs[f"spring {i} x{factor}"] = paper_error(stage, runs, "kalman", chain=wrong) - base
    assert max(costs.values()) < 1.0, costs  # measured at most ~0.2 N


def bandwidth_deviation(cfg, stage, chain, frequencies, speed=None) -> dict[float, float]:
    """|estimate/applied| over the design response [dB] under a 10 N sine load.

    With ``speed`` the load acts during the constant feed of that speed's idling trajectory
    and friction is compensated by a map from five idling runs (this observer's).
    """
    fmap, on_feed = None, {}
    if speed is not None:
        idle = [simulate(cfg, "idle", spindle_speed=speed, run=k).without_truth()
                for k in range(1, 6)]
        fmap = build_friction_map(idle, stage, EstimatorSettings("kalman"), discard=2,
                                  chain=chain)
        on_feed = {"spindle_speed": speed, "run": 6, "duration": cfg.trajectory.cut_duration}
    obs = make_observer("kalman", stage, chain=chain, friction=fmap)
    out = {}
    for f in frequencies:
        trace = simulate(cfg, "sine-load", sine_frequency=f, sine_amplitude=10.0, **on_feed)
        t0, t1 = trace.meta.extra["load_window"]
        start = 0.5 * (t0 + t1)
        stop = start + math.floor((t1 - start) * f) / f
        ref = (trace.time >= start) & (trace.time < stop)
        est = obs.estimate(trace.without_truth())
        sel = (est.time >= start) & (est.time < stop) & est.valid
        assert sel.sum() > 0.9 * ref.sum()
        ratio = (sine_phasor(est.time[sel], est.force[sel], f)
                 / sine_phasor(trace.time[ref], trace.force_measured[ref], f))
        out[f] = 20 * math.log10(abs(ratio / obs.design_response(np.array([f]))[0]))
    return out


BANDWIDTH_FREQUENCIES = (20.0, 100.0, 200.0, 300.0, 350.0, 376.0, 400.0, 432.0, 500.0, 600.0)


def test_paper2016_bandwidth_within_1db_of_design_on_the_feed(paper):
    cfg, stage, chain = paper
    dev = bandwidth_deviation(cfg, stage, chain, BANDWIDTH_FREQUENCIES, speed=7000.0)
    assert max(abs(v) for v in dev.values()) < 1.0, dev  # measured <= 0.7 dB (MEDOB 12 dB)


@pytest.mark.xfail(strict=True, reason="the held table sticks: friction carries most of the"
                   " sine load, which no estimator from I, θ_m, x_t can see (MEDOB alike)")
def test_paper2016_bandwidth_within_1db_of_design_on_the_held_table(paper):
    cfg, stage, chain = paper
    dev = bandwidth_deviation(cfg, stage, chain, (20.0, 200.0, 400.0, 600.0))
    assert max(abs(v) for v in dev.values()) < 1.0, dev  # measured -6 ... -18 dB
