"""The table trajectory of a :class:`~cutforce.simulation.process.ProcessPlan`.

Moves run one after another from the start position. Consecutive moves in one direction form
a *run*: the table accelerates to the first move's feed, changes feed (acceleration-limited)
where a move with another override begins, and brakes so that it stops exactly at the run's
end. Between runs, and before the first and after the last, the table rests for the preset's
``trajectory.dwell``; the direction of travel that the force model uses switches in the middle
of each rest.

The reference is generated per control period by a kinematic planner (speed towards the
move's feed, bounded by the acceleration and by the braking distance to the run's end), the
same way for an idling run and a cut of the same plan, so both share one trajectory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cutforce.simulation.process import ProcessPlan

__all__ = ["PlanTrajectory", "contact_intervals", "plan_trajectory"]


@dataclass(frozen=True)
class PlanTrajectory:
    """Reference of a plan, per control period.

    Parameters
    ----------
    position, velocity : ndarray, shape (n,)
        Reference table position [m] and velocity [m/s] at ``k·control_period``.
    duration : float
        Last reference time [s].
    switch_times : ndarray, shape (m,)
        Times [s] where the direction of travel switches (middle of each rest between runs).
    directions : ndarray of int, shape (m + 1,)
        Direction of travel (±1) before the first switch and after each one.
    feeds : tuple of float
        Commanded feed of each move [m/s] (override × nominal, positive).
    """

    position: np.ndarray
    velocity: np.ndarray
    duration: float
    switch_times: np.ndarray
    directions: np.ndarray
    feeds: tuple[float, ...]


def _runs(start: float, plan: ProcessPlan) -> list[list[tuple[float, float]]]:
    """Group moves into runs of one direction: [(target, override), ...] per run."""
    runs: list[list[tuple[float, float]]] = []
    here, last_dir = start, 0
    for move in plan.moves:
        step = move.target - here
        if step == 0.0:
            raise ValueError(f"move to {move.target!r} m does not move the table")
        direction = 1 if step > 0 else -1
        if direction != last_dir:
            runs.append([])
        runs[-1].append((move.target, move.override))
        here, last_dir = move.target, direction
    return runs


def plan_trajectory(
    start_position: float,
    plan: ProcessPlan,
    nominal_feed: float,
    acceleration: float,
    dwell: float,
    control_period: float,
) -> PlanTrajectory:
    """Return the reference trajectory of a plan (see the module docstring).

    Parameters
    ----------
    start_position : float
        Table position at rest before the first move [m].
    plan : ProcessPlan
        The program.
    nominal_feed : float
        Feed at override 1 [m/s], > 0.
    acceleration : float
        Acceleration limit [m/s²], > 0.
    dwell : float
        Rest before, between and after runs [s].
    control_period : float
        Reference sample period [s].

    Returns
    -------
    PlanTrajectory
    """
    if not nominal_feed > 0:
        raise ValueError(f"nominal feed must be positive [m/s], got {nominal_feed!r}")
    tc = control_period
    a_max = acceleration
    dwell_ticks = max(1, math.ceil(dwell / tc))
    pos_out: list[float] = [start_position] * dwell_ticks
    vel_out: list[float] = [0.0] * dwell_ticks
    switch_times: list[float] = []
    directions: list[int] = []
    feeds: list[float] = []
    here = start_position
    for run in _runs(start_position, plan):
        direction = 1 if run[0][0] > here else -1
        if directions:  # switch in the middle of the rest before this run
            switch_times.append((len(pos_out) - 0.5 * dwell_ticks) * tc)
        directions.append(direction)
        end = run[-1][0]
        bounds = [direction * (t - here) for t, _ in run]  # distance to each move's end
        targets = [ov * nominal_feed for _, ov in run]
        feeds.extend(targets)
        s, v, i = 0.0, 0.0, 0  # distance travelled, speed, current move
        total = bounds[-1]
        while True:
            while i < len(bounds) - 1 and s >= bounds[i]:
                i += 1
            remaining = total - s
            v_target = min(targets[i], math.sqrt(2.0 * a_max * max(remaining, 0.0)))
            v_new = min(v_target, v + a_max * tc) if v_target > v else max(v_target, v - a_max * tc)
            step = 0.5 * (v + v_new) * tc
            if step >= remaining or remaining <= 1e-12:
                pos_out.append(end)
                vel_out.append(0.0)
                break
            s += step
            v = v_new
            pos_out.append(here + direction * s)
            vel_out.append(direction * v)
        here = end
        pos_out.extend([end] * dwell_ticks)
        vel_out.extend([0.0] * dwell_ticks)
    position = np.asarray(pos_out)
    return PlanTrajectory(
        position=position,
        velocity=np.asarray(vel_out),
        duration=(position.size - 1) * tc,
        switch_times=np.asarray(switch_times, dtype=float),
        directions=np.asarray(directions, dtype=np.int64),
        feeds=tuple(feeds),
    )


def contact_intervals(
    trajectory: PlanTrajectory, plan: ProcessPlan, radius: float, control_period: float
) -> list[tuple[float, float]]:
    """Time intervals [s] where the reference puts the tool's front half in some block.

    The front half of the tool (the flutes that can cut, sin φ > 0) covers the table
    coordinates between ``x`` and ``x + d·r``; the tool is in contact when that interval
    overlaps a block. Ground truth for scoring (the simulator's table follows the reference
    within its following error).

    Parameters
    ----------
    trajectory : PlanTrajectory
        Reference of the plan.
    plan : ProcessPlan
        Its blocks.
    radius : float
        Tool radius [m].
    control_period : float
        Reference sample period [s].

    Returns
    -------
    list of (float, float)
        Start and end time of each contact interval.
    """
    x = trajectory.position
    t = np.arange(x.size) * control_period
    d = np.asarray(trajectory.directions)[np.searchsorted(trajectory.switch_times, t)]
    lo = np.minimum(x, x + d * radius)
    hi = np.maximum(x, x + d * radius)
    touching = np.zeros(x.size, dtype=bool)
    for b in plan.blocks:
        touching |= (hi >= b.start) & (lo <= b.stop)
    moving = np.abs(trajectory.velocity) > 0
    touching &= moving
    edges = np.flatnonzero(np.diff(np.concatenate([[0], touching.astype(np.int8), [0]])))
    pairs = zip(edges[::2], edges[1::2], strict=True)
    return [(float(t[a]), float(t[min(b, x.size - 1)])) for a, b in pairs]
