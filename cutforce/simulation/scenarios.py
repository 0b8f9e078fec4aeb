"""Named process scenarios: the programs :func:`~cutforce.simulation.simulate` runs by name.

Each scenario builds a :class:`~cutforce.simulation.process.ProcessPlan` from the preset, the
spindle speed and a few named parameters (SI units; every one has a default):

=============== ======================================================================
scenario        what happens (parameters)
=============== ======================================================================
straight        one slot pass as the ``cut`` scenario, through the process model
breakage        a flute stops cutting (``time`` [s], ``flute``)
chipping        a flute loses radius (``time``, ``flute``, ``radius_loss`` [m], f_z/3)
wear            flank wear from earlier parts (``cut_length`` [m], ``rate`` [m/m],
                ``edge_tangential``, ``edge_radial`` [N/m²], ``initial_land`` [m])
chatter         a tool mode and a depth relative to its stability limit
                (``depth_ratio``, or ``depth`` [m]; ``frequency`` [Hz], ``damping``,
                ``stiffness`` [N/m]; ``flutes``, ``runout`` [m] override the tool)
depth-step      the axial depth changes by ``ratio`` at ``at`` (fraction of the pass)
width-step      slot, then ``radial_depth`` [m] on ``side`` (up/down) from ``at`` on
feed-override   the override goes to ``override1`` at 1/3 and ``override2`` at 2/3
air-cut         a gap of ``gap`` [m] in the material at ``at`` (default 2 D)
reversal        ``passes`` passes over the block, alternating direction
=============== ======================================================================

Every scenario takes ``duration`` (full-engagement time of the pass [s], default the
preset's ``trajectory.cut_duration``) and ``depth`` [m] (default the preset's axial depth).
Where the material changes at ``at``, each part gets its share of ``duration`` at full
engagement (the pass is then one tool radius, or the gap, longer).
Legitimate changes (depth and width steps, entry and exit, feed overrides, air cuts,
reversals) are what a tool monitor must not alarm on; breakage, chipping and chatter are what
it must catch.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from cutforce.simulation.config import StageConfig
from cutforce.simulation.process import Block, Move, ProcessPlan, ToolEvent, ToolMode, Wear
from cutforce.simulation.stability import directional_factor, stability_limit

__all__ = ["PROCESS_SCENARIOS", "scenario_parameters", "scenario_plan"]


def _feed(cutting: Mapping[str, Any], spindle_speed: float) -> float:
    return cutting["feed_per_tooth"] * cutting["flutes"] * spindle_speed / 60.0


class _Pass:
    """Geometry of the straight slot pass of the ``cut`` scenario (simulator._feed_trajectory).

    The table starts at rest, accelerates, travels ``approach`` before the tool touches the
    material, crosses it with full engagement for ``duration``, overruns and brakes.
    """

    def __init__(self, config: StageConfig, cutting: Mapping[str, Any], spindle_speed: float,
                 duration: float) -> None:  # fmt: skip
        tr = config.trajectory
        self.v = _feed(cutting, spindle_speed)
        self.r = 0.5 * cutting["diameter"]
        self.start = tr.start_position
        self.d_acc = self.v**2 / (2.0 * tr.acceleration)
        self.overrun = tr.overrun
        contact = self.start + self.d_acc + tr.approach
        self.block_start = contact + self.r
        self.block_stop = self.block_start + self.r + self.v * duration
        self.end = self.stop_after(self.block_stop)
        self.t_contact = tr.dwell + self.v / tr.acceleration + tr.approach / self.v
        self.t_full = self.t_contact + self.r / self.v  # full engagement starts
        self.duration = duration

    def at(self, fraction: float) -> float:
        """Table position at ``fraction`` of the full-engagement travel.

        The front half of the tool, table coordinates ``[x, x + r]``, lies in the material
        from ``x = block_start`` to ``block_stop − r``.
        """
        return self.block_start + fraction * self.v * self.duration

    def stop_after(self, material_end: float) -> float:
        """Where the table stops after the last material ends there: overrun, then brake."""
        return material_end + self.overrun + self.d_acc

    def bounds(self, fraction: float, gap: float = 0.0) -> tuple[float, float, float, float]:
        """Two blocks with full engagement for ``fraction`` and ``1 − fraction`` of the pass.

        Returns the first block's start and stop and the second's, ``gap`` [m] apart: each
        is one tool radius longer than its full-engagement travel.
        """
        if not 0.0 < fraction < 1.0:
            raise ValueError(f"'at' must lie in (0, 1), got {fraction!r}")
        travel = self.v * self.duration
        mid = self.block_start + self.r + fraction * travel
        second = mid + gap
        return self.block_start, mid, second, second + self.r + (1.0 - fraction) * travel

    def time(self, fraction: float) -> float:
        """Time at ``fraction`` of the full-engagement window [s]."""
        return self.t_full + fraction * self.duration


_COMMON: dict[str, Any] = {"duration": None, "depth": None}
_DEFAULTS: dict[str, dict[str, Any]] = {
    "straight": {},
    "breakage": {"time": None, "flute": 0},
    "chipping": {"time": None, "flute": 0, "radius_loss": None},
    "wear": {
        "cut_length": 0.25, "rate": Wear.rate, "edge_tangential": Wear.edge_tangential,
        "edge_radial": Wear.edge_radial, "initial_land": 0.0,
    },
    "chatter": {
        "depth_ratio": 1.5, "frequency": ToolMode.frequency, "damping": ToolMode.damping,
        "stiffness": ToolMode.stiffness, "flutes": None, "runout": None,
    },
    "depth-step": {"ratio": 2.0, "at": 0.5},
    "width-step": {"radial_depth": None, "side": "up", "at": 0.5},
    "feed-override": {"override1": 1.3, "override2": 0.7},
    "air-cut": {"gap": None, "at": 0.5},
    "reversal": {"passes": 2},
}
PROCESS_SCENARIOS: tuple[str, ...] = tuple(_DEFAULTS)


def scenario_parameters(name: str) -> dict[str, Any]:
    """Parameters of a named scenario and their defaults (None: derived, see the module doc).

    Parameters
    ----------
    name : str
        One of :data:`PROCESS_SCENARIOS`.

    Returns
    -------
    dict
    """
    if name not in _DEFAULTS:
        raise ValueError(f"unknown process scenario {name!r} (choose from {', '.join(_DEFAULTS)})")
    return {**_COMMON, **_DEFAULTS[name]}


def scenario_plan(
    config: StageConfig,
    name: str,
    spindle_speed: float,
    params: Mapping[str, Any] | None = None,
) -> ProcessPlan:
    """Build the plan of a named scenario.

    Parameters
    ----------
    config : StageConfig
        Preset (trajectory, cutting conditions).
    name : str
        One of :data:`PROCESS_SCENARIOS`.
    spindle_speed : float
        [min⁻¹].
    params : mapping, optional
        Scenario parameters (:func:`scenario_parameters`); unknown names are refused.

    Returns
    -------
    ProcessPlan
    """
    p = scenario_parameters(name)
    unknown = sorted(set(params or {}) - set(p))
    if unknown:
        raise ValueError(
            f"scenario {name!r} has no parameter {', '.join(map(repr, unknown))}"
            f" (it takes {', '.join(sorted(p))})"
        )
    p.update(params or {})
    if not spindle_speed > 0:
        raise ValueError(f"scenario {name!r} needs a positive spindle speed [min^-1]")
    cutting_over: dict[str, Any] = {}
    if name == "chatter":
        cutting_over = {k: p[k] for k in ("flutes", "runout") if p[k] is not None}
        if "flutes" in cutting_over:
            cutting_over["flutes"] = int(cutting_over["flutes"])
    cutting = {**config.cutting.model_dump(), **cutting_over}
    duration = config.trajectory.cut_duration if p["duration"] is None else float(p["duration"])
    if not duration > 0:
        raise ValueError(f"duration must be positive [s], got {duration!r}")
    geo = _Pass(config, cutting, spindle_speed, duration)
    depth = cutting["axial_depth"] if p["depth"] is None else float(p["depth"])
    ctx = _Context(p, geo, depth, cutting, float(spindle_speed), cutting_over)
    return _BUILDERS[name](ctx)


@dataclass(frozen=True)
class _Context:
    p: dict[str, Any]  # parameters with defaults filled in
    geo: _Pass
    depth: float  # axial depth [m]
    cutting: dict[str, Any]  # the preset's cutting table with the overrides
    spindle_speed: float
    overrides: dict[str, Any]

    def straight(self, **kw: Any) -> ProcessPlan:
        """One pass over one block at the scenario's depth."""
        g = self.geo
        block = Block(g.block_start, g.block_stop, self.depth)
        return self.plan((Move(g.end),), (block,), **kw)

    def plan(self, moves: tuple[Move, ...], blocks: tuple[Block, ...], **kw: Any) -> ProcessPlan:
        """Return a plan that starts where the preset's trajectory starts."""
        return ProcessPlan(moves=moves, blocks=blocks, start_position=self.geo.start, **kw)


