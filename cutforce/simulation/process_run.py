"""What a process run adds to the simulator: its trajectory, its force kernel and its truth.

:func:`prepare_process_run` turns a :class:`~cutforce.simulation.process.ProcessPlan` into the
reference trajectory and the packed arrays the stage loop hands to
:func:`~cutforce.simulation.process_force.process_force`; :func:`process_truth` reads the
recorded tool deflection back after the run and states what happened (events, contact
windows, chatter onset and frequency) for the trace's ``meta.extra`` — ground truth for
scoring, never an input of an estimator or monitor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cutforce.simulation.config import CuttingConfig, StageConfig
from cutforce.simulation.milling import MillingConditions
from cutforce.simulation.process import ProcessPlan
from cutforce.simulation.process_force import new_state, pack, tool_deflection
from cutforce.simulation.program import PlanTrajectory, contact_intervals, plan_trajectory
from cutforce.simulation.stability import directional_factor, stability_limit

__all__ = [
    "CHATTER_LEVEL",
    "CHATTER_ONSET_FRACTION",
    "ProcessRun",
    "prepare_process_run",
    "process_truth",
]

#: Chatter (ground truth): the tool's vibration that is not periodic with the spindle
#: (deflection minus its value one revolution earlier, less that difference's mean over a
#: revolution, RMS over the last revolution) reaches this fraction of the feed per tooth —
#: as large as the chip, the tool leaves the cut (a stable cut stays far below; the entry's
#: transient of a deep cut can reach half of it) ...
CHATTER_LEVEL = 1.0
#: ... and its onset is where the growth that got there rose through this fraction.
CHATTER_ONSET_FRACTION = 0.25

#: Mode flag in ``cut_geometry[0]`` that makes the stage loop call the process kernel.
PROCESS_MODE = 2.0


@dataclass(frozen=True)
class ProcessRun:
    """A plan made ready for the stage loop.

    Parameters
    ----------
    plan : ProcessPlan
    cutting : CuttingConfig
        The preset's cutting conditions with the plan's overrides.
    trajectory : PlanTrajectory
    params, state : ndarray
        Packed kernel parameters and state (the state is written by the run).
    geometry : ndarray, shape (7,)
        ``cut_geometry`` of the stage loop: ``[2, 0, …]`` when cutting, zeros when idling.
    feed_rate : float
        Slowest commanded feed, signed by the first move's direction [m/s].
    spindle_speed : float
        [min⁻¹].
    sample_period, control_period : float
        Logging and reference periods [s].
    """

    plan: ProcessPlan
    cutting: CuttingConfig
    trajectory: PlanTrajectory
    params: NDArray
    state: NDArray
    geometry: NDArray
    feed_rate: float
    spindle_speed: float
    sample_period: float
    control_period: float


def plan_cutting(config: StageConfig, plan: ProcessPlan) -> CuttingConfig:
    """Return the preset's ``[cutting]`` table with the plan's overrides, validated."""
    return CuttingConfig.model_validate({**config.cutting.model_dump(), **plan.cutting})


def prepare_process_run(
    config: StageConfig,
    plan: ProcessPlan,
    spindle_speed: float,
    *,
    cutting: bool,
    spindle_phase: float,
) -> ProcessRun:
    """Trajectory and kernel arrays of one run of ``plan``.

    Parameters
    ----------
    config : StageConfig
        Preset.
    plan : ProcessPlan
        The program.
    spindle_speed : float
        [min⁻¹].
    cutting : bool
        False for an idling run of the same trajectory.
    spindle_phase : float
        Angle of flute 0 at t = 0 [rad].

    Returns
    -------
    ProcessRun
    """
    c = plan_cutting(config, plan)
    timing = config.timing
    nominal_feed = c.feed_per_tooth * c.flutes * spindle_speed / 60.0
    start = config.trajectory.start_position if plan.start_position is None else plan.start_position
    traj = plan_trajectory(
        start, plan, nominal_feed, config.trajectory.acceleration, config.trajectory.dwell,
        timing.control_period,
    )  # fmt: skip
    geometry_tool = MillingConditions.slot(
        flutes=c.flutes, diameter=c.diameter, helix_angle=math.radians(c.helix_angle),
        axial_depth=c.axial_depth, feed_per_tooth=c.feed_per_tooth, Ktc=c.Ktc, Krc=c.Krc,
        Kte=c.Kte, Kre=c.Kre, runout=c.runout, runout_angle=math.radians(c.runout_angle),
        n_axial=c.n_axial,
    )  # fmt: skip
    params = pack(
        plan, flutes=c.flutes, diameter=c.diameter, helix_angle=math.radians(c.helix_angle),
        n_axial=c.n_axial, flute_radii=geometry_tool.flute_radii(), Ktc=c.Ktc, Krc=c.Krc,
        Kte=c.Kte, Kre=c.Kre, spindle_speed=spindle_speed, spindle_phase=spindle_phase,
        plant_step=timing.plant_step, sample_period=timing.sample_period,
        switch_times=traj.switch_times, directions=traj.directions,
    )  # fmt: skip
    log_div = round(timing.sample_period / timing.plant_step)
    n_log = round(traj.duration / timing.plant_step) // log_div
    geometry = np.zeros(7)
    if cutting:
        geometry[0] = PROCESS_MODE
    feed = min(traj.feeds) * float(traj.directions[0])
    state = new_state(params, n_log)
    return ProcessRun(
        plan, c, traj, params, state, geometry, feed, float(spindle_speed),
        timing.sample_period, timing.control_period,
    )  # fmt: skip


def _chatter_truth(run: ProcessRun, deflection: NDArray, sample_period: float) -> dict[str, Any]:
    """Stability limit (analytic) and, from the recorded deflection, onset and frequency."""
    c = run.cutting
    mode = run.plan.tool_mode
    assert mode is not None
    depth = max((b.axial_depth for b in run.plan.blocks), default=0.0)
    ks = directional_factor(c.flutes, 0.0, math.pi, c.Ktc, c.Krc)
    limit = stability_limit(mode, ks, run.spindle_speed, c.flutes)
    out: dict[str, Any] = {
        "mode": {"frequency": mode.frequency, "damping": mode.damping, "stiffness": mode.stiffness},
        "depth": depth,
        "directional_factor": ks,
        "stability_limit": limit.depth,
        "limit_frequency": limit.chatter_frequency,
        "lobe": limit.lobe,
        "exact_limit": c.flutes % 2 == 0 and c.flutes >= 4,
        "onset": None,
        "frequency": None,
    }
    period = 60.0 / run.spindle_speed
    lag = period / sample_period
    n = deflection.size
    i = np.arange(n)
    past = np.interp(i - lag, i, deflection, left=np.nan)
    width = max(1, round(lag))
    # minus its own mean over a revolution (centred): the mean deflection follows the load,
    # and on entry, exit and steps that is a slow change, not a vibration
    async_part = np.nan_to_num(deflection - past)
    async_part -= np.convolve(async_part, np.ones(width) / width, mode="same")
    # trailing (causal) mean over one revolution: the onset is never put before the vibration
    power = np.convolve(async_part**2, np.ones(width) / width)[:n]
    rms = np.sqrt(power)
    above = np.flatnonzero(rms > CHATTER_LEVEL * c.feed_per_tooth)
    if above.size:
        below = np.flatnonzero(rms[: above[0]] <= CHATTER_ONSET_FRACTION * c.feed_per_tooth)
        k0 = int(below[-1]) + 1 if below.size else 0
        out["onset"] = float(k0 * sample_period)
        seg = async_part[k0 : k0 + round(0.2 / sample_period)]
        if seg.size >= 64:
            spec = np.abs(np.fft.rfft(seg * np.hanning(seg.size), n=8 * seg.size))
            f = np.fft.rfftfreq(8 * seg.size, sample_period)
            out["frequency"] = float(f[int(np.argmax(spec))])
    return out


def process_truth(run: ProcessRun, *, cutting: bool) -> dict[str, Any]:
    """Ground truth of a finished run for ``meta.extra`` (JSON-serialisable).

    Parameters
    ----------
    run : ProcessRun
        After the stage loop wrote its state.
    cutting : bool
        Whether the run cut (an idling run has no events and no chatter).

    Returns
    -------
    dict
        ``process`` (the plan), ``direction_switches``, ``feeds``, ``contact_windows`` and
        ``cut_window`` (first to last contact) [s], ``events`` (when cutting), ``chatter``
        (with a tool mode), ``feed_per_tooth`` and ``flutes`` of the run.
    """
    radius = 0.5 * run.cutting.diameter
    windows = contact_intervals(run.trajectory, run.plan, radius, run.control_period)
    extra: dict[str, Any] = {
        "process": run.plan.to_dict(),
        "direction_switches": run.trajectory.switch_times.tolist(),
        "directions": run.trajectory.directions.tolist(),
        "feeds": list(run.trajectory.feeds),
        "contact_windows": [list(w) for w in windows],
        "cut_window": [windows[0][0], windows[-1][1]] if windows else None,
        "flutes": run.cutting.flutes,
        "feed_per_tooth": run.cutting.feed_per_tooth,
        "events": [],
    }
    if cutting:
        extra["events"] = [
            {"time": e.time, "flute": e.flute, "kind": e.kind, "radius_loss": e.radius_loss}
            for e in sorted(run.plan.events, key=lambda e: e.time)
        ]
        if run.plan.tool_mode is not None:
            deflection = tool_deflection(run.params, run.state)
            extra["chatter"] = _chatter_truth(run, deflection, run.sample_period)
    return extra
