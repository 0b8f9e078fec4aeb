"""The files of ``cutforce live --demo``: a long simulated cut and what estimating it needs.

What a user of a real machine has before going live, made on the virtual stage
``paper2016`` as ``cutforce demo`` makes it (machine file with catalog values only, stage
identified from a simulated sweep, a friction map from five idling runs of the cutting
trajectory, the first two discarded), plus one long cutting test to replay, in which a flute
breaks half-way through the pass (the ``breakage`` scenario: the monitors must raise the
alarm on the page). The folder is
reused when it holds the files of the same parameters (``live-demo.json``), so a second
start is immediate.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from cutforce import simulation
from cutforce.demo import DEMO_PRESET, ProgressFactory, identify_virtual_stage
from cutforce.estimation import EstimatorSettings, build_friction_map, read_traces
from cutforce.friction import save_friction
from cutforce.io import save_trace
from cutforce.io.atomic import atomic_write_text
from cutforce.simulation.scenarios import scenario_plan
from cutforce.studies import DISCARD_RUNS, IDLE_RUNS, run_seed

__all__ = [
    "LIVE_DEMO_DURATION",
    "LIVE_DEMO_METHOD",
    "LIVE_DEMO_SPEED",
    "LiveDemoFiles",
    "prepare_live_demo",
]

LIVE_DEMO_SPEED = 7000.0
"""[min⁻¹] The paper's speed with a visible runout line (119 Hz) beside the 233 Hz tooth pass."""
LIVE_DEMO_METHOD = "kalman"
"""The demo's estimator (see :class:`LiveDemoFiles`)."""
LIVE_DEMO_DURATION = 60.0
"""[s] of full engagement in the replayed cut."""


@dataclass(frozen=True)
class LiveDemoFiles:
    """The demo folder's files.

    Parameters
    ----------
    folder : Path
    machine, stage, friction, cut : Path
        Machine file, stage file, friction map (of ``method``, lag compensation), cut trace.
    method : str
        The estimator the friction map is for (default Kalman: on this stage its estimate
        is quiet enough at the tooth level for the breakage detector, MEDOB's is not at
        7000 min⁻¹; docs/monitoring.md).
    spindle_speed : float
        [min⁻¹].
    flutes : int
    duration : float
        [s] of full engagement.
    seed : int
    breakage_time : float
        [s] on the cut's clock: when a flute breaks (the simulator's truth, for the demo's
        message and the tests; the estimator and the monitors never read it); NaN for a
        cut of several passes.
    passes : int
        1: one slot pass in which a flute breaks half-way; more: that many passes back and
        forth over the block (the ``reversal`` scenario, no tool event), each ``duration``
        long — a long replay on a stroke of plausible length.
    """

    folder: Path
    machine: Path
    stage: Path
    friction: Path
    cut: Path
    method: str
    spindle_speed: float
    flutes: int
    duration: float
    seed: int
    breakage_time: float = float("nan")
    passes: int = 1

    def parameters(self) -> dict[str, object]:
        """Return what the files were made with (``live-demo.json``)."""
        return {"preset": DEMO_PRESET, "method": self.method, "spindle_speed": self.spindle_speed,
                "flutes": self.flutes, "duration": self.duration, "seed": self.seed,
                "cut": "breakage" if self.passes == 1 else f"reversal x{self.passes}"}


def _files(folder: Path, method: str, speed: float, flutes: int, duration: float, seed: int,
           passes: int) -> LiveDemoFiles:  # fmt: skip
    tag = f"{round(speed):05d}"
    return LiveDemoFiles(folder, folder / "machine.toml", folder / "stage.toml",
                         folder / f"friction-{method}-{tag}.parquet",
                         folder / f"cut-{tag}.parquet", method, speed, flutes, duration, seed,
                         passes=passes)  # fmt: skip


def prepare_live_demo(
    folder: Path,
    *,
    method: str = LIVE_DEMO_METHOD,
    spindle_speed: float = LIVE_DEMO_SPEED,
    duration: float = LIVE_DEMO_DURATION,
    seed: int = 0,
    passes: int = 1,
    progress: ProgressFactory | None = None,
) -> tuple[LiveDemoFiles, bool]:
    """Make (or find) the demo's files.

    Parameters
    ----------
    folder : Path
        Created if missing.
    method : str
        Estimator the friction map is made for.
    spindle_speed : float
        [min⁻¹].
    duration : float
        [s] of full engagement of the cut (and of the idling runs).
    seed : int
        Base seed (:func:`~cutforce.studies.run_seed`).
    passes : int
        Passes of the cut (:class:`LiveDemoFiles`); the idling runs repeat its motion.
    progress : callable, optional
        Progress display factory.

    Returns
    -------
    files : LiveDemoFiles
    made : bool
        False when the folder already held them.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cfg = simulation.load_preset(DEMO_PRESET)
    if passes < 1:
        raise ValueError(f"passes must be >= 1, got {passes}")
    files = _files(folder, method, spindle_speed, cfg.cutting.flutes, duration, seed, passes)
    marker = folder / "live-demo.json"
    present = all(p.is_file() for p in (files.machine, files.stage, files.friction, files.cut))
    if present and marker.is_file():
        stored = json.loads(marker.read_text())
        breakage_time = stored.pop("breakage_time", None)
        if stored == files.parameters() and breakage_time is not None:
            return dataclasses.replace(files, breakage_time=float(breakage_time)), False
    ident = identify_virtual_stage(cfg, folder, seed, progress)
    idle_paths = []
    plan = None if passes == 1 else scenario_plan(
        cfg, "reversal", spindle_speed, {"passes": passes, "duration": duration})
    for run in range(1, IDLE_RUNS + 2):
        scenario = "idle" if run <= IDLE_RUNS else "breakage" if plan is None else "cut"
        trace = simulation.simulate(
            cfg, scenario, spindle_speed=spindle_speed, run=run,
            seed=run_seed(seed, spindle_speed, run), duration=None if plan else duration,
            process=plan)  # fmt: skip
        if scenario == "breakage":
            (event,) = trace.meta.extra["events"]
            files = dataclasses.replace(files, breakage_time=float(event["time"]))
        path = files.cut if scenario != "idle" else folder / "traces" / f"idle-run{run}.parquet"
        path.parent.mkdir(exist_ok=True)
        save_trace(trace.without_truth(), path)  # what the machine logs: no truth
        if scenario == "idle":
            idle_paths.append(path)
    settings = EstimatorSettings.for_machine(ident.machine, method)
    fmap = build_friction_map(read_traces(idle_paths, ident.machine), ident.stage, settings,
                              discard=DISCARD_RUNS, stage_label="stage.toml")  # fmt: skip
    save_friction(fmap, files.friction)
    marked = {**files.parameters(), "breakage_time": files.breakage_time}
    atomic_write_text(marker, json.dumps(marked, indent=1) + "\n")
    return files, True