def _straight(c: _Context) -> ProcessPlan:
    return c.straight(name="straight")


def _event(kind: str) -> Callable[[_Context], ProcessPlan]:
    def build(c: _Context) -> ProcessPlan:
        time = c.geo.time(0.5) if c.p["time"] is None else float(c.p["time"])
        loss = 0.0
        if kind == "chipping":
            loss = c.p["radius_loss"]
            loss = c.cutting["feed_per_tooth"] / 3.0 if loss is None else float(loss)
        event = ToolEvent(time, int(c.p["flute"]), kind, loss)  # type: ignore[arg-type]
        return c.straight(events=(event,), name=kind)

    return build


def _wear(c: _Context) -> ProcessPlan:
    names = ("rate", "edge_tangential", "edge_radial", "initial_land", "cut_length")
    return c.straight(wear=Wear(**{k: float(c.p[k]) for k in names}), name="wear")


def _chatter(c: _Context) -> ProcessPlan:
    mode = ToolMode(c.p["frequency"], c.p["damping"], c.p["stiffness"])
    depth = c.depth
    if c.p["depth"] is None:
        z = c.cutting["flutes"]
        ks = directional_factor(z, 0.0, math.pi, c.cutting["Ktc"], c.cutting["Krc"])
        depth = c.p["depth_ratio"] * stability_limit(mode, ks, c.spindle_speed, z).depth
    c = dataclasses.replace(c, depth=depth)
    return c.straight(tool_mode=mode, cutting=c.overrides, name="chatter")


