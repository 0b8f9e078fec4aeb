"""Second-order extra current lag and fractional dead times in the observers.

Analytic pieces first (interpolator taps, exact alignment, unit DC gain, the triangle mean
of a three-state current response), then the observers: chunking stays bit-exact, and a
fractional dead time recovers a sine load better than rounding it to whole samples.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from cutforce.observers import make_observer
from cutforce.observers.lag import alignment, current_response_model, lagrange_taps
from cutforce.simulation import StageConfig, load_preset, simulate
from cutforce.stage import StageParameters

DT = 50e-6


def stage(**changes: object) -> StageParameters:
    base = StageParameters(torque_constant=0.4, screw_lead=0.005, motor_inertia=7.1e-5,
                           table_mass=25.0, stiffness=1.29e8, omega_cc=4000.0)
    return base.replace(**changes)


# -- analytic pieces ---------------------------------------------------------------------------
@pytest.mark.parametrize("delay", [0.0, 1.0, 2.0, 3.0])
def test_lagrange_taps_of_whole_samples_are_one_unit_tap(delay: float) -> None:
    taps = np.array(lagrange_taps(delay))
    expected = np.zeros(4)
    expected[int(delay)] = 1.0
    assert taps.tolist() == expected.tolist()


def test_lagrange_taps_delay_a_sinusoid() -> None:
    w = 2.0 * math.pi * 400.0 * DT  # 400 Hz at 20 kHz
    for d in np.linspace(1.0, 2.0, 11):
        h = np.array(lagrange_taps(float(d)))
        response = np.sum(h * np.exp(-1j * w * np.arange(4)))
        assert sum(h) == pytest.approx(1.0, abs=1e-14)
        assert abs(response) == pytest.approx(1.0, abs=2e-5)
        assert -np.angle(response) / w == pytest.approx(d, abs=1e-4)  # samples
    with pytest.raises(ValueError, match="delay must lie in"):
        lagrange_taps(3.5)


@pytest.mark.parametrize(("t_a", "t_b"), [(0.7e-3, 0.3e-3), (0.325e-3, 0.9e-3),
                                          (0.1e-3, 0.1125e-3), (1.2e-3, 0.0)])
def test_fractional_alignment_makes_both_positions_exactly_as_late(t_a: float, t_b: float) -> None:
    al = alignment(stage(motor_dead_time=t_a, table_dead_time=t_b), DT, fractional=True)
    motor, table = al.position_delays()
    # logged dead time + added delay = the common delay, to rounding
    assert motor + t_a / DT == pytest.approx(al.dead_samples, abs=1e-12)
    assert table + t_b / DT == pytest.approx(al.dead_samples, abs=1e-12)
    assert al.current_shift == al.dead_samples  # current dead time 0: a whole-sample shift
    assert al.dead_samples == math.ceil(max(t_a, t_b) / DT - 1e-9) + 1
    rounded = alignment(stage(motor_dead_time=t_a, table_dead_time=t_b), DT)
    assert not rounded.fractional
    assert rounded.motor_taps is None


def test_second_order_current_model_has_unit_dc_gain_and_three_states() -> None:
    m = current_response_model(4000.0, 6000.0, DT, comp_order=2, comp_damping=0.6)
    assert m.n_states == 3
    # steady state: constant w gives Ī = w
    xi = m.steady_state
    assert m.r @ xi + m.g2 + m.g1 == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(m.phi @ xi + m.gamma, xi, atol=1e-12)
    assert m.kernel_array().size == 20
    first = current_response_model(4000.0, 6000.0, DT)
    assert first.n_states == 2
    assert first.r.size == 2  # the layout of the existing models is unchanged


def test_second_order_current_model_is_the_triangle_mean_of_the_continuous_response() -> None:
    wcc, w, zeta = 4000.0, 7000.0, 0.55
    model = current_response_model(wcc, w, DT, comp_order=2, comp_damping=zeta)
    a = np.array([[-wcc, 0.0, 0.0], [0.0, 0.0, 1.0], [w * w, -w * w, -2.0 * zeta * w]])
    b = np.array([wcc, 0.0, 0.0])
    sub = 1000
    h = DT / sub
    phi = scipy.linalg.expm(a * h)
    gam = np.linalg.solve(a, (phi - np.eye(3)) @ b)
    rng = np.random.default_rng(5)
    inputs = rng.normal(size=5)
    xi, states, y = np.zeros(3), [np.zeros(3)], []
    for value in inputs:
        for _ in range(sub):
            y.append(0.5 * xi[1])
            xi = phi @ xi + gam * value
            y[-1] += 0.5 * xi[1]
        states.append(xi.copy())
    y = np.array(y)
    tau = (np.arange(y.size) + 0.5) * h
    sel = (tau > 2 * DT) & (tau < 4 * DT)
    weight = 1 - np.abs(tau[sel] - 3 * DT) / DT
    brute = np.sum(weight * y[sel]) / np.sum(weight)
    exact = model.r @ states[2] + model.g2 * inputs[2] + model.g1 * inputs[3]
    assert exact == pytest.approx(brute, abs=1e-6)


# -- observers --------------------------------------------------------------------------------
def delayed_ideal(t_a: float, t_b: float) -> StageConfig:
    """The ideal preset with dead times that are not whole 50 µs samples."""
    config = load_preset("ideal")
    encoders = config.encoders.model_copy(update={"motor_dead_time": t_a,
                                                  "table_dead_time": t_b})
    timing = config.timing.model_copy(update={"plant_step": 12.5e-6})
    return config.model_copy(update={"encoders": encoders, "timing": timing})


def true_stage(config: StageConfig) -> StageParameters:
    chain = config.plant.chain()
    return StageParameters(torque_constant=config.drive.torque_constant,
                           screw_lead=config.plant.screw_lead,
                           motor_inertia=chain.elements[0].inertia,
                           table_mass=chain.elements[1].inertia,
                           stiffness=chain.springs[0].stiffness, omega_cc=math.inf,
                           motor_dead_time=config.encoders.motor_dead_time,
                           table_dead_time=config.encoders.table_dead_time)


@pytest.mark.parametrize("method", ["medob", "kalman"])
def test_fractional_observer_chunked_equals_batch(method: str) -> None:
    config = delayed_ideal(0.3625e-3, 0.125e-3)
    trace = simulate(config, "sine-load", sine_frequency=300.0, duration=0.05).without_truth()
    st = true_stage(config)
    obs = make_observer(method, st, fractional_delay=True, sample_period=DT)
    batch = obs.estimate(trace).force
    obs.reset()
    parts = [obs.process(trace.current[a:b], trace.motor_angle[a:b], trace.table_position[a:b])
             for a, b in ((0, 7), (7, 300), (300, len(trace)))]
    assert np.concatenate(parts).tobytes() == batch.tobytes()
    assert obs.alignment.fractional


def test_fractional_dead_times_recover_a_sine_load_better_than_rounding() -> None:
    # 0.3625 ms = 7.25 samples, 0.125 ms = 2.5 samples: rounding misaligns by a quarter
    # and a half sample; the interpolator aligns them to the exact delay
    config = delayed_ideal(0.3625e-3, 0.125e-3)
    f = 400.0
    trace = simulate(config, "sine-load", sine_frequency=f, sine_amplitude=10.0, duration=0.1)
    errors = {}
    for frac in (False, True):
        obs = make_observer("medob", true_stage(config), fractional_delay=frac,
                            sample_period=DT, cutoff=4000.0)
        est = obs.estimate(trace.without_truth())
        ref = np.interp(est.time, trace.time, trace.force_true)
        w0, w1 = trace.meta.extra["load_window"]
        sel = est.valid & (est.time > w0 + 0.02) & (est.time < w1 - 0.005)
        # compare with the observer's design response (its LPF) applied to the true force
        design = obs.design_response(np.array([f]))[0]
        t = est.time[sel]
        expected = 10.0 * np.abs(design) * np.sin(2 * np.pi * f * (t - w0) + np.angle(design))
        errors[frac] = float(np.std(est.force[sel] - expected))
        assert np.isfinite(ref[sel]).all()
    # at the 400 Hz resonance the motor and table move apart: a quarter-sample
    # misalignment costs several newtons, the interpolated alignment a few hundredths
    assert errors[True] < 0.02 * errors[False]
    assert errors[True] < 0.1  # N, out of 10 N
