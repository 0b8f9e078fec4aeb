"""Observers on exact synthetic traces: analytic recovery, equivalence, lag compensation."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st
from synthetic_bench import (
    BenchPlant,
    FrictionCurve,
    back_and_forth,
    simulate_bench,
    triangle_average,
)

from cutforce.estimation import build_friction_map
from cutforce.evaluation import error_std
from cutforce.models import Element, MultiMassChain, Spring
from cutforce.observers import (
    ForceEstimate,
    alignment,
    current_response_model,
    make_observer,
    shift_signal,
)
from cutforce.stage import StageParameters

JR, MT, KR, LEAD, KT = 7.1e-5, 25.0, 1.0e8, 0.005, 0.64
DT = 50e-6
FINE = 10
OMEGA_CC, OMEGA_COMP = 4000.0, 6000.0
CHAIN = MultiMassChain(
    (Element("rotary", JR, name="motor"), Element("translational", MT, name="table")),
    (Spring(KR, 2700.0),),  # spring damping is internal: Eq. (6) holds without it
    LEAD,
)
IDEAL = BenchPlant(CHAIN, KT)
LAGGED = BenchPlant(CHAIN, KT, omega_cc=OMEGA_CC, omega_comp=OMEGA_COMP,
                    motor_dead_time=0.7e-3, table_dead_time=0.3e-3)


def stage_for(plant: BenchPlant) -> StageParameters:
    return StageParameters(
        torque_constant=KT, screw_lead=LEAD, motor_inertia=JR, table_mass=MT, stiffness=KR,
        omega_cc=plant.omega_cc, omega_comp=plant.omega_comp,
        current_dead_time=plant.current_dead_time, motor_dead_time=plant.motor_dead_time,
        table_dead_time=plant.table_dead_time, source="bench truth",
    )


def sine_load(n: int, frequency: float, amplitude: float = 10.0) -> np.ndarray:
    t = np.arange(n * FINE) * DT / FINE
    return amplitude * np.sin(2 * np.pi * frequency * t)


def lpf_reference(obs, run) -> np.ndarray:
    """What the observer should output exactly: LPF{triangle mean of the total load}."""
    tri = triangle_average(run.total_load_fine, run.fine_steps)
    g = shift_signal(tri, obs.delay_samples)
    start = int(np.flatnonzero(np.isfinite(g))[0])
    out = np.full(g.shape, np.nan)
    zi = scipy.signal.sosfilt_zi(obs.lpf_sos) * g[start]
    out[start:-1] = scipy.signal.sosfilt(obs.lpf_sos, g[start:-1], zi=zi)[0]
    return out


def fitted_phasor(x: np.ndarray, t: np.ndarray, frequency: float) -> complex:
    """Least-squares complex amplitude of exp(j2πft) in x (sin convention: x = Im)."""
    basis = np.column_stack([np.sin(2 * np.pi * frequency * t), np.cos(2 * np.pi * frequency * t)])
    (a, b), *_ = np.linalg.lstsq(basis, x, rcond=None)
    return complex(a, b)  # a sin + b cos = Im{(a + jb) e^{jωt}}


# -- phase-lag pieces --------------------------------------------------------------------
def test_current_model_is_the_triangle_mean_of_the_continuous_response():
    model = current_response_model(OMEGA_CC, OMEGA_COMP, DT)
    a = np.array([[-OMEGA_CC, 0.0], [OMEGA_COMP, -OMEGA_COMP]])
    b = np.array([OMEGA_CC, 0.0])
    sub = 1000
    h = DT / sub
    phi = scipy.linalg.expm(a * h)
    gam = np.linalg.solve(a, (phi - np.eye(2)) @ b)
    w = np.random.default_rng(3).normal(size=5)
    xi, states, y = np.zeros(2), [np.zeros(2)], []
    for value in w:
        for _ in range(sub):
            y.append(0.5 * xi[1])
            xi = phi @ xi + gam * value
            y[-1] += 0.5 * xi[1]  # trapezoid over the sub-step
        states.append(xi.copy())
    y = np.array(y)
    tau = (np.arange(y.size) + 0.5) * h
    sel = (tau > 2 * DT) & (tau < 4 * DT)  # window around t_3
    weight = 1 - np.abs(tau[sel] - 3 * DT) / DT
    brute = np.sum(weight * y[sel]) / np.sum(weight)
    exact = model.r @ states[2] + model.g2 * w[2] + model.g1 * w[3]
    assert exact == pytest.approx(brute, abs=1e-6)


@pytest.mark.parametrize(("wcc", "wcomp"), [(math.inf, math.inf), (4000.0, math.inf),
                                            (4000.0, 6000.0)])
def test_current_model_has_unit_dc_gain(wcc, wcomp):
    m = current_response_model(wcc, wcomp, DT)
    assert m.r @ m.steady_state + m.g1 + m.g2 == pytest.approx(1.0, abs=1e-12)
    if m.n_states == 0:
        assert (m.g1, m.g2) == (0.5, 0.5)


def test_alignment_reproduces_the_paper_shifts():
    al = alignment(stage_for(LAGGED), DT)
    assert (al.current_shift, al.motor_shift, al.table_shift) == (14, 0, 8)
    obs = make_observer("medob", stage_for(LAGGED))
    assert obs.delay == pytest.approx(0.75e-3)
    assert make_observer("medob", stage_for(LAGGED), lag_compensation=False).delay == DT
    # dead times are rounded to whole samples
    odd = stage_for(LAGGED).replace(motor_dead_time=0.72e-3, table_dead_time=0.33e-3)
    al = alignment(odd, DT)
    assert (al.current_shift, al.motor_shift, al.table_shift, al.dead_samples) == (14, 0, 7, 14)


# -- analytic recovery -------------------------------------------------------------------
@pytest.mark.parametrize("plant", [IDEAL, LAGGED], ids=["ideal", "lagged"])
@pytest.mark.parametrize("frequency", [40.0, 330.0, 900.0])
def test_medob_recovers_a_sine_load_exactly(plant, frequency):
    n = 3000
    run = simulate_bench(plant, DT, n, fine_steps=FINE, load=sine_load(n, frequency))
    obs = make_observer("medob", stage_for(plant), lag_compensation=plant is LAGGED)
    est = obs.estimate(run.trace)
    expected = lpf_reference(obs, run)
    sel = slice(500, n - 1)
    np.testing.assert_allclose(est.force[sel], expected[sel], rtol=0, atol=1e-8)
    # against the true sine: design response (LPF · sinc² of the difference) times the
    # bench's own fine-step zero-order hold (delay h/2, gain sinc(f·h))
    h = DT / FINE
    t = est.time[sel] - h / 2
    measured = fitted_phasor(est.force[sel], t, frequency) / 10.0
    design = complex(obs.design_response(np.array([frequency]))[0]) * np.sinc(frequency * h)
    assert abs(measured - design) < 1e-4 * abs(design)


def test_medob_recovers_a_step_load_exactly():
    n = 2000
    load = np.zeros(n * FINE)
    load[800 * FINE + 3 :] = 25.0  # a step between samples
    run = simulate_bench(LAGGED, DT, n, fine_steps=FINE, load=load)
    obs = make_observer("medob", stage_for(LAGGED), order=1, cutoff=1500.0)
    est = obs.estimate(run.trace)
    expected = lpf_reference(obs, run)
    sel = slice(300, n - 1)
    np.testing.assert_allclose(est.force[sel], expected[sel], rtol=0, atol=1e-8)
    # and the step is where the sampled force says, delayed by `delay`
    ref = scipy.signal.sosfilt(obs.lpf_sos, shift_signal(run.trace.force_true,
                                                         obs.delay_samples)[obs.delay_samples:])
    assert np.max(np.abs(est.force[obs.delay_samples:-1] - ref[:-1])) < 0.5 * 25.0
    assert est.force[-1] == pytest.approx(25.0, rel=1e-6)


def test_dob_deviates_near_the_resonance_but_not_at_low_frequency():
    n = 4000
    ratios = {}
    for frequency in (20.0, 330.0):
        run = simulate_bench(IDEAL, DT, n, fine_steps=FINE, load=sine_load(n, frequency))
        for method in ("dob", "medob"):
            obs = make_observer(method, stage_for(IDEAL), lag_compensation=False)
            est = obs.estimate(run.trace)
            sel = slice(1000, n)
            phasor = fitted_phasor(est.force[sel], est.time[sel], frequency) / 10.0
            ratios[method, frequency] = abs(phasor / obs.design_response(frequency))
    assert ratios["medob", 330.0] == pytest.approx(1.0, abs=1e-4)  # bench ZOH: sinc(f·h)
    assert ratios["dob", 20.0] == pytest.approx(1.0, abs=0.02)
    assert abs(ratios["dob", 330.0] - 1.0) > 0.5


def test_thrust_misses_the_inertial_force():
    ref = back_and_forth(DT, 0.0, 0.004, 0.02, 2.0, dwell=0.02)
    n = ref.position.size
    run = simulate_bench(IDEAL, DT, n, fine_steps=FINE, reference=ref)  # no load at all
    stage = stage_for(IDEAL)
    thrust = make_observer("thrust", stage, lag_compensation=False).estimate(run.trace)
    medob = make_observer("medob", stage, lag_compensation=False).estimate(run.trace)
    assert np.max(np.abs(medob.force[medob.valid])) < 1e-7
    inertial = stage.rigid_mass * shift_signal(ref.acceleration, 1)
    sel = thrust.valid & np.isfinite(inertial)
    assert np.max(np.abs(thrust.force[sel])) > 0.5 * stage.rigid_mass * 2.0
    assert np.corrcoef(thrust.force[sel], inertial[sel])[0, 1] > 0.95


def test_viscous_terms_when_the_plant_has_damping_to_ground():
    damped = MultiMassChain(
        (Element("rotary", JR, 2e-4), Element("translational", MT, 400.0)), (Spring(KR, 2700.0),),
        LEAD,
    )
    plant = BenchPlant(damped, KT)
    ref = back_and_forth(DT, 0.0, 0.003, 0.02, 1.0, dwell=0.01)
    run = simulate_bench(plant, DT, ref.position.size, fine_steps=FINE, reference=ref)
    stage = stage_for(plant).replace(motor_damping=2e-4, table_damping=400.0)
    errors = {}
    for viscous in (False, True):
        est = make_observer("medob", stage, lag_compensation=False, viscous=viscous).estimate(
            run.trace)
        errors[viscous] = np.max(np.abs(est.force[est.valid]))
    assert errors[False] > 1.0  # (D_r/R² + C_t)·v ≈ 8 N at 20 mm/s
    assert errors[True] < 1e-3 * errors[False]


def test_lag_compensation_reduces_the_error_by_a_large_factor():
    n = 6000
    load = sum(sine_load(n, f, a) for f, a in ((90.0, 10.0), (233.0, 6.0), (340.0, 4.0)))
    quantized = dataclasses.replace(LAGGED, motor_resolution=2 * np.pi / 2**17,
                                    table_resolution=20e-9)
    for plant, factor in ((LAGGED, 300.0), (quantized, 3.0)):
        run = simulate_bench(plant, DT, n, fine_steps=FINE, load=load)
        errs = {}
        for comp in (True, False):
            est = make_observer("medob", stage_for(plant), lag_compensation=comp).estimate(
                run.trace)
            errs[comp] = error_std(est, (0.05, est.time[-1] - 0.01))
        assert errs[True] * factor < errs[False], errs


# -- streaming equivalence -----------------------------------------------------------------
@pytest.fixture(scope="module")
def moving_setup():
    grid = np.arange(-0.002, 0.008, 1e-5)
    curve = FrictionCurve(grid[0], 1e-5, 30 + 5 * np.sin(2 * np.pi * grid / LEAD),
                          -(25 + 4 * np.cos(2 * np.pi * grid / LEAD)))
    plant = dataclasses.replace(LAGGED, motor_resolution=2 * np.pi / 2**17,
                                table_resolution=20e-9, friction_motor_share=0.4)
    ref = back_and_forth(DT, 0.0, 0.004, 0.02, 1.0, dwell=0.01)
    runs = [simulate_bench(plant, DT, ref.position.size, fine_steps=5, reference=ref,
                           friction=curve, run=r + 1).trace for r in range(2)]
    fmap = build_friction_map(runs, stage_for(plant), discard=0)
    n = runs[0].time.size
    load = np.repeat(8.0 * np.sin(2 * np.pi * 150.0 * runs[0].time), 5)
    cut = simulate_bench(plant, DT, n, fine_steps=5, reference=ref, friction=curve,
                         load=load).trace
    return stage_for(plant), fmap, cut


@settings(max_examples=25, deadline=None)
@given(cuts=st.lists(st.integers(min_value=0, max_value=6000), max_size=12),
       method=st.sampled_from(["thrust", "dob", "medob"]))
def test_any_chunking_equals_batch(moving_setup, cuts, method):
    stage, fmap, trace = moving_setup
    obs = make_observer(method, stage, friction=fmap)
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


def test_estimate_with_friction_map_on_a_cut(moving_setup):
    stage, fmap, trace = moving_setup
    est = make_observer("medob", stage, friction=fmap).estimate(trace)
    assert 0.5 < est.valid.mean() < 1.0  # standstill and ramps are not compensated
    assert not est.valid[:10].any()
    err = error_std(est, (est.time[np.flatnonzero(est.valid)[0]] + 0.02,
                          est.time[np.flatnonzero(est.valid)[0]] + 0.1))
    assert err < 1.0


def test_friction_margin_where_the_table_stops_faster_than_the_direction_velocity(
    moving_setup,
):
    stage, fmap, trace = moving_setup
    obs = make_observer("medob", stage, friction=fmap)
    est = obs.estimate(trace)
    obs.reset()
    motion = obs.process_detailed(trace.current, trace.motor_angle, trace.table_position,
                                  motion=True)  # fmt: skip
    np.testing.assert_array_equal(motion.margin, est.friction_margin)
    # the same definition computed another way: scipy's first-order filter at 200 Hz on the
    # aligned position's differences, the map's lookup of both directions
    pos, vs = motion.position, motion.velocity
    beta = 1.0 - math.exp(-2.0 * math.pi * 200.0 * DT)
    step = np.diff(pos, prepend=pos[0]) / DT
    fast = scipy.signal.lfilter([beta], [1.0, beta - 1.0], step)
    doubt = est.valid & (fast * np.sign(vs) < 0.5 * np.abs(vs))
    both = [fmap.lookup(np.clip(pos, *fmap.coverage(d)), d) for d in (1, -1)]
    expected = np.where(doubt, np.abs(both[0] - both[1]), 0.0)
    np.testing.assert_allclose(est.friction_margin, expected, rtol=1e-9, atol=1e-9)
    # in doubt only into the two stops (0.02 m/s braked at 1 m/s²: the 20 Hz velocity lags
    # 8 ms), at about 2 F_c there (the bench's F+ − F− is 48.6–61.4 N, the map's is binned);
    # zero in steady feed, at rest and in start-up
    runs = np.flatnonzero(np.diff(np.r_[0, doubt.astype(int), 0]))
    assert len(runs) == 4, runs * DT
    assert 45.0 < est.friction_margin.max() < 62.0
    steady = est.valid & (np.abs(vs) > 0.019)
    assert steady.sum() > 2000
    assert not est.friction_margin[steady].any()
    # without a map nothing is subtracted and nothing is in doubt
    assert make_observer("medob", stage).estimate(trace).friction_margin is None
    # the Kalman observer says the same at the same stops, in any chunking
    kalman = make_observer("kalman", stage, friction=fmap)
    k_est = kalman.estimate(trace)
    k_doubt = k_est.friction_margin > 0
    assert abs(int(k_doubt.sum()) - int(doubt.sum())) <= 0.1 * doubt.sum()
    kalman.reset()
    parts = []
    for a in range(0, len(trace), 1234):
        kalman.process(trace.current[a:a + 1234], trace.motor_angle[a:a + 1234],
                       trace.table_position[a:a + 1234])  # fmt: skip
        parts.append(kalman.margin_)
    np.testing.assert_array_equal(np.concatenate(parts), k_est.friction_margin)


# -- interface ---------------------------------------------------------------------------
def test_estimate_fields_delay_and_startup():
    n = 400
    run = simulate_bench(LAGGED, DT, n, fine_steps=FINE, load=sine_load(n, 100.0))
    obs = make_observer("dob", stage_for(LAGGED))
    est = obs.estimate(run.trace)
    assert isinstance(est, ForceEstimate)
    assert est.method == "dob"
    assert len(est) == n
    assert est.delay_samples == 15
    np.testing.assert_allclose(est.time, run.trace.time - 15 * DT)
    np.testing.assert_array_equal(est.force_measured[15:], run.trace.force_measured[:-15])
    assert np.isnan(est.force_measured[:15]).all()
    assert not est.valid[: obs.startup_samples].any()
    assert est.valid[obs.startup_samples :].all()
    assert obs.startup_samples >= obs.alignment.max_shift + 2
    with pytest.raises(dataclasses.FrozenInstanceError):
        est.delay = 0.0  # type: ignore[misc]


def test_reset_forgets_history():
    n = 500
    run = simulate_bench(IDEAL, DT, n, fine_steps=FINE, load=sine_load(n, 200.0))
    obs = make_observer("medob", stage_for(IDEAL))
    first = obs.estimate(run.trace).force
    obs.process(run.trace.current[:77], run.trace.motor_angle[:77], run.trace.table_position[:77])
    obs.reset()
    again = obs.process(run.trace.current, run.trace.motor_angle, run.trace.table_position)
    np.testing.assert_array_equal(first, again)


def test_design_response_is_the_implemented_lpf():
    obs = make_observer("medob", stage_for(IDEAL), cutoff=1000.0, order=2)
    f = np.array([0.0, 100.0, 1000.0, 3000.0])
    warped = 2 / DT * np.tan(np.pi * 1000.0 * DT)  # bilinear transform prewarped at g
    b, a = scipy.signal.bilinear([warped], [1, warped], fs=1 / DT)
    assert obs.lpf_sos.shape == (2, 6)
    _, h1 = scipy.signal.freqz(b, a, worN=f, fs=1 / DT)
    np.testing.assert_allclose(obs.design_response(f), h1**2 * np.sinc(f * DT) ** 2)
    # the prewarped bilinear first-order section is -3 dB at the cutoff
    assert abs(h1[2]) == pytest.approx(1 / np.sqrt(2), rel=1e-9)


@pytest.mark.parametrize(("options", "match"), [
    ({"order": 3}, "order must be 1 or 2"),
    ({"cutoff": 20000.0}, "cutoff must lie in"),
    ({"sample_period": 0.0}, "sample_period must be positive"),
])
def test_bad_options_are_refused(options, match):
    with pytest.raises(ValueError, match=match):
        make_observer("medob", stage_for(IDEAL), **options)


def test_unknown_method_and_wrong_inputs():
    with pytest.raises(ValueError, match=r"unknown observer method 'ukf'.*'dob'"):
        make_observer("ukf", stage_for(IDEAL))
    obs = make_observer("thrust", stage_for(IDEAL))
    with pytest.raises(ValueError, match="equal length"):
        obs.process(np.zeros(3), np.zeros(3), np.zeros(4))
    run = simulate_bench(IDEAL, 1e-4, 50, fine_steps=2)
    with pytest.raises(ValueError, match=r"sample_period 0\.0001 s differs"):
        obs.estimate(run.trace)
