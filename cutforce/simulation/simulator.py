"""Scenarios on the virtual full-closed stage: sweep, idling, cutting and sine-load tests.

:func:`simulate` builds the exact discrete plant (chain plus current-loop lags), the reference
trajectory, the friction of the run and the milling conditions from a :class:`StageConfig`,
runs the numba loop of :mod:`cutforce.simulation.engine` and returns a :class:`Trace` holding
what the machine logs, plus the dynamometer channel and (kept apart) the true force.

Process runs (:mod:`cutforce.simulation.scenarios`: tool events, wear, chatter and the
legitimate process changes, or any :class:`~cutforce.simulation.process.ProcessPlan` given as
``process=``) take their trajectory and force from :mod:`cutforce.simulation.process_run`;
the ``cut`` and ``idle`` scenarios without a plan are unchanged.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.signal

from cutforce.simulation import engine
from cutforce.simulation.config import StageConfig
from cutforce.simulation.loader import load_preset
from cutforce.simulation.milling import MillingConditions, tabulate
from cutforce.simulation.plant import discrete_plant
from cutforce.simulation.process import ProcessPlan
from cutforce.simulation.process_run import prepare_process_run, process_truth
from cutforce.simulation.scenarios import PROCESS_SCENARIOS, scenario_plan
from cutforce.simulation.servo import current_filter_sos, sweep_controller
from cutforce.trace import Trace, TraceMeta

Scenario = Literal["sweep", "idle", "cut", "sine-load"]
SCENARIOS: tuple[str, ...] = ("sweep", "idle", "cut", "sine-load")
_CHUNK_STEPS = 200_000


@dataclass(frozen=True)
class _Reference:
    position: np.ndarray  # per control tick [m]
    velocity: np.ndarray  # per control tick [m/s]
    position_loop: bool
    duration: float
    extra: dict


def _feed_trajectory(config: StageConfig, feed: float, full_time: float) -> _Reference:
    """Rest, ramp to ``feed``, cross the workpiece (full engagement ``full_time``), stop."""
    tr = config.trajectory
    tc = config.timing.control_period
    v = abs(feed)
    direction = 1.0 if feed >= 0 else -1.0
    half_d = config.cutting.diameter / 2.0
    t_acc = v / tr.acceleration
    d_acc = 0.5 * v * t_acc
    cruise = tr.approach + 2.0 * half_d + v * full_time + tr.overrun
    t_cruise = cruise / v
    t_total = 2.0 * tr.dwell + 2.0 * t_acc + t_cruise
    t = np.arange(math.ceil(t_total / tc) + 1) * tc
    tau = t - tr.dwell
    vel = np.interp(
        tau,
        [0.0, t_acc, t_acc + t_cruise, 2.0 * t_acc + t_cruise],
        [0.0, v, v, 0.0],
        left=0.0,
        right=0.0,
    )
    # exact integral of the trapezoidal velocity profile (held at the end point after the
    # deceleration: the parabola of the deceleration phase must not be continued)
    t_dec = np.clip(tau - t_acc - t_cruise, 0.0, t_acc)
    dist = np.where(
        tau <= 0,
        0.0,
        np.where(
            tau <= t_acc,
            0.5 * tr.acceleration * tau**2,
            np.where(
                tau <= t_acc + t_cruise,
                d_acc + v * (tau - t_acc),
                d_acc + cruise + v * t_dec - 0.5 * tr.acceleration * t_dec**2,
            ),
        ),
    )
    t_contact = tr.dwell + t_acc + tr.approach / v
    extra = {
        "direction": direction,
        "contact_position": tr.start_position + direction * (d_acc + tr.approach),
        "contact_window": [t_contact, t_contact + (2.0 * half_d + v * full_time) / v],
        "cut_window": [t_contact + half_d / v, t_contact + half_d / v + full_time],
        "workpiece_length": half_d + v * full_time,
        "feed_window": [tr.dwell + t_acc, tr.dwell + t_acc + t_cruise],
    }
    return _Reference(
        tr.start_position + direction * dist, direction * vel, True, float(t[-1]), extra
    )


def _sweep_reference(config: StageConfig, duration: float | None) -> _Reference:
    """Exponential swept-sine velocity command, position loop open."""
    sw = config.sweep
    tc = config.timing.control_period
    length = sw.duration if duration is None else duration
    settle = 0.05
    t = np.arange(math.ceil((length + 2 * settle) / tc) + 1) * tc
    tau = np.clip(t - settle, 0.0, length)
    rate = math.log(sw.f_stop / sw.f_start) / length
    phase = 2.0 * math.pi * sw.f_start * (np.exp(rate * tau) - 1.0) / rate
    ramp = np.clip(tau / 0.05, 0.0, 1.0) * np.clip((length - tau) / 0.05, 0.0, 1.0)
    vel = sw.velocity_amplitude * ramp * np.sin(phase)
    extra = {"f_start": sw.f_start, "f_stop": sw.f_stop, "sweep_window": [settle, settle + length]}
    pos = np.full_like(t, config.trajectory.start_position)
    return _Reference(pos, vel, False, float(t[-1]), extra)


def _hold_reference(config: StageConfig, duration: float) -> _Reference:
    tc = config.timing.control_period
    t = np.arange(math.ceil(duration / tc) + 1) * tc
    pos = np.full_like(t, config.trajectory.start_position)
    return _Reference(pos, np.zeros_like(t), True, float(t[-1]), {})


def _milling(config: StageConfig) -> MillingConditions:
    c = config.cutting
    kwargs = {
        "flutes": c.flutes,
        "diameter": c.diameter,
        "helix_angle": math.radians(c.helix_angle),
        "axial_depth": c.axial_depth,
        "feed_per_tooth": c.feed_per_tooth,
        "Ktc": c.Ktc,
        "Krc": c.Krc,
        "Kte": c.Kte,
        "Kre": c.Kre,
        "runout": c.runout,
        "runout_angle": math.radians(c.runout_angle),
        "n_axial": c.n_axial,
    }
    if c.immersion == "slot":
        return MillingConditions.slot(**kwargs)
    if c.radial_depth is None:
        raise ValueError(f"preset {config.name}: cutting.radial_depth is needed for {c.immersion}")
    if c.immersion == "up":
        return MillingConditions.up_milling(c.radial_depth, **kwargs)
    return MillingConditions.down_milling(c.radial_depth, **kwargs)


def feed_rate(config: StageConfig, spindle_speed: float) -> float:
    """Table feed rate [m/s] for a spindle speed [min^-1]: f_z · z · n / 60."""
    return config.cutting.feed_per_tooth * config.cutting.flutes * spindle_speed / 60.0


def _friction_vector(config: StageConfig, run: int, rng: np.random.Generator) -> np.ndarray:
    f = config.friction
    warm = (1.0 - f.warmup_drop * math.exp(-(run - 1) / f.warmup_runs)) * (
        1.0 + f.run_scatter * rng.standard_normal()
    )
    fr = np.zeros(engine.N_FRICTION)
    fr[engine.F_TABLE_COULOMB] = f.table_coulomb
    fr[engine.F_TABLE_VISCOUS] = f.table_viscous
    fr[engine.F_MOTOR_COULOMB] = f.motor_coulomb
    fr[engine.F_MOTOR_VISCOUS] = f.motor_viscous
    fr[engine.F_SMOOTH] = f.smoothing_velocity
    fr[engine.F_TREND] = f.trend_slope
    fr[engine.F_TREND_X0] = config.trajectory.start_position
    fr[engine.F_WARM] = warm
    return fr


def _control_rate_noise(config: StageConfig, n_ticks: int, rng: np.random.Generator) -> np.ndarray:
    """Per control tick: current noise [A] and random friction force [N] (fast + drift).

    The friction parts are stationary first-order (AR(1)) processes with the configured
    std and bandwidth, started in their stationary distribution.
    """
    f = config.friction
    tc = config.timing.control_period
    out = np.empty((n_ticks, 2))
    out[:, 0] = config.drive.current_noise_std * rng.standard_normal(n_ticks)
    out[:, 1] = 0.0
    for std, bandwidth in ((f.noise_std, f.noise_bandwidth), (f.drift_std, f.drift_bandwidth)):
        a = math.exp(-2.0 * math.pi * bandwidth * tc)
        white = std * math.sqrt(1.0 - a * a) * rng.standard_normal(n_ticks)
        start = std * rng.standard_normal()
        out[:, 1] += scipy.signal.lfilter([1.0], [1.0, -a], white, zi=[a * start])[0]
    return out


def _process_plan(
    config: StageConfig,
    scenario: str,
    spindle_speed: float | None,
    process: ProcessPlan | None,
    params: Mapping[str, Any] | None,
) -> ProcessPlan | None:
    """Return the plan of a process run, or None for the classic scenarios."""
    if scenario in PROCESS_SCENARIOS:
        if process is not None:
            raise ValueError(f"scenario {scenario!r} builds its own plan: do not pass process=")
        if spindle_speed is None or not spindle_speed > 0:
            raise ValueError(f"scenario {scenario!r} needs a positive spindle speed [min^-1]")
        return scenario_plan(config, scenario, spindle_speed, params)
    if params:
        raise ValueError(f"scenario {scenario!r} takes no scenario_params")
    if process is not None:
        if scenario not in ("cut", "idle"):
            raise ValueError(f"process= goes with scenario 'cut' or 'idle', not {scenario!r}")
        if spindle_speed is None or not spindle_speed > 0:
            raise ValueError(f"scenario {scenario!r} needs a positive spindle speed [min^-1]")
    return process


def simulate(
    config: StageConfig | str,
    scenario: Scenario,
    *,
    spindle_speed: float | None = None,
    duration: float | None = None,
    run: int = 1,
    seed: int = 0,
    sine_frequency: float | None = None,
    sine_amplitude: float = 10.0,
    process: ProcessPlan | None = None,
    scenario_params: Mapping[str, Any] | None = None,
    progress: Callable[[float], None] | None = None,
) -> Trace:
    """Run one test on the virtual stage and return its logged trace.

    Parameters
    ----------
    config : StageConfig or str
        A preset or its name.
    scenario : str
        ``sweep``: swept-sine velocity command, position loop open. ``idle``: the cutting
        trajectory for ``spindle_speed`` without cutting. ``cut``: the same with the tool
        cutting. ``sine-load``: a sinusoidal load force, on the table held still, or with
        ``spindle_speed`` during the constant feed of the idling trajectory. Or a process
        scenario of :data:`~cutforce.simulation.scenarios.PROCESS_SCENARIOS` (a cut).
    spindle_speed : float, optional
        [min^-1]; required for ``idle`` and ``cut`` (sets the feed rate f_z·z·n); optional
        for ``sine-load``.
    duration : float, optional
        Full-engagement time [s] (idle/cut), sweep length [s], or load duration [s].
    run : int
        Run index in a series (1-based); early runs have less friction (warm-up).
    seed : int
        Seed of all random parts (noise, run scatter, spindle phase).
    sine_frequency : float, optional
        [Hz], required for ``sine-load``.
    sine_amplitude : float
        [N] for ``sine-load``.
    process : ProcessPlan, optional
        With ``cut``: cut this program; with ``idle``: run its trajectory without cutting.
    scenario_params : mapping, optional
        Parameters of a process scenario
        (:func:`~cutforce.simulation.scenarios.scenario_parameters`).
    progress : callable, optional
        Called with the completed fraction (0..1) after each chunk.

    Returns
    -------
    Trace
        ``force_measured`` (dynamometer) and ``force_true`` for all but the sweep.
    """
    cfg = load_preset(config) if isinstance(config, str) else config
    known = SCENARIOS + PROCESS_SCENARIOS
    if scenario not in known:
        raise ValueError(f"unknown scenario {scenario!r} (choose from {', '.join(known)})")
    if scenario in PROCESS_SCENARIOS and duration is not None:
        scenario_params = {"duration": duration, **(scenario_params or {})}
    plan = _process_plan(cfg, scenario, spindle_speed, process, scenario_params)
    if run < 1:
        raise ValueError(f"run must be >= 1, got {run}")
    timing = cfg.timing
    h = timing.plant_step
    ctrl_div = round(timing.control_period / h)
    log_div = round(timing.sample_period / h)
    rng = np.random.default_rng(np.random.SeedSequence([seed, run]))

    cutting = scenario == "cut" or scenario in PROCESS_SCENARIOS
    filters_on = not (scenario == "sweep" and not cfg.sweep.bsf)
    extra: dict = {}
    if plan is not None:
        ref = None  # from the plan, below
    elif scenario in ("idle", "cut"):
        if spindle_speed is None or not spindle_speed > 0:
            raise ValueError(f"scenario {scenario!r} needs a positive spindle speed [min^-1]")
        full = cfg.trajectory.cut_duration if duration is None else duration
        ref = _feed_trajectory(cfg, feed_rate(cfg, spindle_speed), full)
    elif scenario == "sweep":
        ref = _sweep_reference(cfg, duration)
    else:
        if sine_frequency is None or not sine_frequency > 0:
            raise ValueError("scenario 'sine-load' needs a positive sine frequency [Hz]")
        length = max(0.3, 20.0 / sine_frequency) if duration is None else duration
        if spindle_speed is not None:
            # on the cutting trajectory at that feed: friction is then compensable by the
            # idling runs, as in a cut; the load acts over the full-engagement window
            ref = _feed_trajectory(cfg, feed_rate(cfg, spindle_speed), length)
            window = ref.extra["cut_window"]
        else:
            ref = _hold_reference(cfg, 0.1 + length)
            window = [0.1, 0.1 + length]
        extra.update(
            sine_frequency=sine_frequency, sine_amplitude=sine_amplitude, load_window=window
        )
    # the spindle phase has a stream of its own: an idle run and a cut with the same seed
    # and run index then share every other random draw (friction, noise)
    spindle_phase = np.random.default_rng([seed, run, 1]).uniform(0.0, 2.0 * math.pi)
    prun = None
    if plan is not None:
        prun = prepare_process_run(
            cfg, plan, spindle_speed, cutting=cutting, spindle_phase=spindle_phase
        )
        traj = prun.trajectory
        ref = _Reference(traj.position, traj.velocity, True, traj.duration, {})
    extra.update(ref.extra)

    ad, bd = discrete_plant(
        json.dumps(cfg.plant.model_dump()), json.dumps(cfg.drive.model_dump()), h
    )
    chain = cfg.plant.chain()
    n_el = chain.n_elements
    x = np.zeros(ad.shape[0])
    x0 = cfg.trajectory.start_position
    x[:n_el] = [x0 / chain.R if e.kind == "rotary" else x0 for e in chain.elements]

    enc = cfg.encoders
    q_m = 2.0 * math.pi / enc.motor_counts_per_rev if enc.motor_counts_per_rev else 0.0
    theta0, table0 = x[0], x[chain.table_index]
    if q_m > 0:  # the encoders read counts from the first sample on
        theta0 = q_m * math.floor(theta0 / q_m)
    if enc.linear_resolution > 0:
        table0 = enc.linear_resolution * math.floor(table0 / enc.linear_resolution)
    ring_m = np.full(round(enc.motor_dead_time / h) + 1, theta0)
    ring_t = np.full(round(enc.table_dead_time / h) + 1, table0)
    ctrl = sweep_controller(cfg) if scenario == "sweep" else cfg.controller
    tc = timing.control_period
    gains = np.array(
        [
            ctrl.position_gain,
            ctrl.velocity_gain,
            ctrl.velocity_integral_gain,
            math.exp(-ctrl.dob_bandwidth * tc),
            ctrl.dob_bandwidth,
            ctrl.dob_inertia,
            cfg.drive.current_limit,
        ]
    )
    sos = current_filter_sos(ctrl, tc, active=filters_on)
    sos_z = np.zeros((sos.shape[0], 2))

    if prun is not None:
        cut_params, cut_table, cut_geometry = prun.params, prun.state, prun.geometry
    else:
        milling = _milling(cfg)
        cut_params = milling.to_array()
        cut_table = tabulate(milling) if cutting else np.zeros(2)
        cut_geometry = np.zeros(7)
    if cutting and prun is None:
        cut_geometry[:] = [
            1.0,
            2.0 * math.pi * spindle_speed / 60.0,
            spindle_phase,
            extra["contact_position"],
            extra["workpiece_length"],
            cfg.cutting.diameter / 2.0,
            extra["direction"],
        ]
    sine = np.zeros(4)
    if scenario == "sine-load":
        sine[:] = [sine_amplitude, 2.0 * math.pi * sine_frequency, *extra["load_window"]]

    fr = _friction_vector(cfg, run, rng)
    phases = np.asarray(cfg.friction.ripple_phases, dtype=float)
    ripple_phase = np.column_stack([np.cos(phases), np.sin(phases)]).reshape(-1, 2)
    ripple_amp = np.asarray(cfg.friction.ripple_amplitudes, dtype=float)
    s = np.zeros(engine.N_SCALARS)
    s[engine.S_THETA_PREV] = theta0
    noise = _control_rate_noise(cfg, ref.position.size, rng)
    s[engine.S_FLOAD] = engine.load_force(
        0.0,
        x[chain.load_index],
        cutting,
        cut_geometry,
        cut_params,
        cut_table,
        scenario == "sine-load",
        sine,
    )

    n_steps = round(ref.duration / h)
    n_log = n_steps // log_div
    out = [np.zeros(n_log) for _ in range(4)]
    done = 0
    while done < n_steps:
        chunk = min(_CHUNK_STEPS, n_steps - done)
        engine.run_steps(
            chunk,
            ad,
            bd,
            n_el,
            chain.table_index,
            chain.load_index,
            chain.R,
            cfg.drive.torque_constant,
            q_m,
            enc.linear_resolution,
            ring_m,
            ring_t,
            ctrl_div,
            log_div,
            tc,
            gains,
            sos,
            sos_z,
            ref.position,
            ref.velocity,
            ref.position_loop,
            fr,
            ripple_amp,
            ripple_phase,
            noise,
            cut_params,
            cut_table,
            cut_geometry,
            sine,
            h,
            x,
            s,
            *out,
        )
        done += chunk
        if progress is not None:
            progress(done / n_steps)

    current, motor, table, force = out
    moving = scenario != "sweep" and spindle_speed is not None
    if prun is not None:
        extra.update(process_truth(prun, cutting=cutting))
    feed = prun.feed_rate if prun is not None else None
    if moving and feed is None:
        feed = float(extra["direction"] * feed_rate(cfg, spindle_speed))
    meta = TraceMeta(
        sample_period=timing.sample_period,
        preset=cfg.name,
        scenario=scenario,
        spindle_speed=spindle_speed if moving else None,
        feed_rate=feed,
        seed=seed,
        run=run,
        extra=extra,
    )
    time = np.arange(n_log) * timing.sample_period
    if scenario == "sweep":
        return Trace(time, current, motor, table, meta)
    measured = force + cfg.dynamometer.noise_std * rng.standard_normal(n_log)
    return Trace(time, current, motor, table, meta, force_measured=measured, force_true=force)
