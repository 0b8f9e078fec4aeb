"""A machining program on the virtual stage: table moves, the workpiece, tool events, chatter.

A :class:`ProcessPlan` says what the milling force model of a process run
(:mod:`cutforce.simulation.process_force`) needs beyond the preset's ``[cutting]`` table:

* ``moves``: the table travel, one :class:`Move` after another from ``start_position``; a
  move in the same direction as the one before changes the feed (override) on the fly, one in
  the other direction stops, dwells and reverses;
* ``blocks``: the material, :class:`Block` by block, with its axial depth and radial
  engagement (depth and width steps, gaps for air cuts, entry and exit);
* ``events``: flutes that chip (radius loss Δr) or break at given times (:class:`ToolEvent`);
* ``wear``: flank wear growing with the cut length, raising the edge forces (:class:`Wear`);
* ``tool_mode``: a tool–spindle mode in the feed direction that makes the chip thickness
  regenerative (:class:`ToolMode`), so that a cut deeper than the stability limit chatters.

Coordinates
-----------
Material positions are *table positions* [m] (the machine coordinate of the table, as the
linear encoder reads it): a block spans ``[start, stop]`` when the tool centre meets its near
face with the table at ``start`` and leaves its far face with the table at ``stop`` (both
directions of travel). A flute point at immersion φ sits at table coordinate
``ξ = x_table − w + d·(D/2)·sin φ``, with ``d = ±1`` the direction of table travel and ``w``
the tool's deflection [m]; it cuts where ξ lies in a block, at an angle inside that block's
engagement, up to the block's depth.

Everything here is hidden truth for the estimator and the monitors: the simulator writes it
to the trace's ``meta.extra["process"]`` for scoring only.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from typing import Any, Literal

__all__ = ["Block", "Move", "ProcessPlan", "ToolEvent", "ToolMode", "Wear"]

EventKind = Literal["chipping", "breakage"]


@dataclass(frozen=True)
class Move:
    """One table move to ``target`` at ``override`` times the nominal feed f_z·z·n.

    Parameters
    ----------
    target : float
        Table position at the end of the move [m].
    override : float
        Feed override (1.0: the programmed feed), > 0.
    """

    target: float
    override: float = 1.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.target):
            raise ValueError(f"move target must be finite [m], got {self.target!r}")
        if not (math.isfinite(self.override) and self.override > 0):
            raise ValueError(f"feed override must be positive, got {self.override!r}")


@dataclass(frozen=True)
class Block:
    """Material between two table positions, with its depth and radial engagement.

    Parameters
    ----------
    start, stop : float
        Table positions [m] where the tool centre meets the block's faces, ``start < stop``.
    axial_depth : float
        Axial depth of cut a [m], > 0.
    radial_depth : float or None
        Radial depth a_e [m], ``0 < a_e ≤ D``; None: a slot (full immersion).
    side : {"up", "down"}
        For a partial radial depth: which side of the tool path the material lies on, named
        for travel towards +x (up milling: the flutes enter the chip at its thin end). Travel
        towards −x turns up into down milling and back.
    """

    start: float
    stop: float
    axial_depth: float
    radial_depth: float | None = None
    side: Literal["up", "down"] = "up"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start) and math.isfinite(self.stop) and self.start < self.stop):
            raise ValueError(
                f"block needs finite start < stop [m], got {self.start!r}, {self.stop!r}"
            )
        if not (math.isfinite(self.axial_depth) and self.axial_depth > 0):
            raise ValueError(f"axial_depth must be positive [m], got {self.axial_depth!r}")
        if self.radial_depth is not None and not self.radial_depth > 0:
            raise ValueError(f"radial_depth must be positive [m], got {self.radial_depth!r}")
        if self.side not in ("up", "down"):
            raise ValueError(f"side must be 'up' or 'down', got {self.side!r}")

    def engagement(self, diameter: float, direction: int) -> tuple[float, float]:
        """Immersion angles (φ_st, φ_ex) [rad] for travel towards ``direction`` (±1).

        Parameters
        ----------
        diameter : float
            Tool diameter D [m].
        direction : int
            +1: table travelling towards +x; −1: towards −x.

        Returns
        -------
        (float, float)
            ``0 ≤ φ_st < φ_ex ≤ π``.
        """
        if self.radial_depth is None or self.radial_depth >= diameter:
            return 0.0, math.pi
        ratio = 2.0 * self.radial_depth / diameter
        up = (self.side == "up") == (direction > 0)
        if up:  # Altintas: φ_st = 0, φ_ex = arccos(1 − 2 a_e / D)
            return 0.0, math.acos(1.0 - ratio)
        return math.acos(ratio - 1.0), math.pi


@dataclass(frozen=True)
class ToolEvent:
    """A flute chips (loses radius) or breaks (stops cutting) at ``time``.

    Parameters
    ----------
    time : float
        When it happens [s, simulation clock].
    flute : int
        Flute index 0..z−1 (flute j+1 leads flute j by 2π/z).
    kind : {"chipping", "breakage"}
        Chipping: the flute cuts ``radius_loss`` less and the next flute removes what it
        left. Breakage: the flute cuts nothing from ``time`` on.
    radius_loss : float
        Δr [m] for chipping, > 0; ignored for breakage.
    """

    time: float
    flute: int
    kind: EventKind
    radius_loss: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time) and self.time >= 0):
            raise ValueError(f"event time must be >= 0 [s], got {self.time!r}")
        if self.kind not in ("chipping", "breakage"):
            raise ValueError(f"event kind must be 'chipping' or 'breakage', got {self.kind!r}")
        if self.flute < 0:
            raise ValueError(f"flute must be >= 0, got {self.flute!r}")
        if self.kind == "chipping" and not self.radius_loss > 0:
            raise ValueError(f"chipping needs a positive radius_loss [m], got {self.radius_loss!r}")


@dataclass(frozen=True)
class ToolMode:
    """A tool–spindle mode along the feed direction (tool tip FRF G = 1/(m s² + c s + k)).

    Parameters
    ----------
    frequency : float
        Natural frequency f_n [Hz].
    damping : float
        Damping ratio ζ, ``0 < ζ < 1``.
    stiffness : float
        Modal stiffness k [N/m].
    """

    frequency: float = 1200.0
    damping: float = 0.03
    stiffness: float = 4.0e6

    def __post_init__(self) -> None:
        if not self.frequency > 0:
            raise ValueError(f"mode frequency must be positive [Hz], got {self.frequency!r}")
        if not 0 < self.damping < 1:
            raise ValueError(f"damping ratio must lie in (0, 1), got {self.damping!r}")
        if not self.stiffness > 0:
            raise ValueError(f"stiffness must be positive [N/m], got {self.stiffness!r}")

    @property
    def mass(self) -> float:
        """Modal mass m = k/ω_n² [kg]."""
        return self.stiffness / (2.0 * math.pi * self.frequency) ** 2


@dataclass(frozen=True)
class Wear:
    """Flank wear VB growing linearly with the cut length; it raises the edge forces.

    ``VB = initial_land + rate·L`` with L the tool-path length cut so far (feed travel while
    the tool is in the material, this run plus ``cut_length`` of earlier parts); the flank
    contact adds ``edge_tangential·VB`` to K_te and ``edge_radial·VB`` to K_re.

    Parameters
    ----------
    rate : float
        VB growth per metre of cut path [m/m].
    edge_tangential, edge_radial : float
        Edge-coefficient increase per metre of wear land [N/m per m].
    initial_land : float
        VB at ``cut_length = 0`` [m].
    cut_length : float
        Path length the tool had cut before this run [m].
    """

    rate: float = 4.0e-4
    edge_tangential: float = 1.4e8
    edge_radial: float = 1.5e8
    initial_land: float = 0.0
    cut_length: float = 0.0

    def __post_init__(self) -> None:
        for name in ("rate", "edge_tangential", "edge_radial", "initial_land", "cut_length"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"wear {name} must be finite and >= 0, got {value!r}")

    def land(self, cut_length: float) -> float:
        """Wear land VB [m] after ``cut_length`` [m] more of cut path."""
        return self.initial_land + self.rate * (self.cut_length + cut_length)


@dataclass(frozen=True)
class ProcessPlan:
    """A machining program for the virtual stage (see the module docstring).

    Parameters
    ----------
    moves : tuple of Move
        Table travel from ``start_position``; at least one.
    blocks : tuple of Block
        The material; none for a pure air cut.
    events : tuple of ToolEvent
        Chipping and breakage.
    wear : Wear or None
        Flank wear (None: a sharp tool).
    tool_mode : ToolMode or None
        Regenerative tool–spindle mode (None: a rigid tool).
    start_position : float or None
        Table position at rest before the first move [m]; None: the preset's.
    cutting : dict
        Overrides of the preset's ``[cutting]`` fields for this program (e.g.
        ``{"flutes": 4, "runout": 0.0}``); the feed per tooth, flutes, diameter and
        coefficients not named stay the preset's.
    name : str
        Program name (the scenario it came from).
    """

    moves: tuple[Move, ...]
    blocks: tuple[Block, ...] = ()
    events: tuple[ToolEvent, ...] = ()
    wear: Wear | None = None
    tool_mode: ToolMode | None = None
    start_position: float | None = None
    cutting: dict[str, Any] = field(default_factory=dict)
    name: str = "program"

    def __post_init__(self) -> None:
        object.__setattr__(self, "moves", tuple(self.moves))
        object.__setattr__(self, "blocks", tuple(self.blocks))
        object.__setattr__(self, "events", tuple(self.events))
        object.__setattr__(self, "cutting", dict(self.cutting))
        if not self.moves:
            raise ValueError("a process plan needs at least one move")
        if self.start_position is not None and not math.isfinite(self.start_position):
            raise ValueError(f"start_position must be finite [m], got {self.start_position!r}")
        ordered = sorted(self.blocks, key=lambda b: b.start)
        for a, b in itertools.pairwise(ordered):
            if b.start < a.stop:
                raise ValueError(
                    f"blocks overlap: [{a.start!r}, {a.stop!r}] and [{b.start!r}, {b.stop!r}] m"
                )
        object.__setattr__(self, "blocks", tuple(ordered))

    def to_dict(self) -> dict[str, Any]:
        """Return the plan as a JSON-serialisable dictionary (the trace's ground truth)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ProcessPlan:
        """Build a plan from :meth:`to_dict` output.

        Parameters
        ----------
        data : dict
            As written by :meth:`to_dict`.

        Returns
        -------
        ProcessPlan
        """

        def opt(kind: type, value: Any) -> Any:
            return None if value is None else kind(**value)

        return cls(
            moves=tuple(Move(**m) for m in data["moves"]),
            blocks=tuple(Block(**b) for b in data.get("blocks", ())),
            events=tuple(ToolEvent(**e) for e in data.get("events", ())),
            wear=opt(Wear, data.get("wear")),
            tool_mode=opt(ToolMode, data.get("tool_mode")),
            start_position=data.get("start_position"),
            cutting=dict(data.get("cutting", {})),
            name=data.get("name", "program"),
        )
