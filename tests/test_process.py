"""Tests of the process model: tool events, wear, blocks, feed overrides, regenerative chatter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cutforce.simulation import load_preset, simulate
from cutforce.simulation.milling import MillingConditions, feed_force_mean, feed_force_series
from cutforce.simulation.process import Block, Move, ProcessPlan, ToolEvent, ToolMode, Wear
from cutforce.simulation.process_force import new_state, pack, run_force, tool_deflection
from cutforce.simulation.scenarios import PROCESS_SCENARIOS, scenario_parameters, scenario_plan
from cutforce.simulation.stability import (
    absolute_limit,
    compliance,
    directional_factor,
    stability_limit,
)

STEP = 25e-6
AL7075 = {"Ktc": 796e6, "Krc": 168e6, "Kte": 27.7e3, "Kre": 30.8e3}
FZ = 30e-6


def paper_tool(**kw: float) -> MillingConditions:
    args = {"flutes": 2, "diameter": 6e-3, "helix_angle": math.radians(30.0),
            "axial_depth": 180e-6, "feed_per_tooth": FZ, "runout": 5e-6, **AL7075}  # fmt: skip
    args.update(kw)
    return MillingConditions.slot(**args)


def kernel(plan: ProcessPlan, tool: MillingConditions, speed: float, x: np.ndarray,
           phase: float = 0.3) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Process force for a prescribed table motion x (one value per plant step)."""
    params = pack(
        plan, flutes=tool.flutes, diameter=tool.diameter, helix_angle=tool.helix_angle,
        n_axial=tool.n_axial, flute_radii=tool.flute_radii(), Ktc=tool.Ktc, Krc=tool.Krc,
        Kte=tool.Kte, Kre=tool.Kre, spindle_speed=speed, spindle_phase=phase, plant_step=STEP,
        sample_period=2 * STEP, switch_times=np.zeros(0), directions=np.array([1]),
    )  # fmt: skip
    state = new_state(params, (x.size + 1) // 2)
    out = np.empty(x.size)
    run_force(0.0, np.ascontiguousarray(x), params, state, out)
    return out, tool_deflection(params, state)


def constant_feed(tool: MillingConditions, speed: float, seconds: float) -> tuple:
    v = tool.feed_per_tooth * tool.flutes * speed / 60.0
    t = np.arange(round(seconds / STEP)) * STEP
    return t, v * t


# -- force law -------------------------------------------------------------------------------


def test_rigid_tool_at_constant_feed_equals_the_milling_model() -> None:
    tool, speed = paper_tool(), 7000.0
    t, x = constant_feed(tool, speed, 0.2)
    start, length = 0.003, 0.004  # block [3, 7] mm: entry, full engagement, exit
    plan = ProcessPlan(moves=(Move(1.0),), blocks=(Block(start, start + length, 180e-6),))
    force, _ = kernel(plan, tool, speed, x)
    phi = 0.3 + 2 * math.pi * speed / 60.0 * t
    # milling.py frame: the workpiece spans [0, L] of the tool-centre coordinate x − start
    ref = feed_force_series(phi, x - start, length, tool)
    settled = t > 2 * 60.0 / speed  # the chip history exists after a revolution
    assert np.abs(ref).max() > 5.0
    np.testing.assert_allclose(force[settled], ref[settled], rtol=0, atol=1e-9)


def test_chipped_flute_cuts_less_and_the_next_removes_what_it_left() -> None:
    tool, speed = paper_tool(), 4000.0
    t, x = constant_feed(tool, speed, 0.12)
    loss = FZ / 3.0
    event = ToolEvent(0.05, 0, "chipping", loss)
    plan = ProcessPlan(moves=(Move(1.0),), blocks=(Block(-1.0, 1.0, 180e-6),), events=(event,))
    force, _ = kernel(plan, tool, speed, x)
    phi = 0.3 + 2 * math.pi * speed / 60.0 * t
    # two flutes: chip offsets ±2ρ; losing Δr on flute 0 is a runout of ρ − Δr/2
    before = feed_force_series(phi, 0.5, 1.0, tool)
    after = feed_force_series(phi, 0.5, 1.0, paper_tool(runout=tool.runout - loss / 2))
    rev = 60.0 / speed
    early = (t > 2 * rev) & (t < 0.05)
    late = t > 0.05 + rev
    np.testing.assert_allclose(force[early], before[early], atol=1e-9)
    np.testing.assert_allclose(force[late], after[late], atol=1e-9)
    assert np.abs(after - before)[late].max() > 0.3  # a visible change, of the expected shape


def test_broken_flute_cuts_nothing_and_the_other_takes_a_double_chip() -> None:
    tool, speed = paper_tool(runout=0.0), 4000.0
    t, x = constant_feed(tool, speed, 0.12)
    plan = ProcessPlan(moves=(Move(1.0),), blocks=(Block(-1.0, 1.0, 180e-6),),
                       events=(ToolEvent(0.05, 0, "breakage"),))  # fmt: skip
    force, _ = kernel(plan, tool, speed, x)
    phi = 0.3 + 2 * math.pi * speed / 60.0 * t
    # what is left: a one-flute tool (flute 1, half a turn ahead) with twice the feed
    one = MillingConditions.slot(flutes=1, diameter=6e-3, helix_angle=math.radians(30.0),
                                 axial_depth=180e-6, feed_per_tooth=2 * FZ, **AL7075)  # fmt: skip
    after = feed_force_series(phi + math.pi, 0.5, 1.0, one)
    late = t > 0.05 + 60.0 / speed
    np.testing.assert_allclose(force[late], after[late], atol=1e-9)


def test_wear_raises_the_edge_forces_by_the_wear_land() -> None:
    tool, speed = paper_tool(), 7000.0
    _t, x = constant_feed(tool, speed, 0.1)
    wear = Wear(rate=4e-4, edge_tangential=1.4e8, edge_radial=1.5e8, cut_length=0.25)
    plan = ProcessPlan(moves=(Move(1.0),), blocks=(Block(-1.0, 1.0, 180e-6),), wear=wear)
    force, _ = kernel(plan, tool, speed, x)
    land = wear.land(0.0)  # the run itself adds only 0.7 mm of path
    worn = paper_tool(Kte=AL7075["Kte"] + 1.4e8 * land, Kre=AL7075["Kre"] + 1.5e8 * land)
    rev = round(60.0 / speed / STEP)
    mean = force[-5 * rev:].mean()
    assert mean == pytest.approx(feed_force_mean(worn), rel=2e-3)
    assert mean > 1.4 * feed_force_mean(tool)


# -- regenerative chatter ---------------------------------------------------------------------


@pytest.mark.parametrize("speed", [7000.0, 10000.0])
def test_chatter_sets_in_at_the_analytic_stability_limit(speed: float) -> None:
    # 4-flute slot: the directional factor is constant (K_rc), so the limit is exact; no edge
    # forces, so the cut is the linear regenerative system the analysis describes
    tool = MillingConditions.slot(flutes=4, diameter=6e-3, helix_angle=math.radians(30.0),
                                  axial_depth=1e-3, feed_per_tooth=FZ, Ktc=796e6, Krc=168e6,
                                  Kte=0.0, Kre=0.0)  # fmt: skip
    mode = ToolMode(1000.0, 0.03, 1e6)
    limit = stability_limit(mode, directional_factor(4, 0.0, math.pi, 796e6, 168e6), speed, 4)
    _t, x = constant_feed(tool, speed, 0.6)
    lag = 60.0 / speed / (2 * STEP)
    growth = {}
    for ratio in (0.9, 1.1):
        plan = ProcessPlan(moves=(Move(1.0),), blocks=(Block(-1.0, 1.0, ratio * limit.depth),),
                           tool_mode=mode)  # fmt: skip
        _, w = kernel(plan, tool, speed, x)
        i = np.arange(w.size)
        vib = w - np.interp(i - lag, i, w)  # vibration not periodic with the spindle
        growth[ratio] = np.std(vib[2000:3000]), np.std(vib[-1000:])
        if ratio > 1:
            seg = vib[2000:4000]
            spec = np.abs(np.fft.rfft(seg * np.hanning(seg.size), 16 * seg.size))
            freq = np.fft.rfftfreq(16 * seg.size, 2 * STEP)[np.argmax(spec)]
    assert growth[0.9][1] < 1e-3 * growth[0.9][0]  # decays
    assert growth[1.1][1] > 30 * growth[1.1][0] or growth[1.1][1] > 5e-6  # grows, saturates
    assert freq == pytest.approx(limit.chatter_frequency, rel=0.02)


def test_stability_limit_solves_the_characteristic_equation() -> None:
    mode = ToolMode(900.0, 0.04, 2e6)
    ks, speed, z = 1.2e8, 8000.0, 3
    limit = stability_limit(mode, ks, speed, z)
    tau = 60.0 / (z * speed)
    s = 2j * math.pi * limit.chatter_frequency
    g = complex(compliance(mode, limit.chatter_frequency))
    # 1 + K_s a (1 − e^{−sτ}) G = 0 on the boundary
    assert abs(1 + ks * limit.depth * (1 - np.exp(-s * tau)) * g) < 1e-6
    # and no lower depth solves it: brute force over the band
    f = np.linspace(mode.frequency * 1.0001, 3 * mode.frequency, 400001)
    a = -1.0 / (ks * (1 - np.exp(-2j * np.pi * f * tau)) * compliance(mode, f))
    real = np.abs(a.imag) < 1e-3 * np.abs(a)
    assert a.real[real & (a.real > 0)].min() == pytest.approx(limit.depth, rel=1e-3)
    assert absolute_limit(mode, ks) <= limit.depth


# -- scenarios through the simulator -------------------------------------------------------------


@pytest.fixture(scope="module")
def paper():
    return load_preset("paper2016")


def revolution_mean(trace, select: np.ndarray) -> float:
    """Mean force over the whole revolutions of a contiguous selection (no runout bias)."""
    idx = np.flatnonzero(select)
    per_rev = round(60.0 / trace.meta.spindle_speed / trace.sample_period)
    n = (idx.size // per_rev) * per_rev
    assert n >= 5 * per_rev
    return float(trace.force_true[idx[0] : idx[0] + n].mean())


def test_every_scenario_runs_and_records_its_truth(paper) -> None:
    for name in PROCESS_SCENARIOS:
        params = {"duration": 0.1}
        if name == "chatter":
            params["flutes"] = 4
        trace = simulate(paper, name, spindle_speed=10000, seed=2, scenario_params=params)
        extra = trace.meta.extra
        assert extra["process"]["name"] == name
        assert trace.force_true is not None
        assert np.abs(trace.force_true).max() > 1.0
        assert extra["contact_windows"]
        assert extra["cut_window"][0] < extra["cut_window"][1]
        kinds = {e["kind"] for e in extra["events"]}
        assert kinds == ({name} if name in ("breakage", "chipping") else set())
        assert ("chatter" in extra) == (name == "chatter")
        # what the machine logs holds neither the true force nor the simulated events
        logged = trace.without_truth()
        assert logged.force_true is None
        assert not {"events", "chatter"} & set(logged.meta.extra)
        assert logged.meta.extra["process"] == extra["process"]


def test_idle_run_of_a_plan_shares_its_trajectory(paper) -> None:
    plan = scenario_plan(paper, "feed-override", 7000, {"duration": 0.1})
    cut = simulate(paper, "cut", spindle_speed=7000, process=plan, seed=4, run=6)
    idle = simulate(paper, "idle", spindle_speed=7000, process=plan, seed=4, run=3)
    assert len(cut) == len(idle)
    assert not np.any(idle.force_true)
    assert np.abs(cut.table_position - idle.table_position).max() < 5e-6
    assert idle.meta.feed_rate == pytest.approx(0.7 * 2 * FZ * 7000 / 60)


def test_depth_step_doubles_the_force_and_feed_override_scales_the_chip(paper) -> None:
    speed = 4000.0
    step = simulate(paper, "depth-step", spindle_speed=speed, seed=1,
                    scenario_params={"duration": 1.0, "ratio": 2.0})  # fmt: skip
    blocks = step.meta.extra["process"]["blocks"]
    x = step.table_position
    # full engagement in a block: the front half of the tool, [x, x + r], lies inside it
    first = (x > blocks[0]["start"] + 0.2e-3) & (x < blocks[0]["stop"] - 3.2e-3)
    second = (x > blocks[1]["start"] + 0.2e-3) & (x < blocks[1]["stop"] - 3.2e-3)
    slot = paper_tool()
    assert revolution_mean(step, first) == pytest.approx(feed_force_mean(slot), rel=5e-3)
    assert revolution_mean(step, second) == pytest.approx(2 * feed_force_mean(slot), rel=5e-3)

    params = {"duration": 1.2, "override1": 1.5, "override2": 0.5}
    over = simulate(paper, "feed-override", spindle_speed=speed, seed=1, scenario_params=params)
    moves = over.meta.extra["process"]["moves"]
    stop = over.meta.extra["process"]["blocks"][0]["stop"]
    x = over.table_position
    fast = (x > moves[0]["target"] + 0.6e-3) & (x < moves[1]["target"] - 0.1e-3)
    slow = (x > moves[1]["target"] + 0.6e-3) & (x < stop - 3.2e-3)
    for sel, factor in ((fast, 1.5), (slow, 0.5)):
        expected = feed_force_mean(paper_tool(feed_per_tooth=factor * FZ))
        assert revolution_mean(over, sel) == pytest.approx(expected, rel=5e-3)


def test_width_step_air_cut_and_reversal(paper) -> None:
    speed = 6000.0
    width = simulate(paper, "width-step", spindle_speed=speed, seed=1,
                     scenario_params={"duration": 1.0, "radial_depth": 1.5e-3})  # fmt: skip
    b = width.meta.extra["process"]["blocks"][1]
    sel = (width.table_position > b["start"] + 0.2e-3) & (width.table_position < b["stop"] - 3.2e-3)
    up = MillingConditions.up_milling(1.5e-3, flutes=2, diameter=6e-3, helix_angle=math.radians(30),
                                      axial_depth=180e-6, feed_per_tooth=FZ, runout=5e-6,
                                      **AL7075)  # fmt: skip
    assert revolution_mean(width, sel) == pytest.approx(feed_force_mean(up), rel=5e-3)

    air = simulate(paper, "air-cut", spindle_speed=speed, seed=1, scenario_params={"duration": 0.4})
    blocks = air.meta.extra["process"]["blocks"]
    gap = (air.table_position > blocks[0]["stop"] + 0.1e-3) & (
        air.table_position < blocks[1]["start"] - 3.1e-3
    )
    assert gap.sum() > 1000
    assert not np.any(air.force_true[gap])
    assert len(air.meta.extra["contact_windows"]) == 2

    params = {"duration": 0.2}
    rev = simulate(paper, "reversal", spindle_speed=speed, seed=1, scenario_params=params)
    (w0, w1), (w2, w3) = rev.meta.extra["contact_windows"]
    there = (rev.time > w0) & (rev.time < w1)
    back = (rev.time > w2) & (rev.time < w3)
    # the force opposes the travel: positive towards +x, negative on the way back
    assert rev.force_true[there].mean() > 1.0
    assert rev.force_true[back].mean() < -1.0
    assert rev.meta.extra["directions"] == [1, -1]


def test_chatter_scenario_chatters_above_the_limit_and_not_at_the_paper_depth(paper) -> None:
    params = {"duration": 0.3, "flutes": 4, "runout": 0.0}
    loud = simulate(paper, "chatter", spindle_speed=10000, seed=1,
                    scenario_params={**params, "depth_ratio": 1.5})  # fmt: skip
    truth = loud.meta.extra["chatter"]
    assert truth["exact_limit"]
    assert truth["depth"] == pytest.approx(1.5 * truth["stability_limit"])
    assert truth["onset"] is not None
    assert truth["frequency"] == pytest.approx(truth["limit_frequency"], rel=0.15)
    quiet = simulate(paper, "chatter", spindle_speed=10000, seed=1,
                     scenario_params={"duration": 0.3, "depth": 180e-6})  # fmt: skip
    assert quiet.meta.extra["chatter"]["onset"] is None


def test_bad_plans_and_parameters_are_refused(paper) -> None:
    with pytest.raises(ValueError, match="has no parameter 'radius'"):
        scenario_plan(paper, "chipping", 7000, {"radius": 1e-5})
    with pytest.raises(ValueError, match="unknown process scenario"):
        scenario_parameters("explode")
    with pytest.raises(ValueError, match="blocks overlap"):
        ProcessPlan(moves=(Move(1.0),), blocks=(Block(0, 2, 1e-4), Block(1, 3, 1e-4)))
    with pytest.raises(ValueError, match="positive radius_loss"):
        ToolEvent(0.1, 0, "chipping")
    with pytest.raises(ValueError, match="does not move"):
        simulate(paper, "cut", spindle_speed=7000, process=ProcessPlan(moves=(Move(0.010),)))
    with pytest.raises(ValueError, match="event on flute 3"):
        simulate(paper, "breakage", spindle_speed=7000, scenario_params={"flute": 3})
    with pytest.raises(ValueError, match="process= goes with"):
        simulate(paper, "sweep", process=ProcessPlan(moves=(Move(0.02),)), spindle_speed=7000)
    with pytest.raises(ValueError, match="builds its own plan"):
        simulate(paper, "wear", spindle_speed=7000, process=ProcessPlan(moves=(Move(0.02),)))


def test_plan_round_trips_through_its_dictionary(paper) -> None:
    plan = scenario_plan(paper, "chatter", 7000, {"flutes": 4})
    plan = ProcessPlan(moves=plan.moves, blocks=plan.blocks, tool_mode=plan.tool_mode,
                       events=(ToolEvent(0.2, 1, "chipping", 1e-5),), wear=Wear(),
                       cutting=plan.cutting, name="x")  # fmt: skip
    assert ProcessPlan.from_dict(plan.to_dict()) == plan