def _depth_step(c: _Context) -> ProcessPlan:
    a0, a1, b0, b1 = c.geo.bounds(c.p["at"])
    blocks = (Block(a0, a1, c.depth), Block(b0, b1, c.depth * c.p["ratio"]))
    return c.plan((Move(c.geo.stop_after(b1)),), blocks, name="depth-step")


def _width_step(c: _Context) -> ProcessPlan:
    a0, a1, b0, b1 = c.geo.bounds(c.p["at"])
    ae = c.cutting["diameter"] / 2.0 if c.p["radial_depth"] is None else c.p["radial_depth"]
    blocks = (Block(a0, a1, c.depth), Block(b0, b1, c.depth, radial_depth=ae, side=c.p["side"]))
    return c.plan((Move(c.geo.stop_after(b1)),), blocks, name="width-step")


def _feed_override(c: _Context) -> ProcessPlan:
    g = c.geo
    moves = (Move(g.at(1 / 3)), Move(g.at(2 / 3), c.p["override1"]), Move(g.end, c.p["override2"]))
    return c.plan(moves, (Block(g.block_start, g.block_stop, c.depth),), name="feed-override")


def _air_cut(c: _Context) -> ProcessPlan:
    gap = 2.0 * c.cutting["diameter"] if c.p["gap"] is None else c.p["gap"]
    a0, a1, b0, b1 = c.geo.bounds(c.p["at"], gap)
    blocks = (Block(a0, a1, c.depth), Block(b0, b1, c.depth))
    return c.plan((Move(c.geo.stop_after(b1)),), blocks, name="air-cut")


def _reversal(c: _Context) -> ProcessPlan:
    g = c.geo
    moves = tuple(Move(g.end if k % 2 == 0 else g.start) for k in range(int(c.p["passes"])))
    return c.plan(moves, (Block(g.block_start, g.block_stop, c.depth),), name="reversal")


_BUILDERS: dict[str, Callable[[_Context], ProcessPlan]] = {
    "straight": _straight,
    "breakage": _event("breakage"),
    "chipping": _event("chipping"),
    "wear": _wear,
    "chatter": _chatter,
    "depth-step": _depth_step,
    "width-step": _width_step,
    "feed-override": _feed_override,
    "air-cut": _air_cut,
    "reversal": _reversal,
}
