"""The stage family and the servo loop model behind its tuning.

The loop model is checked against the simulator itself (the engine is an independent
implementation of the same controller), its margins against the closed-loop eigenvalues,
and every generated member against the issue's ranges and the margin rules.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from cutforce.simulation import StageConfig, load_preset, simulate
from cutforce.simulation import simulator as simulator_module
from cutforce.simulation.config import ControllerConfig
from cutforce.simulation.family import (
    LEADS,
    LINEAR_RESOLUTIONS,
    MOTOR_COUNTS,
    TOOTH_PASS_RATIOS,
    family_member,
    family_name,
    family_toml,
    write_family,
)
from cutforce.simulation.preset_toml import preset_toml
from cutforce.simulation.servo import (
    MIN_GAIN_MARGIN_DB,
    MIN_MODULUS_MARGIN,
    MIN_PHASE_MARGIN_DEG,
    current_filter_sos,
    loop_margins,
    loop_model,
)

N_MEMBERS = 16


def with_section(config: StageConfig, section: str, **values: object) -> StageConfig:
    return config.model_copy(update={section: getattr(config, section).model_copy(update=values)})


def linear(config: StageConfig) -> StageConfig:
    """No friction, noise, quantization or current limit: the loop is then linear."""
    config = with_section(config, "friction", table_coulomb=0.0, table_viscous=0.0,
                          motor_coulomb=0.0, motor_viscous=0.0, ripple_amplitudes=[],
                          ripple_phases=[], trend_slope=0.0, run_scatter=0.0, noise_std=0.0,
                          drift_std=0.0)
    config = with_section(config, "drive", current_noise_std=0.0, current_limit=1e9)
    return with_section(config, "encoders", motor_counts_per_rev=0, linear_resolution=0.0)


@pytest.fixture(scope="module")
def members() -> list[StageConfig]:
    return [family_member(0, k) for k in range(N_MEMBERS)]


# -- the loop model is the engine's controller -------------------------------------------------
@pytest.mark.parametrize("preset", ["paper2016", "family-0-3", "family-0-8"])
def test_sweep_current_equals_the_linear_loop_model(preset: str) -> None:
    config = linear(load_preset(preset))
    trace = simulate(config, "sweep", duration=0.6)
    model = loop_model(config, sweep=True)
    reference = simulator_module._sweep_reference(config, 0.6)
    a, b, c, d = model.closed_loop()
    _, predicted, _ = scipy.signal.dlsim((a, b, c, d, model.control_period), reference.velocity)
    step = round(config.timing.control_period / config.timing.sample_period)
    logged = trace.current[::step]
    n = min(logged.size, predicted.shape[0])
    scale = np.max(np.abs(logged))
    assert scale > 0.1
    np.testing.assert_allclose(logged[:n], predicted[:n, 0], atol=1e-9 * scale)


@pytest.mark.parametrize("frequency", [10.0, 18.4, 100.0, 600.0])
def test_closed_loop_response_is_the_loops_steady_state(frequency: float) -> None:
    # family-0-11 (poles at z = 1 and 0.9993): a transfer-function form (scipy's dlti)
    # returned up to 10^4 A per m/s here, which set its sweep 100x too small
    model = loop_model(load_preset("family-0-11"), sweep=True)
    tc = model.control_period
    n_period = round(1.0 / (frequency * tc))  # a whole number of ticks per period
    f = 1.0 / (n_period * tc)
    k = np.arange(60_000 // n_period * n_period)
    u = np.exp(2j * np.pi * f * k * tc)
    _, y_re, _ = scipy.signal.dlsim((*model.closed_loop(), tc), u.real)
    _, y_im, _ = scipy.signal.dlsim((*model.closed_loop(), tc), u.imag)
    tail = slice(k.size - 10 * n_period, k.size)  # after the slowest transient (1/e in 0.3 s)
    y = y_re[tail, 0] + 1j * y_im[tail, 0]
    measured = np.mean(y * np.conj(u[tail]))
    assert model.closed_loop_response(np.array([f]))[0] == pytest.approx(measured, rel=1e-6)


@pytest.mark.parametrize("member", ["family-0-0", "family-0-4", "family-0-11"])
def test_member_sweep_drives_about_half_the_current_limit(member: str) -> None:
    # the sweep's velocity amplitude is set for half the limit above the velocity loop;
    # with a wrong loop response family-0-4 and -11 drew 5 % and 1 % of it
    config = load_preset(member)
    trace = simulate(config, "sweep", seed=0)
    sw = config.sweep
    rate = math.log(sw.f_stop / sw.f_start) / sw.duration
    f = sw.f_start * np.exp(rate * np.clip(trace.time - 0.05, 0.0, sw.duration))
    upper = np.abs(trace.current[f > 0.3 * sw.f_stop])
    assert 0.3 < np.percentile(upper, 99) / config.drive.current_limit < 1.0


def test_cutting_loop_model_follows_the_position_reference() -> None:
    # with the position loop closed the command is v_ref + Kp (x_ref − x): feed the model
    # the equivalent velocity reference v_ref + Kp (x_ref − x_0)
    config = linear(load_preset("family-0-5"))
    trace = simulate(config, "idle", spindle_speed=config.cutting.spindle_speeds[2],
                     duration=0.05)
    ref = simulator_module._feed_trajectory(
        config, simulator_module.feed_rate(config, config.cutting.spindle_speeds[2]), 0.05)
    model = loop_model(config)
    kp = config.controller.position_gain
    v_equiv = ref.velocity + kp * (ref.position - config.trajectory.start_position)
    a, b, c, d = model.closed_loop()
    _, predicted, _ = scipy.signal.dlsim((a, b, c, d, model.control_period), v_equiv)
    step = round(config.timing.control_period / config.timing.sample_period)
    logged = trace.current[::step]
    n = min(logged.size, predicted.shape[0])
    np.testing.assert_allclose(logged[:n], predicted[:n, 0], atol=1e-9 * np.max(np.abs(logged)))


def test_gain_margin_is_where_the_closed_loop_turns_unstable() -> None:
    # L = −C(zI−A)⁻¹B: scaling the plant input by k gives the closed loop A + k B C
    config = load_preset("paper2016")
    margins = loop_margins(config)
    model = loop_model(config)
    k_max = 10 ** (margins.gain_margin_db / 20.0)

    def radius(k: float) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(model.A + k * model.B @ model.C))))

    assert margins.stable
    assert radius(1.0) < 1.0
    assert radius(0.98 * k_max) < 1.0
    assert radius(1.02 * k_max) > 1.0


def test_notch_has_its_centre_width_and_depth() -> None:
    ctrl = ControllerConfig(position_gain=1.0, velocity_gain=1.0, notch_frequency=400.0,
                            notch_quality=2.0, notch_depth=0.1)
    sos = current_filter_sos(ctrl, 200e-6)
    f = np.array([1.0, 400.0, 2400.0])
    _, h = scipy.signal.sosfreqz(sos, worN=f, fs=5000.0)
    assert abs(h[0]) == pytest.approx(1.0, abs=1e-4)
    assert abs(h[1]) == pytest.approx(0.1, rel=1e-6)  # prewarped: exact at the centre
    assert current_filter_sos(ctrl, 200e-6, active=False).tolist() == [[1, 0, 0, 1, 0, 0]]


# -- members ------------------------------------------------------------------------------------
def test_member_is_reproducible_by_name_and_by_file(tmp_path: Path) -> None:
    name = family_name(7, 3)
    assert family_toml(7, 3) == family_toml(7, 3)
    by_name = load_preset(name)
    paths = write_family(tmp_path, 4, seed=7)
    assert [p.name for p in paths] == [f"family-7-{k}.toml" for k in range(4)]
    assert load_preset(paths[3]) == by_name
    assert by_name.name == name
    # the TOML is a plain preset: written back it is the same text
    assert preset_toml(by_name, tuple(
        line[2:] for line in family_toml(7, 3).splitlines() if line.startswith("# "))) \
        == family_toml(7, 3)
    assert family_member(7, 3) != family_member(7, 4)
    with pytest.raises(ValueError, match="unknown preset 'family-x'"):
        load_preset("family-x")


def test_members_span_the_issue_ranges(members: list[StageConfig]) -> None:
    masses, leads, firsts, counts = [], set(), [], set()
    for config in members:
        chain = config.plant.chain()
        lead = config.plant.screw_lead
        leads.add(lead)
        assert any(math.isclose(lead, v) for v in LEADS)
        table = sum(e.inertia for e in config.plant.elements if e.kind == "translational"
                    and "nut" not in e.name)
        assert 10.0 <= table <= 500.0
        masses.append(table)
        counts.add(chain.n_elements)
        assert 2 <= chain.n_elements <= 5
        first = chain.resonance_frequencies()[0]
        firsts.append(first)
        assert 80.0 * 0.99 <= first <= 600.0 * 1.01
        enc = config.encoders
        assert 0.1e-3 <= enc.motor_dead_time <= 1.2e-3
        assert 0.1e-3 <= enc.table_dead_time <= 1.2e-3
        assert abs(enc.motor_dead_time - enc.table_dead_time) >= 0.1e-3 - 1e-12
        assert enc.motor_counts_per_rev in MOTOR_COUNTS
        assert enc.linear_resolution in LINEAR_RESOLUTIONS
        drive = config.drive
        assert 1500.0 <= drive.omega_extra <= 20000.0
        assert drive.extra_order in (1, 2)
        assert config.nominal.omega_cc != drive.omega_cc  # the loop is not its design value
        assert config.nominal.stiffness is None  # a data sheet gives no chain
        assert config.controller.bsf_low > 0 or config.controller.notch_frequency > 0
        tooth = np.array(config.cutting.spindle_speeds) / 60.0 * config.cutting.flutes
        np.testing.assert_allclose(tooth / chain.resonance_frequencies()[0],
                                   TOOTH_PASS_RATIOS, rtol=0.02)
    assert counts == {2, 3, 4, 5}
    assert len(leads) >= 4
    assert max(masses) / min(masses) > 5.0
    assert min(firsts) < 200.0 < 400.0 < max(firsts)
    orders = {m.drive.extra_order for m in members}
    assert orders == {1, 2}
    torsion = [m for m in members if [e.kind for e in m.plant.elements][:2] == ["rotary"] * 2]
    assert torsion  # motor–coupling–screw torsion somewhere
    above = [m for m in members if np.any((m.plant.chain().resonance_frequencies() > 1000.0)
                                          & (m.plant.chain().resonance_frequencies() < 1600.0))]
    assert above  # modes just above the sweep band somewhere


def test_every_member_is_stable_with_margins(members: list[StageConfig]) -> None:
    for config in members:
        for sweep in (False, True):
            m = loop_margins(config, sweep=sweep)
            assert m.stable, (config.name, sweep)
            assert m.gain_margin_db >= MIN_GAIN_MARGIN_DB - 1e-6, (config.name, sweep, m)
            assert m.phase_margin_deg >= MIN_PHASE_MARGIN_DEG - 1e-6, (config.name, sweep, m)
            assert m.modulus_margin >= MIN_MODULUS_MARGIN - 1e-6, (config.name, sweep, m)


def test_member_cut_stays_bounded_and_tracks_the_feed() -> None:
    config = load_preset("family-0-2")
    speed = config.cutting.spindle_speeds[2]  # tooth pass at the first resonance
    trace = simulate(config, "cut", spindle_speed=speed, duration=0.2)
    window = trace.meta.extra["cut_window"]
    sel = (trace.time >= window[0]) & (trace.time <= window[1])
    feed = simulator_module.feed_rate(config, speed)
    velocity = np.diff(trace.table_position[sel]) / trace.sample_period
    assert np.mean(velocity) == pytest.approx(feed, rel=0.05)
    assert np.max(np.abs(trace.current)) < config.drive.current_limit


def test_member_toml_is_a_valid_preset() -> None:
    data = tomllib.loads(family_toml(0, 1))
    assert StageConfig.model_validate(data) == load_preset("family-0-1")
    assert data["nominal"]["source"].startswith("family-0-1")
